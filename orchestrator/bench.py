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
   (2,000) tiny jobs (:func:`~slimebot.orchestrator.measurements.tiny_job`: one lease renewal and
   one progress report, no work) run by the real :class:`~slimebot.orchestrator.local.LocalBackend` on one queue file,
   once for each count in ``--launcher-workers`` (1 and 4 worker processes). A tiny job
   is :data:`~slimebot.orchestrator.measurements.TRANSACTIONS_PER_TINY_JOB` write transactions: its claim, the renewal, its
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
   the wall time is the largest of the jobs packed onto the cores, the launcher's time
   and the filesystem's (:mod:`slimebot.orchestrator.cluster`: the model, and
   ``--fs-checkpoints-per-s``, an assumption of 10 checkpoint writes a second unless you
   measured your shared filesystem; of several ``--launcher`` runs, the slowest counts).

   The per-job rates are inputs: ``--train-figures FILE`` (what ``slimebot bench train
   --json`` printed; its ``steps_per_s_with_eval``, one job on one core) and/or
   ``--rate [MODE:]PRESET=STEPS_PER_S`` (MODE 1v1 unless given; it overrides the file).
   The launcher and Dask figures are measured in the same run (``--launcher --dask``) or
   read from ``--sweep-figures FILE`` (the ``--json`` of such a run). The projection
   prints as Markdown tables.

The measurements are :mod:`slimebot.orchestrator.measurements`'; this module is the command and
its printing. Every mode prints plain figures, or one JSON object with ``--json``::

    slimebot bench train --json > train.json                   # per-job steps/s per preset
    slimebot bench sweep --launcher --dask --json > sweep.json
    slimebot bench sweep --project --train-figures train.json --sweep-figures sweep.json
"""

from __future__ import annotations

import argparse
import json
import math
import os
import shutil
import tempfile
from dataclasses import asdict
from pathlib import Path
from typing import Any

from slimebot.orchestrator.cluster import (DEFAULT_FS_CHECKPOINTS_PER_S, cluster_rates, program_jobs, project_program,
                                  projection_markdown, train_rates)
from slimebot.orchestrator.measurements import (TINY_PROGRESS_REPORTS, TINY_RENEWALS, TRANSACTIONS_PER_TINY_JOB,
                                       measure_dask_overhead, measure_launcher, measure_queue_overhead,
                                       measure_scaling)
from slimebot.results.projection import CLUSTER_CORES, PROGRAMS, program_files
from slimebot.runlog.errors import UserInputError
from slimebot.runlog.game import MODES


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
    project.add_argument("--cores", type=_positive_int, nargs="+", default=list(CLUSTER_CORES), metavar="N",
                         help=f"core counts to project onto (default {' '.join(map(str, CLUSTER_CORES))})")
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
        programs = args.program or [(name, program_files(name)) for name in PROGRAMS]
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
    figures: dict[str, Any] = {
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
