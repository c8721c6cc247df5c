"""A comparison for every swept key the thesis's figures do not cover.

The thesis's figures know its axes (``curriculum.delta``, ``curriculum.eta``, the initial
depth, the 2v2 reward); a sweep over anything else (``"ppo.learning_rate" = [3e-4, 1e-3]``,
``env.n_games``, ...) would only be split per value. Here each such key gets:

- a figure ``fig-axis-<key>``: the episode length against the steps, one curve per value of
  the key (the mean over seeds, with the band ``--band`` chooses, as the thesis's figures
  draw seeds: by default the 95% bootstrap interval of the mean, which with two or three
  seeds is narrower than the seeds' spread); one panel per experiment and per combination
  of the other keys that vary (so that only repeats are averaged);
- a table ``table-axis-<key>`` (markdown and CSV): per value (and panel), the jobs and
  seeds, and at each job's end the episode length (its rolling mean), the evaluation mean
  length, the depth it ended at and the steps it ran: mean and standard deviation over the
  seeds.

``slimebot figures`` puts both at the head of the report, before the thesis's claims (a
report section provider of :mod:`slimebot.results.cli`, whose section leads), and lists
them in its output; ``--per-value-figures`` adds the thesis's figures of each value, which
are otherwise left out (:func:`slimebot.results.figures.per_value_figures`).
:func:`axis_keys`, :func:`axis_figure` and :func:`axis_table` give the same from Python.
"""

from __future__ import annotations

import argparse
import re
from pathlib import Path

import numpy as np
import pandas as pd

from slimebot.results.experiments import (COVERED_KEYS, IDENTITY_KEYS, INIT_DEPTH, SEED, experiment_of, facet_keys,
                                          flatten_config)
from slimebot.results.figure_data import FigureData, Panel
from slimebot.results.figures import BAND_KINDS, FigureOptions, Runs, fmt, length_label, length_series, per_value_figures
from slimebot.results.jobfacts import final_depth
from slimebot.results.loaders import Sweep
from slimebot.results.report import ReportSection
from slimebot.runlog.format import CHECKPOINTS_DIR, EPISODE, EVAL, INCREMENT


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
                 f"with the {BAND_KINDS[options.band]} (a single job: its curve). One panel per experiment and "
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
    """One job at its end: rolling mean episode length, last evaluation, the depth it ended
    at (its last increment's, as ``sweep status`` and the per-seed figures say, not the
    depth its last training episode began at) and the steps it ran."""
    episodes, evals = sweep.job_topic(EPISODE, job), sweep.job_topic(EVAL, job) if EVAL in sweep.loaded else None
    length = float(episodes["length"].iloc[-window:].mean()) if len(episodes) else np.nan
    if INCREMENT in sweep.loaded:
        depth = final_depth(sweep.job_topic(INCREMENT, job), flatten_config(sweep.configs[job]).get(INIT_DEPTH, 0.0))
    else:
        depth = float(episodes["depth"].iloc[-1]) if len(episodes) else np.nan
    eval_length = float(evals["mean_length"].iloc[-1]) if evals is not None and len(evals) else np.nan
    return {"length": length, "eval_length": eval_length, "depth": depth, "steps_done": float(steps_run(sweep, job))}


# a checkpoint's file name holds its step (slimebot.agents.checkpoint.checkpoint_path)
_CHECKPOINT_NAME = re.compile(r"ckpt-(\d+)\.pt")


def steps_run(sweep: Sweep, job: str) -> int:
    """The steps the job has run: its newest checkpoint's (a job checkpoints at its end), or
    the last step its logs hold where that is later (a checkpoint lost, a job running). The
    logs alone read low: a job's last episode ends before its last rollout does."""
    logged = int(sweep.jobs.set_index("job_id")["steps_done"][job])
    folder = sweep.path / job / CHECKPOINTS_DIR
    names = (_CHECKPOINT_NAME.fullmatch(p.name) for p in folder.iterdir()) if folder.is_dir() else ()
    return max([logged, *(int(m.group(1)) for m in names if m)])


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
    parser.add_argument("--per-value-figures", action="store_true",
                        help="a sweep over keys no thesis figure compares: also draw the thesis's figures of "
                             "each of their values")


def sections(args: argparse.Namespace, sweep: Sweep, out_dir: Path, log=print) -> list[ReportSection]:
    """The comparison of each swept key (the report's leading section), and with
    ``--per-value-figures`` the thesis's figures of each value; ``log`` gets a line per file
    as ``slimebot figures`` prints them."""
    keys = [] if getattr(args, "no_axes", False) else axis_keys(sweep)
    if not keys:
        return []
    from slimebot.results.plotting import save_all

    options = FigureOptions(length=getattr(args, "length", "train"), window=getattr(args, "window", 100),
                            band=getattr(args, "band", "bootstrap"))
    formats = tuple(f.strip().lower() for f in getattr(args, "formats", "png").split(",") if f.strip())
    workers = getattr(args, "workers", None)
    figures = [axis_figure(sweep, key, options) for key in keys]
    files = save_all(figures, Path(out_dir), formats, workers)
    parts = []
    for key, figure, paths in zip(keys, figures, files):
        table = axis_table(sweep, key, options)
        stem = f"table-axis-{stem_of(key)}"
        markdown = table_markdown(table, key)
        table.to_csv(Path(out_dir) / f"{stem}.csv", index=False)
        (Path(out_dir) / f"{stem}.md").write_text(f"# Final figures per value of {key}\n\n{markdown}\n")
        log(f"figure {figure.stem}: " + ", ".join(p.name for p in paths))
        log(f"table  {stem}.md, .csv")
        image = next((p for p in paths if p.suffix in (".png", ".svg")), paths[0])
        parts += [f"### {key}", "", figure.caption, "", f"![{figure.title}]({image.name})", "",
                  " | ".join(f"[{p.name}]({p.name})" for p in paths), "", markdown, "",
                  f"[{stem}.md]({stem}.md) | [{stem}.csv]({stem}.csv)", ""]
    intro = ("What this sweep varies that no thesis figure compares: " + ", ".join(f"`{k}`" for k in keys)
             + ". The figures draw the mean over seeds with the " + BAND_KINDS[options.band] + "; the tables give, "
             "at each job's end (the depth it ended at, the steps it ran), the mean ± standard deviation over its "
             "seeds. The thesis's figures of each value are left out (`--per-value-figures` draws them).")
    out = [ReportSection("What this sweep varies", "\n".join([intro, "", *parts]), lead=True)]
    if getattr(args, "per_value_figures", False):
        out += _per_value_section(sweep, options, Path(out_dir), formats, workers, log)
    return out


def _per_value_section(sweep: Sweep, options: FigureOptions, out_dir: Path, formats: tuple[str, ...],
                       workers: int | None, log) -> list[ReportSection]:
    """The thesis's figures of each value of the swept keys, drawn and listed in a section."""
    from slimebot.results.figure_data import Skipped
    from slimebot.results.plotting import save_all

    items = per_value_figures(sweep, options)
    figures = [item for item in items if isinstance(item, FigureData)]
    lines = []
    for figure, paths in zip(figures, save_all(figures, out_dir, formats, workers)):
        log(f"figure {figure.stem}: " + ", ".join(p.name for p in paths))
        image = next((p for p in paths if p.suffix in (".png", ".svg")), paths[0])
        lines += [f"### {figure.stem}", "", f"**{figure.title}**", "", figure.caption, "",
                  f"![{figure.stem}]({image.name})", ""]
    lines += [f"- {item.stem}: {item.reason}" for item in items if isinstance(item, Skipped)]
    return [ReportSection("The thesis's figures per value", "\n".join(lines))] if lines else []
