"""``slimebot bench sweep [--json]``: how the orchestrator scales, and what it costs.

1. Worker scaling: the same identical training jobs (the real trainer, 1v1, one per seed)
   run with 1 and with 2 local worker processes; the aggregate rate is all their steps
   over the wall-clock time from launch to the last job done (worker start-up included).
   Target: 2 workers at least 1.8 times 1 worker on 2 cores. Also shown: the sum of the
   jobs' own rates while they run side by side (start-up left out), and the CPU time the
   workers got (on a machine shared with other work, how many cores they really had).
2. Queue overhead: what the queue adds to a job, measured on a real queue file: one
   claim, heartbeat start and stop, completion (from :func:`run_claimed_job` with a job
   that does nothing), plus a minute's worth of progress writes (one a second) and lease
   renewals. Target: under 1% of a one-minute job.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import shutil
import tempfile
import time
from pathlib import Path

from orchestrator.local import LocalBackend
from orchestrator.queue import JobQueue, new_owner_id
from orchestrator.sweep import parse_sweep
from orchestrator.worker import PROGRESS_INTERVAL_S, run_claimed_job

MINUTE_S = 60.0


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--json", action="store_true", help="print the figures as JSON")
    parser.add_argument("--steps", type=int, default=131_072, help="training steps per job (default 131072)")
    parser.add_argument("--jobs", type=int, default=2, help="identical jobs per run (default 2)")
    parser.add_argument("--queue-jobs", type=int, default=200, help="jobs for the queue overhead (default 200)")


def bench_job_sweep(steps: int, jobs: int) -> dict:
    """A sweep of ``jobs`` identical 1v1 jobs (seeds 0..jobs-1) of ``steps`` steps."""
    return {
        "sweep": {"name": "bench"},
        "base": {"mode": "1v1", "total_steps": steps, "checkpoint_every": max(steps // 4, 4096),
                 "env": {"stuck": True, "init_depth": 0.0},
                 "curriculum": {"eval_every": max(steps // 2, 4096), "eval_episodes": 10},
                 "ppo": {"preset": "parallel"}},
        "grid": {"seed": list(range(jobs))},
    }


def measure_scaling(workers: int, steps: int, jobs: int, folder: Path) -> dict:
    sweep = parse_sweep(bench_job_sweep(steps, jobs), source="<bench sweep>")
    sweep_dir = folder / f"workers-{workers}"
    sweep_dir.mkdir(parents=True)
    db = sweep_dir / "queue.sqlite"
    with JobQueue(db, create=True) as queue:
        queue.add_jobs((job.id, job.config) for job in sweep.jobs)
    cpu_before = resource.getrusage(resource.RUSAGE_CHILDREN)
    started = time.perf_counter()
    LocalBackend(workers=workers).run(db, sweep_dir)
    wall = time.perf_counter() - started
    cpu_after = resource.getrusage(resource.RUSAGE_CHILDREN)  # the reaped workers' CPU time
    cpu_s = (cpu_after.ru_utime + cpu_after.ru_stime) - (cpu_before.ru_utime + cpu_before.ru_stime)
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


def _no_work(config, out_dir, job_id, on_progress) -> str:
    on_progress({"steps_done": 1, "steps_total": 1, "depth": 0.0})
    return "done"


def measure_queue_overhead(n_jobs: int, folder: Path) -> dict:
    db = folder / "overhead.sqlite"
    owner = new_owner_id("bench")
    with JobQueue(db, create=True) as queue:
        queue.add_jobs((f"job{i:05d}", {"total_steps": 1}) for i in range(n_jobs))
        started = time.perf_counter()
        while (job := queue.claim(owner, 60.0, 3)) is not None:
            run_claimed_job(queue, job, folder, owner, 60.0, 3, _no_work)
        per_job = (time.perf_counter() - started) / n_jobs

        queue.add_jobs([("progress", {})])
        queue.claim(owner, 60.0, 3, job_id="progress")
        progress = {"steps_done": 1, "steps_total": 2, "depth": 0.0, "last_eval_length": 400.0,
                    "champion_generation": 1, "steps_per_s": 1000.0, "checkpoint_step": 0}
        started = time.perf_counter()
        for _ in range(n_jobs):
            queue.report_progress("progress", owner, progress)
            queue.renew("progress", owner, 60.0)
        per_write = (time.perf_counter() - started) / (2 * n_jobs)
    writes_per_minute = MINUTE_S / PROGRESS_INTERVAL_S + MINUTE_S / (60.0 / 4)  # progress + heartbeats
    minute_job = per_job + writes_per_minute * per_write
    return {"per_job_s": per_job, "per_write_s": per_write, "writes_per_minute_job": writes_per_minute,
            "minute_job_overhead_s": minute_job, "minute_job_overhead_percent": 100.0 * minute_job / MINUTE_S}


def main(args: argparse.Namespace) -> int:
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
