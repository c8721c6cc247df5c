"""What a sweep needs of the thing that runs its jobs: the interface both backends offer.

:class:`~orchestrator.local.LocalBackend` (worker processes on this machine) and
:class:`~orchestrator.dask_backend.DaskBackend` (tasks on a Dask cluster) both take the jobs
of one queue until none is left; ``slimebot sweep run`` and :func:`orchestrator.run_sweep`
hold either through this protocol.
"""

from __future__ import annotations

from pathlib import Path
from typing import Callable, Protocol, runtime_checkable

from orchestrator.queue import JobQueue


@runtime_checkable
class Backend(Protocol):
    #: seconds a claimed job's lease lasts without a renewal (a worker renews it while it runs)
    lease_s: float
    #: claims a job may take before it is marked failed
    max_attempts: int
    #: the function a worker calls with each job, as ``"package.module:function"``; the
    #: trainer's by default, a no-op in the tests and benchmarks of the queue itself
    job_function: str

    def describe(self) -> str:
        """Where the jobs run, in words, for the launcher's first line."""
        ...

    def run(self, db_path: Path, sweep_dir: Path, on_tick: Callable[[JobQueue], None] | None = None) -> bool:
        """Run the queue's jobs until none is left to claim; ``on_tick`` is called with the
        queue about once a second (the live view). Returns ``True`` if interrupted (Ctrl-C
        or SIGTERM: running jobs checkpoint and go back to pending)."""
        ...
