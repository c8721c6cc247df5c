"""``slimebot figures --results DIR [--sweep NAME] --out DIR``: every thesis figure and the
table of eq. 6.4 that a sweep's logs support, as PNG and PDF, indexed by ``report.md``.

With several sweeps under ``--results`` (and no ``--sweep``), each gets its own folder
under ``--out`` and ``--out/report.md`` links their reports. ``--bundle FILE`` also writes
the sweep's results bundle (:mod:`slimebot.results.bundle`); ``--results`` given bundles
(``FILE [FILE ...]``, the parts of one program) makes the report from them, merged.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Protocol

import pandas as pd

from slimebot.results import axes, bundle, registry, replay_section
from slimebot.results.claims import LEFT_RANDOM_PLAY, NEAR_OPTIMAL, VERDICTS, claims_json
from slimebot.results.experiments import INCREMENTAL, STATIONARY, TEAM_3D
from slimebot.results.figure_data import FigureData, Skipped
from slimebot.results.figures import (BAND_KINDS, LENGTH_SOURCES, FigureOptions, build_figures, experiment_runs, figure_order,
                                      swept_keys)
from slimebot.results.loaders import Sweep, find_sweeps
from slimebot.results.plotting import FORMATS, save_all
from slimebot.results.report import REPORT_NAME, MadeFigure, ReportSection, SweepReport, TableResult, write_report
from slimebot.results.survival import km_markdown, km_table, leaving_figure, survival_figure
from slimebot.results.table import DEFAULT_THRESHOLD, heatmap_figure, job_times, summarize, table_markdown
from slimebot.runlog.errors import UserInputError


CACHE_DIR = ".decoded-segments"
CLAIMS_JSON = "claims.json"


class SectionProvider(Protocol):
    """An optional part of the report with its own flags (issue 7's replays plug in here)."""

    def add_arguments(self, parser: argparse.ArgumentParser) -> None: ...

    def sections(self, args: argparse.Namespace, sweep: Sweep, out_dir: Path) -> list[ReportSection]: ...


# Providers of extra report sections: append a module or object with the two methods above.
# Each adds its own (optional) flags and returns sections for a sweep; none runs unless
# its flag is given, so the plain command stays free of torch and agents/.
SECTION_PROVIDERS: list[SectionProvider] = [axes, replay_section]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--results", required=True, type=Path, nargs="+",
                        help="results folder (holding sweep folders, or one sweep folder), or one or more results "
                             f"bundles ({bundle.SUFFIX}): the parts of one program, decided as one")
    parser.add_argument("--sweep", help="the sweep's folder name under --results (default: every sweep found)")
    parser.add_argument("--out", required=True, type=Path, help="folder for the figures, tables and report.md")
    parser.add_argument("--length", choices=LENGTH_SOURCES, default="train",
                        help="episode length drawn: rolling mean of training episodes (the thesis's curves), "
                             "evaluation mean against the champion, or both (default: train)")
    parser.add_argument("--band", choices=sorted(BAND_KINDS), default="bootstrap",
                        help="the band around a mean over seeds: the 95%% bootstrap interval of the mean (default) "
                             "or one standard deviation")
    parser.add_argument("--window", type=int, default=100, help="training episodes in the rolling mean (default: 100)")
    parser.add_argument("--threshold", type=float, default=DEFAULT_THRESHOLD,
                        help="eq. 6.4 table: the mean evaluation length at full depth that counts as playing well "
                             f"(default: {DEFAULT_THRESHOLD:g})")
    parser.add_argument("--format", dest="formats", default=",".join(FORMATS),
                        help=f"comma-separated image formats (default: {','.join(FORMATS)})")
    parser.add_argument("--workers", type=int, default=None,
                        help="processes decoding logs and drawing (default: the number of cores)")
    parser.add_argument("--cache", type=Path, default=None,
                        help="folder keeping decoded log segments between runs, so that a re-run only decodes "
                             f"new segments (default: OUT/{CACHE_DIR})")
    parser.add_argument("--no-cache", action="store_true", help="decode every segment afresh and keep nothing")
    parser.add_argument("--bundle", type=Path, default=None,
                        help=f"also write the sweep's results bundle to this file (e.g. part-1{bundle.SUFFIX}): every "
                             "record the figures and claims read, the configs and /job records, the registration")
    parser.add_argument("--part", default="", help="the part of the program this bundle holds (default: the sweep's name)")
    parser.add_argument("--policies-mb", type=float, default=bundle.DEFAULT_POLICIES_MB,
                        help=f"final policies put in the bundle up to this many MB in all (default: "
                             f"{bundle.DEFAULT_POLICIES_MB:g}; 0: none)")
    for provider in SECTION_PROVIDERS:
        provider.add_arguments(parser)


def _thesis_facets(sweep: Sweep, experiment: str, options: FigureOptions, per_value: bool) -> list:
    """The experiment's facets, less those split by a key no thesis table compares (a sweep's
    own axis: its comparison figure has them) unless ``per_value`` (``--per-value-figures``)."""
    return [runs for runs in experiment_runs(sweep, experiment, options) if per_value or not swept_keys(runs)]


def eq64_tables(sweep: Sweep, options: FigureOptions, threshold: float, per_value: bool = False) -> list[tuple[TableResult, FigureData | Skipped, pd.DataFrame]]:
    """For every incremental experiment (and facet): the table, its heatmap and the per-job times."""
    out = []
    for experiment in (INCREMENTAL, TEAM_3D):
        for runs in _thesis_facets(sweep, experiment, options, per_value):
            tag = "" if experiment == INCREMENTAL else f"-{experiment}"
            stem = f"table-eq6.4{tag}{runs.suffix}"
            times = job_times(runs, threshold)
            title = (f"Eq. 6.4: f(delta, eta), the training steps of the {experiment} jobs to reach full depth "
                     f"(and then evaluation episodes of at least {threshold:g} steps){runs.facet}")
            table = TableResult(stem, title, table_markdown(times, threshold), [], times["job_id"].tolist())
            cells = times.groupby(["delta", "eta"]).ngroups
            heat_stem = f"fig-eq6.4{tag}{runs.suffix}"
            heat = (heatmap_figure(times, threshold, heat_stem, f"Eq. 6.4 as a heatmap: steps to full depth over (delta, eta){runs.facet}")
                    if cells > 1 else Skipped(heat_stem, "", "one (delta, eta) cell only; the table has it"))
            out.append((table, heat, times))
    return out


def km_tables(sweep: Sweep, options: FigureOptions, per_value: bool = False) -> list[tuple[TableResult, FigureData, pd.DataFrame]]:
    """For every incremental experiment (and facet): the Kaplan-Meier table of the time to full
    depth, its survival curves and the table's rows."""
    out = []
    for experiment in (INCREMENTAL, TEAM_3D):
        for runs in _thesis_facets(sweep, experiment, options, per_value):
            tag = "" if experiment == INCREMENTAL else f"-{experiment}"
            times = job_times(runs)
            title = f"Kaplan-Meier median steps to full depth of the {experiment} jobs, per (delta, eta){runs.facet}"
            table = TableResult(f"table-km{tag}{runs.suffix}", title, km_markdown(times), [], times["job_id"].tolist())
            curves = survival_figure(times, f"fig-km{tag}{runs.suffix}",
                                     f"Share of seeds not yet at full depth against steps (Kaplan-Meier){runs.facet}")
            out.append((table, curves, km_table(times)))
    return out


def make_figures(source: Path | list[Path], out_dir: Path, options: FigureOptions = FigureOptions(),
                 threshold: float = DEFAULT_THRESHOLD, formats: tuple[str, ...] = FORMATS,
                 workers: int | None = None, args: argparse.Namespace | None = None, log=print,
                 cache_dir: Path | None = None) -> SweepReport:
    """Load one sweep (its folder, or bundles of its parts), write every figure and table it
    supports and its report.md; with ``args.bundle``, the sweep's bundle too."""
    paths = [source] if isinstance(source, Path) else list(source)
    sweep, registered, parts = bundle.open_results(paths, workers=workers, cache_dir=cache_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    if args is not None and getattr(args, "bundle", None):
        bundle.write_bundle(sweep, args.bundle, args.part, args.policies_mb, log=log)
    for problem in sweep.problems:
        print(f"warning: {problem}", file=sys.stderr)
    report = SweepReport(sweep, settings={"length": options.length, "rolling window": f"{options.window} episodes",
                                          "bands": BAND_KINDS[options.band],
                                          "eq. 6.4 threshold": f"{threshold:g}"})
    items = build_figures(sweep, options)
    per_value = bool(getattr(args, "per_value_figures", False))
    for table, heat, times in eq64_tables(sweep, options, threshold, per_value):
        csv = out_dir / f"{table.stem}.csv"
        pd.concat([summarize(times, m).assign(measure=m) for m in ("full_depth", "long_play")]).to_csv(csv, index=False)
        jobs_csv = out_dir / f"{table.stem}-jobs.csv"
        times.to_csv(jobs_csv, index=False)
        (out_dir / f"{table.stem}.md").write_text(f"# {table.title}\n\n{table.markdown}\n")
        table.files = [out_dir / f"{table.stem}.md", csv, jobs_csv]
        report.tables.append(table)
        items.append(heat)
        log(f"table  {table.stem}.md, .csv")
    items += [leaving_figure(runs, {LEFT_RANDOM_PLAY: "left random play", NEAR_OPTIMAL: "near-optimal"})
              for runs in experiment_runs(sweep, STATIONARY, options)]
    for table, curves, rows in km_tables(sweep, options, per_value):
        csv = out_dir / f"{table.stem}.csv"
        rows.to_csv(csv, index=False)
        (out_dir / f"{table.stem}.md").write_text(f"# {table.title}\n\n{table.markdown}\n")
        table.files = [out_dir / f"{table.stem}.md", csv]
        report.tables.append(table)
        items.append(curves)
        log(f"table  {table.stem}.md, .csv")
    report.claims, report.history = registry.decide_registered(sweep, registered)
    report.digests = registry.status(registered)[:2]
    if parts:
        if len(paths) > 1:   # the parts of one program: name them all, not the first
            named = " and ".join(f"`{p}`" for p in paths) if len(paths) == 2 else f"`{paths[0]}` to `{paths[-1]}`"
            report.source = f"{len(paths)} bundles, merged ({named}; \"The parts\" lists each)"
        report.extra_sections.append(ReportSection("The parts", "The program's data come from these bundles, merged:\n\n"
                                                   + bundle.describe_parts(parts, sweep)))
    (out_dir / CLAIMS_JSON).write_text(json.dumps(claims_json(report.claims), indent=1) + "\n")
    log(f"claims {CLAIMS_JSON}: " + ", ".join(f"{sum(c.verdict == v for c in report.claims)} {v}" for v in VERDICTS))
    items.sort(key=lambda item: figure_order(item.stem))   # the thesis's order (THESIS_FIGURES), then the rest
    report.skipped = [item for item in items if isinstance(item, Skipped)]
    figures = [item for item in items if isinstance(item, FigureData)]
    for figure, files in zip(figures, save_all(figures, out_dir, formats, workers)):
        report.figures.append(MadeFigure(figure, files))
        log(f"figure {figure.stem}: " + ", ".join(p.name for p in files))
    for provider in SECTION_PROVIDERS:
        if args is not None:
            report.extra_sections += provider.sections(args, sweep, out_dir)
    path = write_report(report, out_dir)
    log(f"report {path}: {len(report.figures)} figure(s), {len(report.tables)} table(s), "
        f"{len(report.skipped)} skipped, {len(sweep.problems)} problem(s) in the logs")
    return report


def main(args: argparse.Namespace) -> int:
    formats = tuple(f.strip().lower() for f in args.formats.split(",") if f.strip())
    unknown = [f for f in formats if f not in ("png", "pdf", "svg")]
    if unknown or not formats:
        raise UserInputError(f"--format {args.formats!r}: choose from png, pdf, svg")
    if args.workers is not None and args.workers < 1:
        raise UserInputError(f"--workers must be at least 1, not {args.workers}")
    options = FigureOptions(length=args.length, window=args.window, band=args.band)
    if len(args.results) > 1 or bundle.is_bundle(args.results[0]):
        if args.bundle:
            raise UserInputError("--bundle writes a bundle from a sweep folder's logs; --results names bundles already")
        make_figures(args.results, args.out, options, args.threshold, formats, args.workers, args, cache_dir=None)
        return 0
    sweeps = find_sweeps(args.results[0], args.sweep)
    if len(sweeps) > 1 and args.bundle:
        raise UserInputError(f"--bundle writes one sweep's bundle; {args.results[0]} holds {len(sweeps)} sweeps: "
                             "choose one with --sweep")

    def cache_for(out_dir: Path) -> Path | None:   # keys hold the segments' paths: one folder may serve all
        return None if args.no_cache else (args.cache or out_dir / CACHE_DIR)

    if len(sweeps) == 1:
        make_figures(sweeps[0], args.out, options, args.threshold, formats, args.workers, args, cache_dir=cache_for(args.out))
        return 0
    index = ["# Figures", "", f"Sweeps under `{args.results[0]}`:", ""]
    for sweep_dir in sweeps:
        print(f"sweep {sweep_dir.name}", file=sys.stderr)
        out_dir = args.out / sweep_dir.name
        report = make_figures(sweep_dir, out_dir, options, args.threshold, formats, args.workers, args,
                              cache_dir=cache_for(out_dir))
        index.append(f"- [{sweep_dir.name}]({sweep_dir.name}/{REPORT_NAME}): {len(report.figures)} figure(s), "
                     f"{len(report.tables)} table(s), {len(report.skipped)} skipped")
    (args.out / REPORT_NAME).write_text("\n".join(index) + "\n")
    print(f"index {args.out / REPORT_NAME}")
    return 0
