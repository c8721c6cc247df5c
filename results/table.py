"""The table of equation 6.4: f(delta, eta), the training time the curriculum needs.

For each job, two times (in environment steps):

- ``full_depth``: the step of the increment that reached the full depth (24);
- ``long_play``: the step of the first evaluation at full depth whose mean episode length
  is at least ``threshold`` (the job reached the full game *and* plays long episodes there).

A job that finished without getting there is *censored*: it is shown as "> budget" and
counted, never dropped. A job still running that has not got there yet is counted as
*running* (its time is unknown, not censored at its budget).

For each (delta, eta): over the seeds that got there, the mean, the sample standard
deviation and a bootstrap 95% interval of the mean (:func:`slimebot.results.stats.bootstrap_interval`:
percentile method, 10,000 resamples of the seeds, a fixed random seed); plus the mean with
censored runs counted at their budget, a lower bound of the true mean, which the heatmap
colours.
"""

from __future__ import annotations


import numpy as np
import pandas as pd

from slimebot.results.experiments import DELTA, ETA, SEED
from slimebot.results.figure_data import FigureData, Heatmap, Panel
from slimebot.results.figures import Runs, fmt, millions
from slimebot.results.jobfacts import first_eval_reaching, step_reaching_depth
from slimebot.results.stats import bootstrap_interval
from slimebot.runlog.format import EVAL, INCREMENT
from slimebot.runlog.game import MAX_DEPTH

DEFAULT_THRESHOLD = 2500.0     # "close to the optimal episode length of 3000" (section 8.1.2)
MEASURES = {
    "full_depth": "steps to reach full depth",
    "long_play": "steps to reach full depth and then a mean evaluation length >= {threshold:g}",
}


def job_times(runs: Runs, threshold: float = DEFAULT_THRESHOLD) -> pd.DataFrame:
    """One row per job: its grid point, budget, status and the step of each measure (NaN: not reached)."""
    jobs = runs.sweep.jobs.set_index("job_id")
    rows = []
    for job in runs.job_ids:
        config = runs.sweep.configs[job]
        increments = runs.sweep.job_topic(INCREMENT, job)
        evals = runs.sweep.job_topic(EVAL, job)
        init = float(config.get("curriculum", {}).get("init_depth", 0.0))
        reached = step_reaching_depth(increments, init)
        long_play = np.nan if np.isnan(reached) else first_eval_reaching(evals, threshold, MAX_DEPTH, after=reached)
        rows.append({"job_id": job, "delta": runs.value(job, DELTA), "eta": runs.value(job, ETA),
                     "seed": runs.value(job, SEED), "budget": float(config.get("total_steps", np.nan)),
                     "finished": bool(jobs.loc[job, "finished"]), "steps_done": int(jobs.loc[job, "steps_done"]),
                     "full_depth": reached, "long_play": long_play})
    return pd.DataFrame(rows)


def summarize(times: pd.DataFrame, measure: str) -> pd.DataFrame:
    """One row per (delta, eta): counts, mean, std, 95% interval, and the censored lower bound."""
    if measure not in MEASURES:
        raise ValueError(f"unknown measure {measure!r}; measures: {', '.join(MEASURES)}")
    rows = []
    for (delta, eta), cell in times.groupby(["delta", "eta"], sort=True, dropna=False):
        got = cell[measure].notna()
        censored = ~got & cell["finished"]
        running = ~got & ~cell["finished"]
        values = cell.loc[got, measure].to_numpy(dtype=float)
        low, high = bootstrap_interval(values)
        with_censored = np.concatenate([values, cell.loc[censored, "budget"].to_numpy(dtype=float)])
        rows.append({
            "delta": delta, "eta": eta, "seeds": len(cell), "reached": int(got.sum()),
            "censored": int(censored.sum()), "running": int(running.sum()),
            "mean": float(values.mean()) if len(values) else np.nan,
            "std": float(values.std(ddof=1)) if len(values) > 1 else np.nan,
            "ci_low": low, "ci_high": high,
            "budget": float(cell["budget"].max()),
            "mean_censored_at_budget": float(with_censored.mean()) if len(with_censored) else np.nan,
        })
    return pd.DataFrame(rows)


def cell_text(row: dict) -> str:
    """``"7.3M \u00b1 1.2M [6.5M, 8.1M] (8/10; 2 > 20M)"``."""
    counts = f"{row['reached']}/{row['seeds']}"
    extra = []
    if row["censored"]:
        extra.append(f"{row['censored']} > {millions(row['budget'])}")
    if row["running"]:
        extra.append(f"{row['running']} running")
    counts = f"({'; '.join([counts, *extra])})"
    if row["reached"] == 0:
        head = f"> {millions(row['budget'])}" if row["censored"] else "not yet"
        return f"{head} {counts}"
    spread = f" \u00b1 {millions(row['std'])}" if not np.isnan(row["std"]) else ""
    return f"{millions(row['mean'])}{spread} [{millions(row['ci_low'])}, {millions(row['ci_high'])}] {counts}"


def table_markdown(times: pd.DataFrame, threshold: float) -> str:
    """The eq. 6.4 table as markdown, one row per (delta, eta)."""
    full, play = summarize(times, "full_depth"), summarize(times, "long_play")
    lines = [
        f"| delta | eta | seeds | {MEASURES['full_depth']} | {MEASURES['long_play'].format(threshold=threshold)} |",
        "|---:|---:|---:|---|---|",
    ]
    for a, b in zip(full.to_dict("records"), play.to_dict("records")):
        lines.append(f"| {fmt(a['delta'])} | {fmt(a['eta'])} | {a['seeds']} | {cell_text(a)} | {cell_text(b)} |")
    lines += ["", "Each cell: mean \u00b1 sample standard deviation [bootstrap 95% interval of the mean] over the seeds "
              "that got there (got there / seeds; censored runs that finished without getting there: "
              "\"> budget\"; runs still going: \"running\")."]
    return "\n".join(lines)


def heatmap_figure(times: pd.DataFrame, threshold: float, stem: str, title: str) -> FigureData:
    """Two heatmaps over (delta, eta): coloured by the mean with censored runs at their budget."""
    panels = []
    for measure, name in (("full_depth", "(a) steps to reach full depth"),
                          ("long_play", f"(b) ... and then evaluation length >= {threshold:g}")):
        summary = summarize(times, measure)
        deltas, etas = sorted(summary["delta"].unique()), sorted(summary["eta"].unique())
        values = np.full((len(deltas), len(etas)), np.nan)
        text = [["no jobs"] * len(etas) for _ in deltas]
        for row in summary.to_dict("records"):
            r, c = deltas.index(row["delta"]), etas.index(row["eta"])
            values[r, c] = row["mean_censored_at_budget"]
            head = millions(row["mean"]) if row["reached"] else (f"> {millions(row['budget'])}" if row["censored"] else "not yet")
            text[r][c] = f"{head}\n{row['reached']}/{row['seeds']} got there"
        panels.append(Panel(name, heatmap=Heatmap(
            "threshold delta", [fmt(d) for d in deltas], "incremental step eta", [fmt(e) for e in etas], values, text,
            "mean steps, censored runs at their budget\n(a lower bound; lighter = faster)",
            vmin=0.0, vmax=float(times["budget"].max()))))
    return FigureData(stem, "", title,
                      "Cell text: mean over the seeds that got there, and how many did; colour: the mean with "
                      "censored runs counted at their budget.", panels, times["job_id"].tolist(), columns=2, sharey=False)
