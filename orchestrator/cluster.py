"""The cluster cost model of ``slimebot bench sweep --project`` (``docs/scaling.md``): a
program's wall time on N cores from its jobs' per-job rates and the measured rates of the
machinery.

A job takes its steps at its (mode, preset)'s rate (:func:`train_rates`: the figures of
``slimebot bench train --json``) plus the Dask overhead per task; the wall time is the
largest of (:func:`wall_time`):

- the jobs packed longest first onto the cores (:func:`slimebot.results.projection.pack`, the one
  projection the report and ``bench train`` make too), which is at least the longest job
  and at least the total core-time over the cores;
- the launcher: every job's claim to completion at its sustained jobs/s, plus the running
  jobs' progress writes and renewals (about one a second each) at its transactions/s;
- the filesystem: every checkpoint write at an assumed (or measured) rate.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

from slimebot.agents.bench import figures_by_mode
from slimebot.orchestrator.backend import DEFAULT_LEASE_S
from slimebot.orchestrator.sweep import read_sweep_file
from slimebot.orchestrator.worker import queue_writes_per_s
from slimebot.results.projection import CLUSTER_CORES, ProgramJob, job_seconds, pack
from slimebot.runlog.duration import HOUR_S, readable
from slimebot.runlog.errors import UserInputError

RATE_KEY = "steps_per_s_with_eval"  # the figure of `slimebot bench train --json` a job runs at
DEFAULT_FS_CHECKPOINTS_PER_S = 10.0


@dataclass(frozen=True)
class ClusterRates:
    """The measured (and assumed) rates a projection rests on."""

    launcher_jobs_per_s: float  # jobs claimed, run and completed a second (tiny jobs, sustained)
    launcher_transactions_per_s: float  # the queue's write transactions a second, sustained
    task_overhead_s: float  # a worker's time per Dask task beyond its job's
    fs_checkpoints_per_s: float  # checkpoint writes a second the shared filesystem takes
    # A running job's queue writes a second: progress (once a second) and renewals (4 a lease).
    queue_writes_per_job_s: float = queue_writes_per_s(DEFAULT_LEASE_S)


def program_jobs(sweep_files: Sequence[Path]) -> list[ProgramJob]:
    """Every job of these sweep files, read and validated as ``slimebot sweep run`` reads
    them (a file of ``--program`` may leave the job config's defaults out)."""
    return [ProgramJob.of(job.config) for path in sweep_files for job in read_sweep_file(path).jobs]


def train_rates(figures: dict[str, Any]) -> dict[tuple[str, str], float]:
    """(mode, preset) -> steps/s of one job on one core, from ``slimebot bench train --json``'s
    figures (by mode, then preset; :func:`slimebot.agents.bench.figures_by_mode` reads the older shape too)."""
    return {(mode, preset): result[RATE_KEY]
            for mode, presets in figures_by_mode(figures).items() for preset, result in presets.items()}


def cluster_rates(figures: dict[str, Any], fs_checkpoints_per_s: float) -> ClusterRates:
    """The rates of ``--launcher`` and ``--dask`` figures; of several launcher runs, the slowest."""
    runs = figures["launcher"]["runs"]
    return ClusterRates(
        launcher_jobs_per_s=min(run["sustained_jobs_per_s"] for run in runs),
        launcher_transactions_per_s=min(run["sustained_transactions_per_s"] for run in runs),
        task_overhead_s=figures["dask"]["worker_s_per_task"],
        fs_checkpoints_per_s=fs_checkpoints_per_s,
    )


def wall_time(durations: Sequence[float], checkpoints: int, cores: int, rates: ClusterRates) -> dict[str, Any]:
    """The wall time of independent jobs of these ``durations`` (seconds) on ``cores``, and
    what limits it: the largest of the jobs packed onto the cores (bounded below by the
    longest job and by the core-time over the cores), the launcher's time for their
    claims, completions, progress writes and renewals, and the filesystem's for their
    ``checkpoints``. Returns the wall time, the limit's name and each bound, in seconds."""
    core_s = sum(durations)
    bounds = {
        "longest job": max(durations, default=0.0),
        "cores": core_s / cores,
        "launcher": (len(durations) / rates.launcher_jobs_per_s
                     + core_s * rates.queue_writes_per_job_s / rates.launcher_transactions_per_s),
        "filesystem": checkpoints / rates.fs_checkpoints_per_s,
    }
    # The packing is the compute bound; it is named after the larger of its two lower bounds.
    compute = "longest job" if bounds["longest job"] >= bounds["cores"] else "cores"
    candidates = {compute: pack(list(durations), cores), "launcher": bounds["launcher"],
                  "filesystem": bounds["filesystem"]}
    limit = max(candidates, key=candidates.__getitem__)
    return {"cores": cores, "cores_used": min(cores, len(durations)), "wall_s": candidates[limit], "limit": limit,
            "packed_s": candidates[compute], "bounds_s": bounds}


def project_program(jobs: Sequence[ProgramJob], steps_per_s: dict[tuple[str, str], float], rates: ClusterRates,
                    cores: Sequence[int] = CLUSTER_CORES) -> dict[str, Any]:
    """A program's totals and its :func:`wall_time` on each number of ``cores``."""
    missing = sorted({(job.mode, job.preset) for job in jobs} - set(steps_per_s))
    if missing:
        mode, preset = missing[0]
        raise UserInputError(f"no per-job rate for {', '.join(f'{m} {p}' for m, p in missing)}: give "
                             f"--rate {mode}:{preset}=STEPS_PER_S, or --train-figures with that preset measured")
    durations = job_seconds(jobs, lambda job: steps_per_s[job.mode, job.preset], rates.task_overhead_s)
    checkpoints = sum(job.checkpoints for job in jobs)
    longest = max(range(len(jobs)), key=durations.__getitem__)
    return {
        "jobs": len(jobs), "steps": sum(job.steps for job in jobs), "core_hours": sum(durations) / HOUR_S,
        "checkpoints": checkpoints,
        "longest_job": {"mode": jobs[longest].mode, "preset": jobs[longest].preset, "steps": jobs[longest].steps,
                        "hours": durations[longest] / HOUR_S},
        "cores": [wall_time(durations, checkpoints, n, rates) for n in cores],
    }


def projection_markdown(name: str, program: dict[str, Any]) -> str:
    """One program's projection as Markdown: a line of totals, then a row per number of cores."""
    longest = program["longest_job"]
    lines = [f"**{name}**: {program['jobs']} jobs, {program['steps'] / 1e9:.2f} billion steps, "
             f"{program['core_hours']:,.0f} core-hours, {program['checkpoints']:,} checkpoint writes; the longest job "
             f"{longest['mode']} `{longest['preset']}`, {longest['steps'] / 1e6:g}M steps, "
             f"{readable(longest['hours'] * HOUR_S)}.", "",
             "| cores (used) | wall time | limited by | longest job | core-time / cores | launcher | filesystem |",
             "|---:|---:|---|---:|---:|---:|---:|"]
    for row in program["cores"]:
        bounds = row["bounds_s"]
        lines.append(f"| {row['cores']:,} ({row['cores_used']:,}) | {readable(row['wall_s'])} | {row['limit']} | "
                     + " | ".join(readable(bounds[key]) for key in ("longest job", "cores", "launcher", "filesystem"))
                     + " |")
    return "\n".join(lines)
