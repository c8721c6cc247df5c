"""The index of a figures run: ``report.md``, listing every figure and table made (and every
figure skipped, with the reason), and which sweep and jobs each came from.

Other features add their own sections through :class:`ReportSection` (see
``slimebot.results.cli.SECTION_PROVIDERS``); they are appended after the figures, except a
leading one (``lead``: what a sweep over keys no thesis figure compares asks, from
:mod:`slimebot.results.axes`), which opens the report. Such a sweep is not a thesis
program: its report shows only the thesis's claims it decides, and names the rest in one line.
"""

from __future__ import annotations

import datetime as dt
from dataclasses import dataclass, field
from pathlib import Path

import pandas as pd

from slimebot.results.budget import projection_markdown
from slimebot.results.claims import NOT_ENOUGH, ClaimResult, claims_markdown
from slimebot.results.figure_data import FigureData, Skipped
from slimebot.results.experiments import flatten_config
from slimebot.results.figures import FIGURE_BY_NUMBER
from slimebot.results.loaders import Sweep

REPORT_NAME = "report.md"
CLAIMS_JSON = "claims.json"  # the claims, decided or not, beside the report (slimebot.results.cli writes it)
JOBS_SHOWN_INLINE = 6


@dataclass
class ReportSection:
    """A block of markdown with a heading; paths in it are relative to the report's folder."""

    title: str
    markdown: str
    lead: bool = False  # opens the report, before the claims and the thesis's figures


@dataclass
class TableResult:
    stem: str
    title: str
    markdown: str
    files: list[Path]
    jobs: list[str]


@dataclass
class MadeFigure:
    data: FigureData
    files: list[Path]


@dataclass
class SweepReport:
    sweep: Sweep
    figures: list[MadeFigure] = field(default_factory=list)
    skipped: list[Skipped] = field(default_factory=list)
    tables: list[TableResult] = field(default_factory=list)
    extra_sections: list[ReportSection] = field(default_factory=list)
    settings: dict[str, str] = field(default_factory=dict)
    claims: list[ClaimResult] = field(default_factory=list)
    history: list[str] = field(default_factory=list)       # slimebot.results.registry.decide_registered's lines
    digests: tuple[str, str] = ("", "")                    # the registered digest ("": none), the current one
    source: str = ""                                       # where the data came from (default: the sweep's path)


def _jobs_text(jobs: list[str]) -> str:
    if len(jobs) <= JOBS_SHOWN_INLINE:
        return "Jobs: " + ", ".join(f"`{j}`" for j in jobs)
    listing = ", ".join(f"`{j}`" for j in jobs)
    return f"<details><summary>{len(jobs)} jobs</summary>\n\n{listing}\n\n</details>"


def _job_table(jobs: pd.DataFrame, grid_keys: list[str]) -> str:
    columns = ["job_id", "experiment", *grid_keys, "steps_done", "total_steps", "finished", "segments"]
    lines = ["| " + " | ".join(columns) + " |", "|" + "---|" * len(columns)]
    for _, row in jobs.iterrows():
        cells = [row.get(c) for c in columns]
        lines.append("| " + " | ".join("" if v is None or (isinstance(v, float) and pd.isna(v)) else str(v) for v in cells) + " |")
    return "\n".join(lines)


SHAPING_KEYS = ("own_region_bonus", "teammate_region_penalty", "collision_penalty", "landing_penalty",
                "other_landing_penalty", "point_reward")


def team_settings_markdown(sweep: Sweep) -> str:
    """The region and shaping settings each 2v2 experiment's jobs ran with, as their job.toml has them."""
    rows: dict[tuple, list[str]] = {}
    for job, experiment in sweep.jobs.set_index("job_id")["experiment"].items():
        flat = flatten_config(sweep.configs[job])
        if flat.get("mode") != "2v2":
            continue
        key = (experiment, flat.get("env.reward", "common"), flat.get("env.region_axis", "(not recorded)"),
               flat.get("env.region_line", "thesis (made before env.region_line)"),
               *(flat.get(f"env.shaping.{k}", "(not recorded)") for k in SHAPING_KEYS))
        rows.setdefault(key, []).append(job)
    if not rows:
        return ""
    lines = ["| experiment | reward | region axis | region line | " + " | ".join(SHAPING_KEYS) + " | jobs |",
             "|---" * (5 + len(SHAPING_KEYS)) + "|"]
    lines += ["| " + " | ".join(str(v) for v in key) + f" | {len(jobs)} |" for key, jobs in sorted(rows.items(), key=str)]
    return "\n".join(lines + ["", "Region axis `auto`: along x when the depth stays 0, else z; the region line: who owns "
                               "z = 0 (docs/environment.md). The shaping constants apply to the shaped reward only."])


def undecided_lines(claims: list[ClaimResult]) -> list[str]:
    """One line per claim these logs cannot decide, with what it lacks."""
    lines = [f"- {c.section} `{c.id}`: {c.reason}" for c in claims if c.verdict == NOT_ENOUGH]
    return lines or ["Every claim was decided."]


def _decided_claims(claims: list[ClaimResult]) -> list[str]:
    """A sweep that asks its own question: the thesis's claims it decides, the rest in one line."""
    decided = [c for c in claims if c.verdict != NOT_ENOUGH]
    rest = (f"{len(claims) - len(decided)} of the thesis's {len(claims)} claims need data this sweep does not hold "
            f"(it varies keys the thesis does not); `{CLAIMS_JSON}` lists each with what it lacks.")
    if not decided:
        return ["## The thesis's claims", "", rest, ""]
    return ["## The thesis's claims this sweep decides", "", claims_markdown(decided), "", rest, ""]


def render(report: SweepReport) -> str:
    sweep = report.sweep
    out = [f"# Figures of sweep `{sweep.name}`", "",
           f"From {report.source or f'`{sweep.path}`'}: {len(sweep.jobs)} job(s); generated {dt.datetime.now(dt.timezone.utc):%Y-%m-%d %H:%M UTC}.", ""]
    if report.settings:
        out += ["Settings: " + "; ".join(f"{k} = {v}" for k, v in report.settings.items()), ""]
    counts = sweep.jobs.groupby("experiment").size()
    out += ["Experiments found: " + ", ".join(f"{name} ({n} jobs)" for name, n in counts.items()), ""]
    running = sweep.jobs[~sweep.jobs["finished"]]
    if len(running):
        out += [f"{len(running)} job(s) not finished: read up to their last closed segment. Where some seeds "
                "have no data yet, a mean over seeds is over those that have.", ""]
    if sweep.problems:
        out += ["## Problems in the logs", "", *[f"- {p}" for p in sweep.problems], "",
                "Every other job, and whatever of these jobs could be read, is still plotted.", ""]

    leading = [section for section in report.extra_sections if section.lead]
    for section in leading:
        out += [f"## {section.title}", "", section.markdown, ""]
    if report.claims and leading:
        out += _decided_claims(report.claims)
    elif report.claims:
        registered, current = report.digests
        under = (f"Decided under the claims registered when the sweep was launched (`claims-registered.json`, "
                 f"digest `{registered}`); the current code's digest is `{current}`"
                 + (" (the same)." if registered == current else ": the History section names what changed.")
                 if registered else f"The sweep registered no claims at launch; decided under the current code's "
                                    f"(digest `{current}`).")
        out += ["## The thesis's claims, checked against these logs", "",
                "Each finding of chapter 8 as a test the logs decide (`claims.json` holds the same, with the numbers "
                "behind each and the thesis's sentence it tests). Jobs not started yet are not counted. " + under, "",
                claims_markdown(report.claims), "", "## History", "",
                "Which claims changed after the sweep was launched, and what each change did to the verdict:", "",
                *report.history, ""]
        out += ["## What this budget cannot decide", "", *undecided_lines(report.claims), "",
                "What the thesis's full program would take at the rates these jobs ran:", "",
                projection_markdown(sweep), ""]
    settings = team_settings_markdown(sweep)
    if settings:
        out += ["## The 2v2 jobs' regions and shaping constants", "", settings, ""]
    out += ["## Contents", ""]
    for made in report.figures:   # in THESIS_FIGURES' order, each labelled with what its row says it shows
        number = made.data.number
        label = f"Fig. {number}: {FIGURE_BY_NUMBER[number].shows}" if number else made.data.title.split(":")[0]
        out.append(f"- [{made.data.stem}](#{made.data.stem.lower().replace('.', '')}): {label}, {len(made.data.jobs)} job(s)")
    for table in report.tables:
        out.append(f"- [{table.stem}](#{table.stem.lower().replace('.', '')}): table, {len(table.jobs)} job(s)")
    if report.skipped:
        out.append(f"- [skipped figures](#skipped-figures): {len(report.skipped)}")
    if report.claims and not leading:
        out.append("- [the thesis's claims](#the-thesiss-claims-checked-against-these-logs), and "
                   "[what this budget cannot decide](#what-this-budget-cannot-decide)")
    out.append("")

    for made in report.figures:
        links = " | ".join(f"[{p.suffix[1:].upper()}]({p.name})" for p in made.files)
        png = next((p for p in made.files if p.suffix == ".png"), None)
        out += [f"## {made.data.stem}", "", f"**{made.data.title}**", "", made.data.caption, ""]
        if png is not None:
            out += [f"![{made.data.stem}]({png.name})", ""]
        out += [links, "", _jobs_text(made.data.jobs), ""]
    for table in report.tables:
        out += [f"## {table.stem}", "", f"**{table.title}**", "", table.markdown, "",
                " | ".join(f"[{p.name}]({p.name})" for p in table.files), "", _jobs_text(table.jobs), ""]
    for section in report.extra_sections:
        if not section.lead:
            out += [f"## {section.title}", "", section.markdown, ""]
    if report.skipped:
        out += ["## Skipped figures", "", "Figures of the thesis these logs cannot support:", ""]
        out += [f"- {s.stem}" + (f" (Fig. {s.number})" if s.number else "") + f": {s.reason}" for s in report.skipped]
        out.append("")
    out += ["## Jobs", "", _job_table(sweep.jobs, sweep.grid_keys), ""]
    return "\n".join(out)


def write_report(report: SweepReport, out_dir: Path) -> Path:
    path = Path(out_dir) / REPORT_NAME
    path.write_text(render(report))
    return path
