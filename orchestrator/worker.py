"""Running one claimed job: the job function, its progress reports and its heartbeat.

The worker side of the queue, shared by the local backend (each worker process loops
over :func:`worker_loop`) and the Dask backend (which runs :func:`run_job_function` in a
child process of the Dask worker).

A *job function* is called as ``fn(config, out_dir, job_id, on_progress)`` with the job's
config dict (``JobConfig.to_dict()``) and returns ``"done"`` or ``"interrupted"`` (it got
SIGTERM or SIGINT, checkpointed and stopped). Any exception is a failed attempt. The one
used in practice is :func:`slimebot.orchestrator.training.run_training_job`; tests may name another
as ``"module:name"``.
"""

from __future__ import annotations

import ctypes
import importlib
import os
import signal
import sys
import threading
import time
import traceback
from pathlib import Path
from typing import Any, Callable

from slimebot.orchestrator.queue import JobQueue, JobRow, new_owner_id

DEFAULT_JOB_FUNCTION = "slimebot.orchestrator.training:run_training_job"
PROGRESS_INTERVAL_S = 1.0  # how often a job's progress is written to the queue, at most
# Leases are renewed this many times within their length, so a late or failed renewal or
# two never lets a live job's lease run out.
RENEWALS_PER_LEASE = 4


def queue_writes_per_s(lease_s: float) -> float:
    """The queue writes a second of one running job: its progress reports and its renewals."""
    return 1.0 / PROGRESS_INTERVAL_S + RENEWALS_PER_LEASE / lease_s

JobFunction = Callable[[dict, Path, str, Callable[[dict], None]], str]


def resolve_job_function(name: str) -> JobFunction:
    """``"package.module:function"`` -> the function."""
    module_name, _, attribute = name.partition(":")
    return getattr(importlib.import_module(module_name), attribute)


def limit_threads() -> None:
    """One compute thread per worker process: several workers share the cores.

    Set before torch or numpy are imported by the job (torch reads these at import)."""
    for variable in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
        os.environ[variable] = "1"


def terminate_with_parent(signum: int = signal.SIGTERM) -> None:
    """Ask the kernel to send us ``signum`` when our parent dies (Linux), so that a worker
    whose launcher was killed checkpoints and stops instead of running on unsupervised.
    (Elsewhere the heartbeat notices the new parent id, within a quarter lease.)"""
    parent = os.getppid()
    if sys.platform.startswith("linux"):
        try:
            libc = ctypes.CDLL("libc.so.6", use_errno=True)
            PR_SET_PDEATHSIG = 1
            libc.prctl(PR_SET_PDEATHSIG, int(signum))
        except OSError:
            pass
    if os.getppid() != parent:  # the parent died before prctl took effect
        os.kill(os.getpid(), signum)


class _Heartbeat(threading.Thread):
    """Renews a job's lease until stopped. If the job is cancelled or taken away, or the
    worker's parent is gone, it interrupts the job (SIGTERM to this process: the job
    function checkpoints and returns ``"interrupted"``)."""

    def __init__(self, db_path: Path, job_id: str, owner: str, lease_s: float, parent_pid: int | None):
        super().__init__(name=f"heartbeat-{job_id}", daemon=True)
        self.db_path, self.job_id, self.owner, self.lease_s = db_path, job_id, owner, lease_s
        self.parent_pid = parent_pid
        self.lost: str | None = None  # why the job was taken from us: "cancelled", "lost"
        self._halt = threading.Event()

    def run(self) -> None:
        queue = JobQueue(self.db_path)
        try:
            while not self._halt.wait(self.lease_s / RENEWALS_PER_LEASE):
                state = queue.renew(self.job_id, self.owner, self.lease_s)
                if state != "running":
                    self.lost = state or "lost"
                    os.kill(os.getpid(), signal.SIGTERM)
                    return
                if self.parent_pid is not None and os.getppid() != self.parent_pid:
                    os.kill(os.getpid(), signal.SIGTERM)
                    return
        finally:
            queue.close()

    def stop(self) -> None:
        self._halt.set()
        self.join()


class ProgressReporter:
    """The ``on_progress`` callback: keeps the latest report, writes it to the queue at
    most once a second (and at once when a checkpoint was taken).

    With ``stop``, the process's :class:`StopFlag`: a stop signal that the flag caught while
    a job was starting, before the job's own handlers were in place, is the job's. It is
    sent again (SIGTERM to this process) at the job's first report, and the job then
    checkpoints and stops after its next rollout."""

    def __init__(self, write: Callable[[dict], Any], stop: StopFlag | None = None):
        self._write = write
        self._stop = stop
        self._stop_passed_on = False
        self._last_time = 0.0
        self._last_checkpoint = None
        self.latest: dict[str, Any] | None = None

    def __call__(self, progress: dict[str, Any]) -> None:
        if self._stop is not None and self._stop.set and not self._stop_passed_on:
            self._stop_passed_on = True
            os.kill(os.getpid(), signal.SIGTERM)
        self.latest = dict(progress)
        now = time.monotonic()
        checkpoint = progress.get("checkpoint_step")
        if now - self._last_time >= PROGRESS_INTERVAL_S or checkpoint != self._last_checkpoint:
            self._last_time, self._last_checkpoint = now, checkpoint
            self._write(self.latest)

    def flush(self) -> None:
        if self.latest is not None:
            self._write(self.latest)


def run_claimed_job(queue: JobQueue, job: JobRow, sweep_dir: Path, owner: str, lease_s: float,
                    max_attempts: int, job_function: JobFunction, parent_pid: int | None = None,
                    stop: StopFlag | None = None) -> str:
    """Run a job this worker has claimed, keeping its lease and progress up to date
    (``stop``: the worker's flag, see :class:`ProgressReporter`).

    Returns the outcome: ``"done"``, ``"interrupted"`` (released, to resume later),
    ``"cancelled"`` or ``"lost"`` (taken from us), ``"pending"`` (failed, will be retried)
    or ``"failed"``.
    """
    heartbeat = _Heartbeat(queue.path, job.id, owner, lease_s, parent_pid)
    heartbeat.start()
    reporter = ProgressReporter(lambda progress: queue.report_progress(job.id, owner, progress), stop)
    try:
        outcome = job_function(job.config, sweep_dir / job.id, job.id, reporter)
    except Exception:
        heartbeat.stop()
        reporter.flush()
        return queue.fail(job.id, owner, traceback.format_exc(), max_attempts) or heartbeat.lost or "lost"
    heartbeat.stop()
    reporter.flush()
    if heartbeat.lost is not None:
        return heartbeat.lost
    if outcome == "done":
        queue.complete(job.id, owner)
        return "done"
    queue.release(job.id, owner)
    return "interrupted"


class StopFlag:
    """Set by SIGTERM/SIGINT between jobs (during a job, the job function handles them; one
    that comes as a job starts, before its handlers, :class:`ProgressReporter` passes on)."""

    def __init__(self):
        self.set = False
        signal.signal(signal.SIGTERM, self._handle)
        signal.signal(signal.SIGINT, self._handle)

    def _handle(self, signum, frame) -> None:
        self.set = True


def worker_loop(db_path: str, sweep_dir: str, token: str, lease_s: float, max_attempts: int,
                job_function: str = DEFAULT_JOB_FUNCTION) -> None:
    """A local worker process: claim, run, repeat, until nothing is left to claim or the
    process is told to stop (SIGTERM from the launcher, or the launcher's death).

    Its lease owner id is ``worker@host:pid:token``; the launcher makes the same."""
    owner = new_owner_id("worker", token=token)
    limit_threads()
    os.setpgrp()  # Ctrl-C reaches the launcher only; it tells us to stop, once
    parent_pid = os.getppid()
    terminate_with_parent()
    stop = StopFlag()
    function = resolve_job_function(job_function)
    queue = JobQueue(db_path)
    try:
        while not stop.set:
            job = queue.claim(owner, lease_s, max_attempts)
            if job is None:
                return
            if stop.set:  # told to stop while claiming
                queue.release(job.id, owner)
                return
            outcome = run_claimed_job(queue, job, Path(sweep_dir), owner, lease_s, max_attempts, function, parent_pid,
                                      stop)
            if outcome == "interrupted":
                return  # we were told to stop; the job waits, checkpointed, for the next run
    finally:
        queue.close()
