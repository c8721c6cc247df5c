"""What a sweep needs of the thing that runs its jobs: the interface both backends offer.

:class:`~slimebot.orchestrator.local.LocalBackend` (worker processes on this machine) and
:class:`~slimebot.orchestrator.dask_backend.DaskBackend` (tasks on a Dask cluster) both take the jobs
of one queue until none is left; ``slimebot sweep run`` and :func:`slimebot.orchestrator.run_sweep`
hold either through this protocol, and choose one by name from :data:`BACKENDS`: a new
backend is a new module and one entry there. Here too: the defaults they share with the
command line, and the two helpers both launchers use.
"""

from __future__ import annotations

import contextlib
import importlib
import signal
import threading
from pathlib import Path
from typing import Any, Callable, Iterator, Protocol, runtime_checkable

from slimebot.orchestrator.queue import JobQueue

# A job's lease (a worker that stops renewing it for this long has lost its job), the
# attempts before a job is failed, and how often a launcher looks at its workers and queue.
DEFAULT_LEASE_S = 60.0
DEFAULT_MAX_ATTEMPTS = 3
TICK_S = 0.5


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


#: The backends by name, each the module that offers it: a module whose
#: ``make_backend(target, *, workers, lease_s, max_attempts)`` returns a :class:`Backend`
#: (``target``: where its jobs go, ``None`` for its default). Modules, not classes, so that
#: choosing one imports only it (Dask is an optional extra).
BACKENDS: dict[str, str] = {
    "local": "slimebot.orchestrator.local",        # worker processes on this machine; target unused
    "dask": "slimebot.orchestrator.dask_backend",  # a Dask cluster: an address, "local", a Client or a cluster object
}


def make_backend(name: str, target: Any = None, *, workers: int, lease_s: float = DEFAULT_LEASE_S,
                 max_attempts: int = DEFAULT_MAX_ATTEMPTS) -> Backend:
    """The backend :data:`BACKENDS` names ``name``, sending its jobs to ``target`` with
    ``workers`` worker processes where it starts them."""
    return importlib.import_module(BACKENDS[name]).make_backend(target, workers=workers, lease_s=lease_s,
                                                                max_attempts=max_attempts)


def describe_exit(exitcode: int | None) -> str:
    if exitcode is None:
        return "still running"
    if exitcode < 0:
        try:
            return f"killed by {signal.Signals(-exitcode).name}"
        except ValueError:
            return f"killed by signal {-exitcode}"
    return f"exit code {exitcode}"


@contextlib.contextmanager
def stop_signals_as_interrupt() -> Iterator[None]:
    """SIGTERM, and SIGINT however the process was started, stop a run as Ctrl-C does
    (``KeyboardInterrupt``), while in this block.

    A launcher started in the background by a script (``slimebot sweep run ... &``) inherits
    SIGINT ignored, as a shell starts every background command; ``kill -INT`` would then do
    nothing, so the block restores Python's handler for it. Only the main thread may set
    signal handlers: a run started in another thread (a script's
    :func:`slimebot.orchestrator.run_sweep` in a thread) leaves both as they are."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = {signal.SIGTERM: signal.signal(signal.SIGTERM, signal.default_int_handler)}
    if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
        previous[signal.SIGINT] = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        yield
    finally:
        for signum, handler in previous.items():
            signal.signal(signum, handler)
