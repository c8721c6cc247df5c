"""A comparison for every swept key the thesis's figures do not cover.

The thesis's figures know its axes (``curriculum.delta``, ``curriculum.eta``, the initial
depth, the 2v2 reward); a sweep over anything else (``"ppo.learning_rate" = [3e-4, 1e-3]``,
``env.n_games``, ...) would only be split per value. Here each such key gets:

- a figure ``fig-axis-<key>``: the episode length against the steps, one curve per value of
  the key (the mean over seeds, with the thesis figures' band, as the thesis's
  figures draw seeds); one panel per experiment and per combination of the other keys that
  vary (so that only repeats are averaged);
- a table ``table-axis-<key>`` (markdown and CSV): per value (and panel), the jobs and
  seeds, and at each job's end the episode length (its rolling mean), the evaluation mean
  length, the depth and the steps done: mean and standard deviation over the seeds.

``slimebot figures`` adds both to the report, in a section of their own (a report section
provider of :mod:`slimebot.results.cli`); :func:`axis_keys`, :func:`axis_figure` and
:func:`axis_table` give the same from Python.
"""

from __future__ import annotations

import argparse
import re
from pathlib import Path

import numpy as np
import pandas as pd

from slimebot.results.experiments import IDENTITY_KEYS, SEED, WELL_KNOWN_KEYS, experiment_of, facet_keys, flatten_config
from slimebot.results.figure_data import FigureData, Panel
from slimebot.results.figures import FigureOptions, Runs, fmt, length_label, length_series
from slimebot.results.loaders import Sweep
from slimebot.results.report import ReportSection
from slimebot.runlog.format import EPISODE, EVAL

# What the thesis's figures already compare (or what decides which experiment a job is)
COVERED_KEYS = (*WELL_KNOWN_KEYS, "curriculum.incremental", *IDENTITY_KEYS)


def axis_keys(sweep: Sweep) -> list[str]:
    """The keys the sweep varies that no thesis figure compares, and that are not merely a
    function of the seed or of the thesis's keys (a per-seed ``ppo.seed``, a 2v2 job's
    own PPO defaults). Keys that go together one to one (a ``ppo.preset`` and the
    ``ppo.n_steps`` it sets) are one axis, named by the first of :func:`axis_groups`."""
    return [group[0] for group in axis_groups(sweep)]


def axis_groups(sweep: Sweep) -> list[list[str]]:
    """The swept keys no thesis figure compares, those that go together one to one in a
    group each; a group's first key names it (one with names for values, such as a preset,
    if there is one)."""
    flat = [flatten_config(sweep.configs[j]) for j in sweep.jobs["job_id"]]
    thesis_axes = [k for k in COVERED_KEYS if k not in IDENTITY_KEYS]  # a job's name is one per job: no axis
    keys = [key for key in facet_keys(flat, thesis_axes) if key not in COVERED_KEYS]
    groups: list[list[str]] = []
    for key in keys:
        group = next((g for g in groups if _one_to_one(flat, g[0], key)), None)
        if group is None:
            groups.append([key])
        else:
            group.append(key)
    named = lambda key: not any(isinstance(c.get(key), str) for c in flat)  # False (first) for names
    return [sorted(group, key=named) for group in groups]


def _one_to_one(flat: list[dict], a: str, b: str) -> bool:
    pairs = {(str(c.get(a)), str(c.get(b))) for c in flat}
    return len(pairs) == len({x for x, _ in pairs}) == len({y for _, y in pairs})


def _panels(sweep: Sweep, key: str) -> list[tuple[str, list[str]]]:
    """(title, job ids) per experiment and per combination of the other varying keys."""
    jobs = list(sweep.jobs["job_id"])
    flat = {j: flatten_config(sweep.configs[j]) for j in jobs}
    out = []
    for experiment in sorted({experiment_of(sweep.configs[j]) for j in jobs}):
        members = [j for j in jobs if experiment_of(sweep.configs[j]) == experiment]
        others = facet_keys([flat[j] for j in members], [key])
        groups: dict[tuple, list[str]] = {}
        for j in members:
            groups.setdefault(tuple(str(flat[j].get(k)) for k in others), []).append(j)
        for values, group in sorted(groups.items()):
            where = ", ".join(f"{k.rsplit('.', 1)[-1]} {v}" for k, v in zip(others, values))
            out.append((experiment + (f": {where}" if where else ""), group))
    return out


def _by_value(sweep: Sweep, key: str, jobs: list[str]) -> dict:
    """The jobs of each value of ``key``, in the values' order (a job without the key: None)."""
    groups: dict = {}
    for j in jobs:
        groups.setdefault(flatten_config(sweep.configs[j]).get(key), []).append(j)
    return dict(sorted(groups.items(), key=lambda item: (item[0] is None, _order(item[0]))))


def _order(value):
    return (0, value, "") if isinstance(value, (int, float)) and not isinstance(value, bool) else (1, 0, str(value))


def stem_of(key: str) -> str:
    return re.sub(r"[^A-Za-z0-9.-]+", "_", key)


def axis_figure(sweep: Sweep, key: str, options: FigureOptions = FigureOptions()) -> FigureData:
    """The episode length per value of ``key``: a curve per value, mean and band over seeds."""
    companions = next((g[1:] for g in axis_groups(sweep) if g[0] == key), [])
    together = f" (with {', '.join(f'`{k}`' for k in companions)}, which go with it)" if companions else ""
    panels, shown = [], []
    for title, jobs in _panels(sweep, key):
        runs = Runs(sweep, jobs, options)
        series = []
        for value, members in _by_value(sweep, key, jobs).items():
            series += length_series(runs, members, f"{key} = {fmt(value)}")
        panels.append(Panel(title=title, ylabel=length_label(options), series=series))
        shown += jobs
    return FigureData(
        stem=f"fig-axis-{stem_of(key)}", number="", title=f"Episode length per value of {key}",
        caption=(f"One curve per value of `{key}`{together}, a swept key no thesis figure compares: the mean over seeds "
                 "with the band the legend names (a single job: its curve). One panel per experiment and "
                 "combination of the other keys that vary."),
        panels=panels, jobs=shown, columns=min(len(panels), 2))


def axis_table(sweep: Sweep, key: str, options: FigureOptions = FigureOptions()) -> pd.DataFrame:
    """Per panel and value of ``key``: jobs, seeds, and each job's final figures (mean and
    standard deviation over the seeds)."""
    rows = []
    for title, jobs in _panels(sweep, key):
        for value, members in _by_value(sweep, key, jobs).items():
            finals = pd.DataFrame([_final(sweep, j, options.window) for j in members])
            row = {"panel": title, key: value, "jobs": len(members),
                   "seeds": len({flatten_config(sweep.configs[j]).get(SEED) for j in members})}
            for column in ("length", "eval_length", "depth", "steps_done"):
                values = finals[column].dropna()
                row[f"{column}_mean"] = float(values.mean()) if len(values) else np.nan
                row[f"{column}_std"] = float(values.std(ddof=1)) if len(values) > 1 else (0.0 if len(values) else np.nan)
            rows.append(row)
    return pd.DataFrame(rows)


def _final(sweep: Sweep, job: str, window: int) -> dict:
    """One job at its end: rolling mean episode length, last evaluation, depth, steps."""
    episodes, evals = sweep.job_topic(EPISODE, job), sweep.job_topic(EVAL, job) if EVAL in sweep.loaded else None
    length = float(episodes["length"].iloc[-window:].mean()) if len(episodes) else np.nan
    depth = float(episodes["depth"].iloc[-1]) if len(episodes) else np.nan
    eval_length = float(evals["mean_length"].iloc[-1]) if evals is not None and len(evals) else np.nan
    done = sweep.jobs.set_index("job_id")["steps_done"]
    return {"length": length, "eval_length": eval_length, "depth": depth, "steps_done": float(done[job])}


def table_markdown(table: pd.DataFrame, key: str) -> str:
    def cell(row, column: str, spec: str) -> str:
        mean, std = row[f"{column}_mean"], row[f"{column}_std"]
        return "-" if pd.isna(mean) else f"{mean:{spec}} ± {std:{spec}}"

    lines = [f"| panel | {key} | jobs | seeds | episode length | eval length | depth | steps |", "|---" * 8 + "|"]
    for _, row in table.iterrows():
        lines.append(f"| {row['panel']} | {fmt(row[key])} | {row['jobs']} | {row['seeds']} | {cell(row, 'length', ',.0f')} "
                     f"| {cell(row, 'eval_length', ',.0f')} | {cell(row, 'depth', '.3g')} | {cell(row, 'steps_done', ',.0f')} |")
    return "\n".join(lines)


# ---- the report section (slimebot.results.cli's SECTION_PROVIDERS) ------------------------------------

def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--no-axes", action="store_true",
                        help="leave out the figure and table per swept key that no thesis figure compares")


def sections(args: argparse.Namespace, sweep: Sweep, out_dir: Path) -> list[ReportSection]:
    keys = [] if getattr(args, "no_axes", False) else axis_keys(sweep)
    if not keys:
        return []
    from slimebot.results.plotting import save_all

    options = FigureOptions(length=getattr(args, "length", "train"), window=getattr(args, "window", 100))
    formats = tuple(f.strip().lower() for f in getattr(args, "formats", "png").split(",") if f.strip())
    figures = [axis_figure(sweep, key, options) for key in keys]
    files = save_all(figures, Path(out_dir), formats, getattr(args, "workers", None))
    parts = []
    for key, figure, paths in zip(keys, figures, files):
        table = axis_table(sweep, key, options)
        stem = f"table-axis-{stem_of(key)}"
        markdown = table_markdown(table, key)
        table.to_csv(Path(out_dir) / f"{stem}.csv", index=False)
        (Path(out_dir) / f"{stem}.md").write_text(f"# Final figures per value of {key}\n\n{markdown}\n")
        image = next((p for p in paths if p.suffix in (".png", ".svg")), paths[0])
        parts += [f"### {key}", "", figure.caption, "", f"![{figure.title}]({image.name})", "",
                  " | ".join(f"[{p.name}]({p.name})" for p in paths), "", markdown, "",
                  f"[{stem}.md]({stem}.md) | [{stem}.csv]({stem}.csv)", ""]
    intro = ("The keys this sweep varies that no thesis figure compares: "
             + ", ".join(f"`{k}`" for k in keys) + ". Final figures: at each job's end, mean ± standard deviation "
             "over its seeds.")
    return [ReportSection("Swept keys the thesis figures do not cover", "\n".join([intro, "", *parts]))]
