"""``slimebot bench sweep``: how the orchestrator scales, what it costs, and what a cluster would take.

With no mode flag, the two measurements of a small machine:

1. Worker scaling: the same identical training jobs (the real trainer, 1v1, one per seed)
   run with 1 and with 2 local worker processes; the aggregate rate is all their steps
   over the wall-clock time from launch to the last job done (worker start-up included).
   Target: 2 workers at least 1.8 times 1 worker on 2 cores. Also shown: the sum of the
   jobs' own rates while they run side by side (start-up left out), and the CPU time the
   workers got (on a machine shared with other work, how many cores they really had).
   ``--steps`` (131,072) per job, ``--jobs`` (2) jobs.
2. Queue overhead: what the queue adds to a job, measured on a real queue file: one
   claim, heartbeat start and stop, completion (from :func:`run_claimed_job` with a job
   that does nothing), plus a minute's worth of progress writes (one a second) and lease
   renewals. Target: under 1% of a one-minute job. ``--queue-jobs`` (200) jobs.

The cluster arithmetic of docs/scaling.md, one flag each (given together, they run in this
order, and only they run):

3. ``--launcher``: the queue's sustained rate under contention. ``--launcher-jobs``
   (2,000) tiny jobs (:func:`tiny_job`: one lease renewal and one progress report, no
   work) run by the real :class:`~slimebot.orchestrator.local.LocalBackend` on one queue file,
   once for each count in ``--launcher-workers`` (1 and 4 worker processes). A tiny job
   is :data:`TRANSACTIONS_PER_TINY_JOB` write transactions: its claim, the renewal, its
   progress report and the final one, its completion. *Sustained*: the jobs finished
   between the 10th and the 90th percentile of the finish times, over that time, so that
   the workers' start-up and the last ones running dry are left out (the wall-clock
   rate, with them, is printed too).
4. ``--dask``: the Dask backend's overhead per task. ``--dask-jobs`` (200) tiny jobs
   through :class:`~slimebot.orchestrator.dask_backend.DaskBackend` on a ``distributed.LocalCluster``
   of ``--dask-workers`` (2) single-thread worker processes on 127.0.0.1, started before
   the clock starts. A tiny job does nothing, so all its time is overhead (the launcher's
   grant, the job's own process, the result): ``wall_per_task_s`` = wall / jobs, and
   ``worker_s_per_task`` = wall x workers / jobs, the time a worker spends per task,
   which every job on a cluster pays once.
5. ``--project``: the wall time of each program on ``--cores`` (16, 128, 1,024): the
   thesis program (``sweeps/thesis-*.toml``, 129 jobs) and the reproduction program
   (``sweeps/repro.toml``, 54 jobs), or those given as ``--program NAME=SWEEP.toml,...``.
   A job takes its steps at its (mode, preset)'s rate plus the Dask overhead per task;
   the wall time is the largest of (:func:`wall_time`):

   - the jobs packed longest first onto the cores (:func:`slimebot.results.budget.pack`), which is
     at least the longest job and at least the total core-time over the cores;
   - the launcher: every job's claim to completion at its sustained jobs/s, plus the
     running jobs' progress writes and renewals (about one a second each) at its
     transactions/s (the slowest of the ``--launcher`` runs);
   - the filesystem: every checkpoint write at ``--fs-checkpoints-per-s`` (an assumption,
     10 a second, unless you measured your shared filesystem).

   The per-job rates are inputs: ``--train-figures FILE`` (what ``slimebot bench train
   --json`` printed; its ``steps_per_s_with_eval``, one job on one core) and/or
   ``--rate [MODE:]PRESET=STEPS_PER_S`` (MODE 1v1 unless given; it overrides the file).
   The launcher and Dask figures are measured in the same run (``--launcher --dask``) or
   read from ``--sweep-figures FILE`` (the ``--json`` of such a run). The projection
   prints as Markdown tables.

Every mode prints plain figures, or one JSON object with ``--json``::

    slimebot bench train --json > train.json                   # per-job steps/s per preset
    slimebot bench sweep --launcher --dask --json > sweep.json
    slimebot bench sweep --project --train-figures train.json --sweep-figures sweep.json
"""

from __future__ import annotations

import argparse
import atexit
import contextlib
import json
import math
import os
import resource
import shutil
import sys
import tempfile
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, Callable, Sequence

from slimebot.orchestrator.local import LocalBackend
from slimebot.orchestrator.queue import QUEUE_FILENAME, JobQueue, JobRow, new_owner_id
from slimebot.orchestrator.backend import DEFAULT_LEASE_S, DEFAULT_MAX_ATTEMPTS
from slimebot.orchestrator.worker import queue_writes_per_s, run_claimed_job
from slimebot.runlog.errors import UserInputError
from slimebot.runlog.game import MODES

MINUTE_S = 60.0
HOUR_S = 3600.0

# The tiny job of --launcher and --dask (see tiny_job), and the write transactions each one is:
# its claim, its renewals, its progress reports plus the final report (ProgressReporter.flush),
# its completion. tests/test_orchestrator_bench.py counts them.
TINY_JOB_FUNCTION = "slimebot.orchestrator.bench:tiny_job"
TINY_RENEWALS = 1
TINY_PROGRESS_REPORTS = 1
TRANSACTIONS_PER_TINY_JOB = 1 + TINY_RENEWALS + TINY_PROGRESS_REPORTS + 1 + 1
SUSTAINED_WINDOW = (0.1, 0.9)  # the share of the finish times a sustained rate is timed between

SWEEPS_DIR = Path(__file__).resolve().parents[1] / "sweeps"
PROGRAMS: dict[str, tuple[str, ...]] = {
    "thesis": ("thesis-stationary.toml", "thesis-incremental.toml", "thesis-team-2d.toml", "thesis-team-3d.toml"),
    "repro": ("repro.toml",),
}
PROJECTION_CORES = (16, 128, 1024)
RATE_KEY = "steps_per_s_with_eval"  # the figure of `slimebot bench train --json` a job runs at
DEFAULT_FS_CHECKPOINTS_PER_S = 10.0


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--json", action="store_true", help="print the figures as JSON")
    default = parser.add_argument_group("worker scaling and queue overhead (what runs when no mode flag is given)")
    default.add_argument("--steps", type=int, default=131_072, help="training steps per job (default 131072)")
    default.add_argument("--jobs", type=int, default=2, help="identical jobs per run (default 2)")
    default.add_argument("--queue-jobs", type=int, default=200, help="jobs for the queue overhead (default 200)")

    launcher = parser.add_argument_group("--launcher: the queue's sustained rate")
    launcher.add_argument("--launcher", action="store_true",
                          help="measure the sustained claim/renew/progress/finish rate with many tiny jobs")
    launcher.add_argument("--launcher-jobs", type=_positive_int, default=2000, metavar="N",
                          help="tiny jobs per run (default 2000)")
    launcher.add_argument("--launcher-workers", type=_positive_int, nargs="+", default=[1, 4], metavar="N",
                          help="local worker processes on the one queue file, one run each (default 1 4)")

    dask = parser.add_argument_group("--dask: the Dask backend's overhead per task")
    dask.add_argument("--dask", action="store_true", help="measure the overhead per task on a local Dask cluster")
    dask.add_argument("--dask-jobs", type=_positive_int, default=200, metavar="N",
                      help="tiny jobs (default 200; each takes a worker about a second)")
    dask.add_argument("--dask-workers", type=_positive_int, default=2, metavar="N",
                      help="single-thread worker processes of the LocalCluster (default 2)")

    project = parser.add_argument_group("--project: the programs' wall time on a cluster")
    project.add_argument("--project", action="store_true", help="project the programs onto --cores")
    project.add_argument("--train-figures", type=Path, metavar="FILE",
                         help="per-job rates: the output of 'slimebot bench train --json'")
    project.add_argument("--rate", type=parse_rate, action="append", default=[], metavar="[MODE:]PRESET=STEPS_PER_S",
                         help="a per-job rate (MODE 1v1 unless given), over --train-figures; repeat for each")
    project.add_argument("--sweep-figures", type=Path, metavar="FILE",
                         help="launcher and Dask figures: the --json of an earlier '--launcher --dask' run")
    project.add_argument("--cores", type=_positive_int, nargs="+", default=list(PROJECTION_CORES), metavar="N",
                         help="core counts to project onto (default 16 128 1024)")
    project.add_argument("--fs-checkpoints-per-s", type=_positive_float, default=DEFAULT_FS_CHECKPOINTS_PER_S,
                         metavar="RATE", help="checkpoint writes a second the shared filesystem takes "
                         f"(default {DEFAULT_FS_CHECKPOINTS_PER_S:g}: an assumption, not a measurement)")
    project.add_argument("--program", type=parse_program, action="append", default=[], metavar="NAME=SWEEP[,SWEEP]",
                         help="project these sweep files as one program, instead of the thesis and repro programs")


def _positive_int(text: str) -> int:
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"{text}: give a whole number of at least 1")
    return value


def _positive_float(text: str) -> float:
    value = float(text)
    if not (value > 0 and math.isfinite(value)):
        raise argparse.ArgumentTypeError(f"{text}: give a positive number")
    return value


def parse_rate(text: str) -> tuple[tuple[str, str], float]:
    """``"2v2:thesis=1500"`` -> ``(("2v2", "thesis"), 1500.0)``; ``"fast=44000"`` is 1v1."""
    key, equals, value = text.partition("=")
    mode, colon, preset = key.rpartition(":")
    mode = mode if colon else "1v1"
    if not equals or not preset or mode not in MODES:
        raise argparse.ArgumentTypeError(f"{text!r}: write [MODE:]PRESET=STEPS_PER_S, MODE one of {', '.join(MODES)}")
    return (mode, preset), _positive_float(value)


def parse_program(text: str) -> tuple[str, list[Path]]:
    """``"mine=a.toml,b.toml"`` -> ``("mine", [Path("a.toml"), Path("b.toml")])``."""
    name, equals, files = text.partition("=")
    paths = [Path(f) for f in files.split(",") if f]
    if not equals or not name or not paths:
        raise argparse.ArgumentTypeError(f"{text!r}: write NAME=SWEEP.toml[,SWEEP.toml...]")
    return name, paths


def bench_job_sweep(steps: int, jobs: int) -> dict:
    """A sweep of ``jobs`` identical 1v1 jobs (seeds 0..jobs-1) of ``steps`` steps."""
    return {
        "sweep": {"name": "bench"},
        "base": {"mode": "1v1", "total_steps": steps, "checkpoint_every": max(steps // 4, 4096),
                 "curriculum": {"stuck": True, "init_depth": 0.0, "eval_every": max(steps // 2, 4096),
                                "eval_episodes": 10},
                 "ppo": {"preset": "parallel"}},
        "grid": {"seed": list(range(jobs))},
    }


def measure_scaling(workers: int, steps: int, jobs: int, folder: Path) -> dict:
    from slimebot.orchestrator.sweep import parse_sweep

    sweep = parse_sweep(bench_job_sweep(steps, jobs), source="<bench sweep>")
    sweep_dir = folder / f"workers-{workers}"
    sweep_dir.mkdir(parents=True)
    db = sweep_dir / "queue.sqlite"
    with JobQueue(db, create=True) as queue:
        queue.add_jobs((job.id, job.config) for job in sweep.jobs)
    cpu_before = children_cpu_s()
    started = time.perf_counter()
    LocalBackend(workers=workers).run(db, sweep_dir)
    wall = time.perf_counter() - started
    cpu_s = children_cpu_s() - cpu_before
    with JobQueue(db) as queue:
        rows = queue.jobs()
    if any(row.state != "done" for row in rows):
        raise RuntimeError(f"bench jobs did not finish: {[(r.id, r.state, r.error) for r in rows]}")
    per_job = [row.steps_per_s for row in rows if row.steps_per_s]
    mean_job_rate = sum(per_job) / len(per_job) if per_job else 0.0
    return {"workers": workers, "jobs": jobs, "steps": steps * jobs, "wall_s": wall, "cpu_s": cpu_s,
            "cores_used": cpu_s / wall, "steps_per_s": steps * jobs / wall,
            "mean_job_steps_per_s": mean_job_rate,
            # the jobs' own rates (the trainer's, from its start) summed over the jobs that run at once
            "steady_steps_per_s": mean_job_rate * min(workers, jobs)}


def children_cpu_s() -> float:
    """The CPU seconds (user and system) of this process's reaped children: the workers'."""
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def _no_work(config, out_dir, job_id, on_progress) -> str:
    on_progress({"steps_done": 1, "steps_total": 1, "depth": 0.0})
    return "done"


def measure_queue_overhead(n_jobs: int, folder: Path) -> dict:
    db = folder / "overhead.sqlite"
    owner = new_owner_id("bench")
    with JobQueue(db, create=True) as queue:
        queue.add_jobs((f"job{i:05d}", {"total_steps": 1}) for i in range(n_jobs))
        started = time.perf_counter()
        while (job := queue.claim(owner, DEFAULT_LEASE_S, DEFAULT_MAX_ATTEMPTS)) is not None:
            run_claimed_job(queue, job, folder, owner, DEFAULT_LEASE_S, DEFAULT_MAX_ATTEMPTS, _no_work)
        per_job = (time.perf_counter() - started) / n_jobs

        queue.add_jobs([("progress", {})])
        queue.claim(owner, DEFAULT_LEASE_S, DEFAULT_MAX_ATTEMPTS, job_id="progress")
        progress = {"steps_done": 1, "steps_total": 2, "depth": 0.0, "last_eval_length": 400.0,
                    "champion_generation": 1, "steps_per_s": 1000.0, "checkpoint_step": 0}
        started = time.perf_counter()
        for _ in range(n_jobs):
            queue.report_progress("progress", owner, progress)
            queue.renew("progress", owner, DEFAULT_LEASE_S)
        per_write = (time.perf_counter() - started) / (2 * n_jobs)
    writes_per_minute = MINUTE_S * queue_writes_per_s(DEFAULT_LEASE_S)  # progress + heartbeats
    minute_job = per_job + writes_per_minute * per_write
    return {"per_job_s": per_job, "per_write_s": per_write, "writes_per_minute_job": writes_per_minute,
            "minute_job_overhead_s": minute_job, "minute_job_overhead_percent": 100.0 * minute_job / MINUTE_S}


# ---- --launcher and --dask: tiny jobs, so that what is timed is the machinery -------------------

_tiny_job_queues: dict[str, JobQueue] = {}  # per worker process: one connection, as its heartbeat keeps one


def tiny_job(config: dict[str, Any], out_dir: Path, job_id: str, on_progress: Callable[[dict], None]) -> str:
    """A job function that does no work: ``config["renewals"]`` lease renewals on the queue at
    ``config["queue"]`` and ``config["progress_reports"]`` progress reports, then done.

    A real job's heartbeat renews once a quarter lease, never within the milliseconds a
    tiny job lasts; so the job renews its own lease (as its owner, read from the queue),
    which is the heartbeat's transaction from the same process. Through Dask the job
    processes never open the queue (``renewals`` 0): the launcher renews for them."""
    if config["renewals"]:
        queue = _tiny_job_queues.get(config["queue"])
        if queue is None:
            queue = _tiny_job_queues[config["queue"]] = JobQueue(config["queue"])
            atexit.register(queue.close)
        owner = queue.job(job_id).lease_owner
        for _ in range(config["renewals"]):
            queue.renew(job_id, owner, config["lease_s"])
    total = config["progress_reports"]
    for step in range(1, total + 1):
        # a new checkpoint step each time: ProgressReporter writes each report at once
        on_progress({"steps_done": step, "steps_total": total, "checkpoint_step": step})
    return "done"


def add_tiny_jobs(db: Path, jobs: int, renewals: int, lease_s: float) -> None:
    """A new queue at ``db`` of ``jobs`` tiny jobs (``tiny-00000``, ...)."""
    config = {"queue": str(db), "renewals": renewals, "progress_reports": TINY_PROGRESS_REPORTS, "lease_s": lease_s}
    with JobQueue(db, create=True) as queue:
        queue.add_jobs((f"tiny-{i:05d}", config) for i in range(jobs))


def done_once(db: Path) -> list[JobRow]:
    """The queue's jobs, each checked done on its first claim (raises ``RuntimeError`` otherwise)."""
    with JobQueue(db) as queue:
        rows = queue.jobs()
    wrong = [(row.id, row.state, row.attempts, row.error) for row in rows if (row.state, row.attempts) != ("done", 1)]
    if wrong:
        raise RuntimeError(f"{len(wrong)} bench job(s) did not end done on their first attempt: {wrong[:5]}")
    return rows


def sustained_rate(finish_times: Sequence[float], window: tuple[float, float] = SUSTAINED_WINDOW) -> float:
    """Jobs per second between two percentiles of the finish times: the rate with every
    worker going, without their start-up or the end, when the last ones run dry."""
    times = sorted(finish_times)
    first, last = (round(share * (len(times) - 1)) for share in window)
    span = times[last] - times[first] if times else 0.0
    if span <= 0:
        raise UserInputError(f"{len(times)} finish times are too few to time a sustained rate; run more jobs")
    return (last - first) / span


def measure_launcher(jobs: int, workers: int, folder: Path, lease_s: float = DEFAULT_LEASE_S) -> dict[str, Any]:
    """The queue's rate: ``jobs`` tiny jobs run by ``workers`` local worker processes on one queue file."""
    run_dir = folder / f"launcher-{workers}"
    run_dir.mkdir(parents=True)
    db = run_dir / QUEUE_FILENAME
    add_tiny_jobs(db, jobs, TINY_RENEWALS, lease_s)
    cpu_before = children_cpu_s()
    started = time.perf_counter()
    LocalBackend(workers=workers, lease_s=lease_s, job_function=TINY_JOB_FUNCTION).run(db, run_dir)
    wall = time.perf_counter() - started
    cpu_s = children_cpu_s() - cpu_before
    sustained = sustained_rate([row.finished for row in done_once(db)])
    return {"workers": workers, "jobs": jobs, "wall_s": wall, "cpu_s": cpu_s, "jobs_per_s": jobs / wall,
            "sustained_jobs_per_s": sustained,
            "sustained_transactions_per_s": sustained * TRANSACTIONS_PER_TINY_JOB}


def measure_dask_overhead(jobs: int, workers: int, folder: Path, lease_s: float = DEFAULT_LEASE_S) -> dict[str, Any]:
    """The Dask backend's overhead per task: ``jobs`` tiny jobs on a LocalCluster of ``workers``
    single-thread worker processes on 127.0.0.1 (its start-up is not timed)."""
    from distributed import Client, LocalCluster

    from slimebot.orchestrator.dask_backend import DaskBackend

    run_dir = folder / "dask"
    run_dir.mkdir(parents=True)
    db = run_dir / QUEUE_FILENAME
    add_tiny_jobs(db, jobs, 0, lease_s)
    with (LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, host="127.0.0.1",
                       dashboard_address=None) as cluster,
          Client(cluster) as client):
        client.wait_for_workers(workers)
        started = time.perf_counter()
        with contextlib.redirect_stdout(sys.stderr):  # its "Dask dashboard: ..." line: --json prints one object
            DaskBackend(client=client, lease_s=lease_s, job_function=TINY_JOB_FUNCTION).run(db, run_dir)
        wall = time.perf_counter() - started
    done_once(db)
    return {"workers": workers, "jobs": jobs, "wall_s": wall, "jobs_per_s": jobs / wall,
            "wall_per_task_s": wall / jobs, "worker_s_per_task": wall * workers / jobs}


# ---- --project: the programs on N cores -----------------------------------------------------


@dataclass(frozen=True)
class ProgramJob:
    """What the projection needs of one job of a sweep."""

    mode: str
    preset: str
    steps: int
    checkpoints: int  # checkpoint writes: one every checkpoint_every steps, and one at the end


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
    """Every job of these sweep files (read and validated as ``slimebot sweep run`` reads them)."""
    # Imported here: the sweep files need the job config (and the game), which the tiny
    # jobs' processes, importing this module for tiny_job, should not pay for.
    from slimebot.orchestrator.sweep import read_sweep_file

    jobs = []
    for path in sweep_files:
        for job in read_sweep_file(path).jobs:
            config = job.config
            jobs.append(ProgramJob(mode=config["mode"], preset=config["ppo"]["preset"], steps=config["total_steps"],
                                   checkpoints=config["total_steps"] // config["checkpoint_every"] + 1))
    return jobs


def train_rates(figures: dict[str, Any]) -> dict[tuple[str, str], float]:
    """(mode, preset) -> steps/s of one job on one core, from ``slimebot bench train --json``'s figures
    (1v1 presets at the top, 2v2 ones under ``"2v2"``; ``"trained"``, late in training, is no preset)."""
    rates = {}
    for key, value in figures.items():
        if key == "2v2":
            rates.update({("2v2", preset): result[RATE_KEY] for preset, result in value.items()})
        elif key != "trained":
            rates[("1v1", key)] = value[RATE_KEY]
    return rates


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
    from slimebot.results.budget import pack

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
                    cores: Sequence[int] = PROJECTION_CORES) -> dict[str, Any]:
    """A program's totals and its :func:`wall_time` on each number of ``cores``."""
    missing = sorted({(job.mode, job.preset) for job in jobs} - set(steps_per_s))
    if missing:
        mode, preset = missing[0]
        raise UserInputError(f"no per-job rate for {', '.join(f'{m} {p}' for m, p in missing)}: give "
                             f"--rate {mode}:{preset}=STEPS_PER_S, or --train-figures with that preset measured")
    durations = [job.steps / steps_per_s[job.mode, job.preset] + rates.task_overhead_s for job in jobs]
    checkpoints = sum(job.checkpoints for job in jobs)
    longest = max(range(len(jobs)), key=durations.__getitem__)
    return {
        "jobs": len(jobs), "steps": sum(job.steps for job in jobs), "core_hours": sum(durations) / HOUR_S,
        "checkpoints": checkpoints,
        "longest_job": {"mode": jobs[longest].mode, "preset": jobs[longest].preset, "steps": jobs[longest].steps,
                        "hours": durations[longest] / HOUR_S},
        "cores": [wall_time(durations, checkpoints, n, rates) for n in cores],
    }


def readable_duration(seconds: float) -> str:
    """Seconds as a reader wants them: ``"42 s"``, ``"7.5 min"``, ``"31.2 h"``, ``"9.1 days"``."""
    if seconds < MINUTE_S:
        return f"{seconds:.2g} s" if seconds < 1 else f"{seconds:.0f} s"
    if seconds < HOUR_S:
        return f"{seconds / MINUTE_S:.1f} min"
    if seconds < 72 * HOUR_S:
        return f"{seconds / HOUR_S:.1f} h"
    return f"{seconds / (24 * HOUR_S):.1f} days"


def projection_markdown(name: str, program: dict[str, Any]) -> str:
    """One program's projection as Markdown: a line of totals, then a row per number of cores."""
    longest = program["longest_job"]
    lines = [f"**{name}**: {program['jobs']} jobs, {program['steps'] / 1e9:.2f} billion steps, "
             f"{program['core_hours']:,.0f} core-hours, {program['checkpoints']:,} checkpoint writes; the longest job "
             f"{longest['mode']} `{longest['preset']}`, {longest['steps'] / 1e6:g}M steps, "
             f"{readable_duration(longest['hours'] * HOUR_S)}.", "",
             "| cores (used) | wall time | limited by | longest job | core-time / cores | launcher | filesystem |",
             "|---:|---:|---|---:|---:|---:|---:|"]
    for row in program["cores"]:
        bounds = row["bounds_s"]
        lines.append(f"| {row['cores']:,} ({row['cores_used']:,}) | {readable_duration(row['wall_s'])} | {row['limit']} | "
                     + " | ".join(readable_duration(bounds[key]) for key in ("longest job", "cores", "launcher", "filesystem"))
                     + " |")
    return "\n".join(lines)


# ---- the command --------------------------------------------------------------------------


def _load_json(path: Path, what: str) -> dict[str, Any]:
    try:
        return json.loads(Path(path).read_text())
    except json.JSONDecodeError as err:
        raise UserInputError(f"{path}: not JSON ({err}); give the --json output of {what}") from None


def _projection_inputs(args: argparse.Namespace) -> tuple[dict[tuple[str, str], float], dict[str, Any]]:
    """The per-job rates and the earlier sweep figures a projection needs, checked before anything is measured."""
    steps_per_s = train_rates(_load_json(args.train_figures, "'slimebot bench train'")) if args.train_figures else {}
    steps_per_s.update(dict(args.rate))
    if not steps_per_s:
        raise UserInputError("--project needs the per-job rates: --train-figures FILE (of 'slimebot bench train --json') "
                             "or --rate [MODE:]PRESET=STEPS_PER_S")
    earlier = _load_json(args.sweep_figures, "'slimebot bench sweep --launcher --dask'") if args.sweep_figures else {}
    for mode in ("launcher", "dask"):
        if not getattr(args, mode) and mode not in earlier:
            raise UserInputError(f"--project needs the {mode} figures: add --{mode}, or --sweep-figures FILE of a run with it")
    return steps_per_s, earlier


def _plural(count: int, noun: str, suffix: str = "s") -> str:
    return f"{count} {noun}{suffix if count != 1 else ''}"


def print_figures(figures: dict[str, Any]) -> None:
    """The figures of --launcher, --dask and --project, plainly."""
    print(f"slimebot bench sweep ({figures['cores']} cores, load average {figures['load_average_1min']:.1f})")
    if "launcher" in figures:
        for run in figures["launcher"]["runs"]:
            print(f"  launcher, {_plural(run['workers'], 'worker process', 'es')} on one queue: {run['jobs']:,} tiny jobs in "
                  f"{run['wall_s']:.1f} s = {run['jobs_per_s']:,.0f} jobs/s, start-up included; sustained "
                  f"{run['sustained_jobs_per_s']:,.0f} jobs/s = {run['sustained_transactions_per_s']:,.0f} queue "
                  f"transactions/s ({TRANSACTIONS_PER_TINY_JOB} a job: claim, {_plural(TINY_RENEWALS, 'renewal')}, "
                  f"{_plural(TINY_PROGRESS_REPORTS + 1, 'progress write')}, completion; "
                  f"the workers got {run['cpu_s'] / run['wall_s']:.2f} cores)")
    if "dask" in figures:
        dask = figures["dask"]
        print(f"  Dask, LocalCluster of {dask['workers']} single-thread workers: {dask['jobs']:,} tiny jobs in "
              f"{dask['wall_s']:.1f} s = {dask['wall_per_task_s']:.3f} s of wall per task, "
              f"{dask['worker_s_per_task']:.3f} s of a worker's time per task")
    if "projection" in figures:
        rates = figures["projection"]["rates"]
        print(f"\nProjection (one job per core; launcher {rates['launcher_jobs_per_s']:,.0f} jobs/s and "
              f"{rates['launcher_transactions_per_s']:,.0f} transactions/s, {rates['queue_writes_per_job_s']:.2f} "
              f"writes a second per running job; Dask {rates['task_overhead_s']:.2f} s per task; filesystem "
              f"{rates['fs_checkpoints_per_s']:g} checkpoint writes/s; per-job steps/s "
              + ", ".join(f"{key} {value:,.0f}" for key, value in figures["projection"]["steps_per_s"].items()) + ")")
        for name, program in figures["projection"]["programs"].items():
            print("\n" + projection_markdown(name, program))


def main(args: argparse.Namespace) -> int:
    if not (args.launcher or args.dask or args.project):
        return scaling_and_overhead(args)
    steps_per_s, earlier = _projection_inputs(args) if args.project else ({}, {})
    figures: dict[str, Any] = {"cores": os.cpu_count(), "load_average_1min": os.getloadavg()[0]}
    folder = Path(tempfile.mkdtemp(prefix="slimebot-bench-sweep-"))
    try:
        if args.launcher:
            figures["launcher"] = {"transactions_per_job": TRANSACTIONS_PER_TINY_JOB, "runs": [
                measure_launcher(args.launcher_jobs, workers, folder) for workers in args.launcher_workers]}
        if args.dask:
            figures["dask"] = measure_dask_overhead(args.dask_jobs, args.dask_workers, folder)
    finally:
        shutil.rmtree(folder, ignore_errors=True)
    if args.project:
        rates = cluster_rates({**earlier, **figures}, args.fs_checkpoints_per_s)
        programs = args.program or [(name, [SWEEPS_DIR / file for file in files]) for name, files in PROGRAMS.items()]
        figures["projection"] = {
            "rates": asdict(rates),
            "steps_per_s": {f"{mode}:{preset}": rate for (mode, preset), rate in sorted(steps_per_s.items())},
            "programs": {name: project_program(program_jobs(files), steps_per_s, rates, args.cores)
                         for name, files in programs},
        }
    if args.json:
        print(json.dumps(figures, indent=1))
    else:
        print_figures(figures)
    return 0


def scaling_and_overhead(args: argparse.Namespace) -> int:
    """The default: worker scaling and queue overhead."""
    folder = Path(tempfile.mkdtemp(prefix="slimebot-bench-sweep-"))
    try:
        overhead = measure_queue_overhead(args.queue_jobs, folder)
        one = measure_scaling(1, args.steps, args.jobs, folder)
        two = measure_scaling(2, args.steps, args.jobs, folder)
    finally:
        shutil.rmtree(folder, ignore_errors=True)
    figures = {
        "cores": os.cpu_count(),
        "load_average_1min": os.getloadavg()[0],
        "scaling": {"1_worker": one, "2_workers": two, "speedup": two["steps_per_s"] / one["steps_per_s"],
                    "steady_speedup": two["steady_steps_per_s"] / one["steady_steps_per_s"], "target_speedup": 1.8},
        "queue_overhead": {**overhead, "target_percent": 1.0},
    }
    if args.json:
        print(json.dumps(figures, indent=1))
        return 0
    print(f"slimebot bench sweep ({figures['cores']} cores, load average {figures['load_average_1min']:.1f})")
    for run in (one, two):
        rate = run["mean_job_steps_per_s"]
        print(f"  {run['workers']} worker(s): {run['jobs']} jobs x {args.steps:,} steps in {run['wall_s']:.1f} s = "
              f"{run['steps_per_s']:,.0f} steps/s aggregate (each job {rate:,.0f} steps/s while running; "
              f"the workers got {run['cores_used']:.2f} cores)")
    print(f"  speedup 2 vs 1 workers: {figures['scaling']['speedup']:.2f}x wall-clock, start-up included; "
          f"{figures['scaling']['steady_speedup']:.2f}x in the jobs' own rates (target >= 1.8x; on a shared "
          "machine, 'cores' below the workers' number means other work took the rest)")
    print(f"  queue overhead: {overhead['per_job_s'] * 1e3:.2f} ms per job (claim, heartbeat, completion) + "
          f"{overhead['per_write_s'] * 1e3:.2f} ms per progress write or renewal; a one-minute job: "
          f"{overhead['minute_job_overhead_s'] * 1e3:.1f} ms = {overhead['minute_job_overhead_percent']:.3f}% (target < 1%)")
    return 0
