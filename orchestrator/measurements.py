"""The four measurements of ``slimebot bench sweep`` (:mod:`slimebot.orchestrator.bench` has what
each means and the command that prints them): worker scaling and the queue's overhead per
job, and, for the cluster arithmetic (:mod:`slimebot.orchestrator.cluster`), the queue's sustained
rate under contention (``--launcher``) and the Dask backend's overhead per task (``--dask``).

The last two time the machinery alone: their jobs are tiny (:func:`tiny_job`), a lease
renewal and a progress report, no work.
"""

from __future__ import annotations

import atexit
import contextlib
import resource
import sys
import time
from pathlib import Path
from typing import Any, Callable, Sequence

from slimebot.orchestrator.backend import DEFAULT_LEASE_S, DEFAULT_MAX_ATTEMPTS
from slimebot.orchestrator.local import LocalBackend
from slimebot.orchestrator.queue import QUEUE_FILENAME, JobQueue, JobRow, new_owner_id
from slimebot.orchestrator.worker import queue_writes_per_s, run_claimed_job
from slimebot.runlog.duration import MINUTE_S
from slimebot.runlog.errors import UserInputError

# The tiny job of --launcher and --dask (see tiny_job), and the write transactions each one is:
# its claim, its renewals, its progress reports plus the final report (ProgressReporter.flush),
# its completion. tests/test_orchestrator_bench.py counts them.
TINY_JOB_FUNCTION = "slimebot.orchestrator.measurements:tiny_job"
TINY_RENEWALS = 1
TINY_PROGRESS_REPORTS = 1
TRANSACTIONS_PER_TINY_JOB = 1 + TINY_RENEWALS + TINY_PROGRESS_REPORTS + 1 + 1
SUSTAINED_WINDOW = (0.1, 0.9)  # the share of the finish times a sustained rate is timed between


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
    """Worker scaling: :func:`bench_job_sweep`'s real training jobs run by ``workers`` local
    worker processes; the aggregate rate from launch to the last job done, the jobs' own
    rates, and the CPU time the workers got."""
    from slimebot.orchestrator.sweep import parse_sweep  # the job config (and the game): not for the tiny jobs' processes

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
    """What the queue adds to a job: ``n_jobs`` claims to completions of a job that does
    nothing, then as many progress writes and renewals, priced for a one-minute job."""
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
        assert owner is not None, f"job {job_id} runs without a lease"  # the worker claimed it to run it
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
    sustained = sustained_rate([row.finished for row in done_once(db) if row.finished is not None])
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
