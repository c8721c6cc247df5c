"""The local backend: worker processes on this machine.

Each worker is a fresh interpreter, ``python -m slimebot.orchestrator.local SPEC``, not a
multiprocessing child: multiprocessing's "spawn" re-runs the caller's main script in every
child, so a plain script that calls :func:`slimebot.orchestrator.run_sweep` without an
``if __name__ == "__main__":`` guard would start the sweep again in each worker (and the
workers theirs, in a loop). A worker needs nothing of the caller's script, only the job
function, which it imports by name on the caller's ``sys.path``.

The launcher keeps up to ``workers`` worker processes alive while there are jobs to
claim; each worker claims jobs from the queue until none is left (see
:mod:`slimebot.orchestrator.worker`). The launcher only supervises: a worker that dies (SIGKILL,
out of memory) is seen at once, its lease is ended and its job, if attempts remain, goes
back to ``pending`` and continues from its checkpoint in a new worker.

Ctrl-C (or SIGTERM) once: every worker is told to stop (SIGTERM); each checkpoints its job
and releases it, and the launcher returns when they are gone. Twice: the workers are
killed; their jobs continue from the previous checkpoint on the next run.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
import uuid
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

from slimebot.agents.portable_floats import portable_environment
from slimebot.orchestrator.backend import DEFAULT_LEASE_S, DEFAULT_MAX_ATTEMPTS, TICK_S, describe_exit, stop_signals_as_interrupt
from slimebot.orchestrator.queue import FINISHED_STATES, JobQueue, new_owner_id
from slimebot.orchestrator.worker import DEFAULT_JOB_FUNCTION, worker_loop
from slimebot.runlog.errors import UserInputError


def workers_need_portable_floats(queue: JobQueue) -> bool:
    """Whether the unfinished jobs ask for portable floats. A worker process runs every job
    it claims under one setting (torch reads it when it loads), so they must agree: a
    ``ValueError`` names two jobs that differ."""
    kinds: dict[bool, str] = {}
    for row in queue.jobs():
        if row.state not in FINISHED_STATES:
            kinds.setdefault(bool(row.config.get("portable_floats", False)), row.id)
    if len(kinds) > 1:
        raise UserInputError(f"jobs {kinds[True]} (portable_floats = true) and {kinds[False]} (false) cannot share "
                             "local workers: put them in two sweeps, or run this one on Dask (--dask local)")
    return True in kinds


def make_backend(target: None, *, workers: int, lease_s: float, max_attempts: int) -> LocalBackend:
    """The entry of :data:`slimebot.orchestrator.backend.BACKENDS`: ``workers`` processes here (no target)."""
    return LocalBackend(workers=workers, lease_s=lease_s, max_attempts=max_attempts)


@dataclass
class LocalBackend:
    """Runs a sweep's queue on ``workers`` local processes."""

    workers: int
    lease_s: float = DEFAULT_LEASE_S
    max_attempts: int = DEFAULT_MAX_ATTEMPTS
    job_function: str = DEFAULT_JOB_FUNCTION
    _processes: dict[str, subprocess.Popen] = field(default_factory=dict, init=False)
    _stopping: bool = field(default=False, init=False)  # the workers were told to stop
    _portable_floats: bool = field(default=False, init=False)  # workers start with slimebot.agents.portable_floats' settings

    def describe(self) -> str:
        return f"{self.workers} local worker process{'es' if self.workers > 1 else ''}"

    def run(self, db_path: Path, sweep_dir: Path, on_tick: Callable[[JobQueue], None] | None = None) -> bool:
        """Run until every job is finished (or other launchers hold the rest and finish
        them). Returns ``True`` if it was interrupted (Ctrl-C / SIGTERM)."""
        queue = JobQueue(db_path)
        self._portable_floats = workers_need_portable_floats(queue)
        try:
            with stop_signals_as_interrupt():
                return self._supervise(queue, db_path, sweep_dir, on_tick)
        finally:
            for process in self._processes.values():  # only on an unexpected error
                process.kill()
                process.wait()
            self._reap(queue)
            queue.close()

    def _supervise(self, queue: JobQueue, db_path: Path, sweep_dir: Path,
                   on_tick: Callable[[JobQueue], None] | None) -> bool:
        """The launcher's loop: keep workers going until the jobs are finished or stopped."""
        stop_requests = 0
        while True:
            try:
                self._reap(queue)
                if on_tick is not None:  # before the end check: a search's driver adds its next trials here
                    on_tick(queue)
                if stop_requests:
                    if not self._processes:
                        return True
                else:
                    if not self._processes and queue.unfinished() == 0:
                        return False
                    self._start_workers(queue, db_path, sweep_dir)
                time.sleep(TICK_S)
            except KeyboardInterrupt:
                stop_requests += 1
                self._signal_workers(signal.SIGTERM if stop_requests == 1 else signal.SIGKILL)

    def _start_workers(self, queue: JobQueue, db_path: Path, sweep_dir: Path) -> None:
        busy = len(queue.running_owners() & set(self._processes))
        idle = len(self._processes) - busy  # started, not yet holding a job
        wanted = min(self.workers - len(self._processes), queue.claimable() - idle)
        for _ in range(max(wanted, 0)):
            token = uuid.uuid4().hex[:6]
            spec = {"args": [str(db_path), str(sweep_dir), token, self.lease_s, self.max_attempts, self.job_function],
                    "sys_path": sys.path}
            # Its own process group from the start (as worker_loop makes it): Ctrl-C in the
            # terminal reaches the launcher only, which stops the workers in order.
            process = subprocess.Popen([sys.executable, "-m", "slimebot.orchestrator.local", json.dumps(spec)],
                                       preexec_fn=os.setpgrp,
                                       env=portable_environment() if self._portable_floats else None)
            # The same id the worker makes for itself: it names the worker's pid.
            self._processes[new_owner_id("worker", pid=process.pid, token=token)] = process

    def _reap(self, queue: JobQueue) -> None:
        """Forget finished workers; end the leases of those that died."""
        for owner, process in list(self._processes.items()):
            if process.poll() is None:
                continue
            del self._processes[owner]
            if process.returncode != 0:
                error = f"worker process {process.pid} died ({describe_exit(process.returncode)}) while running this job"
                if self._stopping:  # we stopped it (the job resumes from its last checkpoint)
                    queue.release_owner(owner, error, self.max_attempts, count_attempt=False)
                else:
                    queue.release_owner(owner, error, self.max_attempts)

    def _signal_workers(self, signum: int) -> None:
        self._stopping = True
        for process in self._processes.values():
            if process.poll() is None:
                process.send_signal(signum)


def main(spec_json: str) -> None:
    """A worker process (``python -m slimebot.orchestrator.local SPEC``): the launcher's ``sys.path``
    (a job function named as ``module:function`` is found where the launcher finds it),
    then :func:`slimebot.orchestrator.worker.worker_loop`."""
    spec = json.loads(spec_json)
    sys.path[:] = spec["sys_path"]
    worker_loop(*spec["args"])


if __name__ == "__main__":
    main(sys.argv[1])
