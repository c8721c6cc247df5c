"""The Dask backend: a sweep's jobs on a Dask distributed cluster.

``--dask tcp://HOST:PORT`` connects to a running scheduler whose workers see the results
folder at the same path (a shared filesystem); ``--dask-scheduler-file PATH`` reads that
address from the file ``dask scheduler --scheduler-file PATH`` writes; ``--dask local``
starts a ``LocalCluster`` on this machine; :func:`slimebot.orchestrator.run_sweep` takes a
``Client`` or a cluster object. Any cluster Dask can reach works, e.g. SLURM or PBS
through dask-jobqueue (see docs/sweeps.md).

The SQLite queue stays the one source of truth, and only the launcher opens it (SQLite
must not be shared over a network filesystem). The task of a job, on a Dask worker,
starts the job as a child process (:mod:`slimebot.orchestrator.job_process`) and forwards its
progress to the launcher as Dask events, which the launcher writes to the queue.

The backlog
-----------
The launcher submits a task for *every* claimable job at once (and for each job that
becomes claimable later: a failed attempt with attempts left, a retried job, an expired
lease of a lost launcher). So the scheduler sees all the work that waits, and an
adaptive cluster (``cluster.adapt(...)``, dask-jobqueue's ``adapt(maximum_jobs=...)``)
grows to its maximum while jobs wait and shrinks when they are done. A bound
proportional to the cluster's threads would make a cluster on a batch system grow by
one allocation's worth at a time, each one waiting its turn in the batch queue. The
cost is small: a queued task holds its job's config on the scheduler, and the launcher
reads the claimable ids once a tick. All tasks share the Dask key prefix
``slimebot-job``: once one has run for a while, the scheduler expects the queued ones to
take as long (twice the longest it has seen run), which is what makes ``adapt()`` ask
for more workers.

A job's way through the backend (the queue's states, see :mod:`slimebot.orchestrator.queue`)
-------------------------------------------------------------------------------------
=========  ========================================  ========================================
queue      launcher                                  the job's Dask task
=========  ========================================  ========================================
pending    submits a task with a fresh token         waits in Dask's queue: holds no lease,
                                                     so it has none to expire or be stolen
pending                                              starts on a worker: asks to start (a
                                                     ``start`` event with its token), runs
                                                     nothing yet
running    claims the job (an attempt, a lease);     sees its token in the control record's
           publishes the token as ``granted``,       ``granted``: starts the job's process
           or, if the claim fails (cancelled,        or, if ``refused``, returns at once
           another launcher has it), ``refused``     without having run anything
running    renews the lease every quarter lease      forwards progress; SIGTERMs the job
                                                     when told to stop, or when the
                                                     launcher is gone
done ...   settles on the task's result: done,       returns ``done`` / ``interrupted`` /
           released (interrupted), or a failed       ``refused``, or raises
           attempt (an error)
=========  ========================================  ========================================

The claim is the one gate: a job runs only under the lease the launcher took when its
task started, so no job runs twice, whatever Dask does with the queued tasks (steals
them, cancels them, loses their worker). A queued task whose job stopped being
claimable (cancelled, taken by another launcher) is cancelled at the next renewal, so
it does not keep an adaptive cluster large.

Losing a Dask worker: the kernel kills the job's process with it; Dask reruns the task
(the same token, still granted) on another worker, and the job continues from its
checkpoint (the results folder is shared). A task that fails (an error, or Dask's
``KilledWorker`` after repeated losses) is a failed attempt, retried up to
``--max-attempts``.

Stopping: the launcher publishes a control record (a Dask ``Variable``) with a counter it
increments every tick, the granted and refused tokens, and the ids of jobs to stop (all
of them on Ctrl-C, or cancelled ones). On Ctrl-C the tasks still queued are cancelled;
the running ones SIGTERM their jobs, which checkpoint. A task also stops its job (or
does not start it) when the counter has not moved for half a lease (the launcher is
gone), well before another launcher could take the job over; the queued tasks of a lost
launcher are forgotten by the scheduler with its client.
"""

from __future__ import annotations

import contextlib
import json
import os
import queue as threadsafe
import re
import signal
import subprocess
import sys
import tempfile
import threading
import time
import uuid
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any, Callable, Iterator, cast

from slimebot.agents.portable_floats import portable_environment
from slimebot.orchestrator.backend import DEFAULT_LEASE_S, DEFAULT_MAX_ATTEMPTS, TICK_S, describe_exit, stop_signals_as_interrupt
from slimebot.orchestrator.queue import JobQueue, new_owner_id
from slimebot.orchestrator.worker import DEFAULT_JOB_FUNCTION, RENEWALS_PER_LEASE
from slimebot.runlog.errors import UserInputError
from slimebot.runlog.mainscript import GUARD_HINT, unguarded_main_line

# Every task's key is (TASK_PREFIX, job id, token): one key prefix, so that the scheduler's
# estimate of a queued task's duration comes from the tasks of the sweep that ran.
TASK_PREFIX = "slimebot-job"
_ADDRESS = re.compile(r"^(tcp|tls|ucx|ws|wss)://[^\s/:]+:\d+/?$")


def check_address(address: str) -> None:
    """``local`` or a scheduler address such as ``tcp://10.0.0.5:8786``."""
    if address != "local" and not _ADDRESS.match(address):
        raise UserInputError(f"--dask {address!r}: give a scheduler address such as tcp://HOST:8786, or 'local'")


def scheduler_address_from_file(path: Path) -> str:
    """The address in a scheduler file (what ``dask scheduler --scheduler-file PATH`` writes)."""
    try:
        address = json.loads(Path(path).read_text())["address"]
    except FileNotFoundError:
        raise UserInputError(f"--dask-scheduler-file {path}: no such file (a scheduler started with "
                             f"'dask scheduler --scheduler-file {path}' writes it)") from None
    except (ValueError, KeyError, TypeError):
        raise UserInputError(f"--dask-scheduler-file {path}: not a Dask scheduler file (no \"address\" in it)") from None
    if not _ADDRESS.match(str(address)):
        raise UserInputError(f"--dask-scheduler-file {path}: {address!r} is not a scheduler address")
    return address


def dashboard_link(client) -> str | None:
    """The address of the scheduler's dashboard, or ``None`` if it runs none."""
    try:
        return client.dashboard_link or None
    except KeyError:  # the scheduler has no dashboard service
        return None


def make_backend(target: Any, *, workers: int, lease_s: float, max_attempts: int) -> DaskBackend:
    """The entry of :data:`slimebot.orchestrator.backend.BACKENDS`: the cluster ``target`` names (a
    scheduler address, or ``"local"`` for a LocalCluster of ``workers`` here) or holds (a
    ``Client`` or a cluster object, whose workers are its own)."""
    if isinstance(target, str):
        check_address(target)
        return DaskBackend(target, lease_s=lease_s, max_attempts=max_attempts, local_workers=workers)
    return DaskBackend(client=target, lease_s=lease_s, max_attempts=max_attempts)


@dataclass
class DaskBackend:
    """Runs a sweep's queue on a Dask cluster: the scheduler at ``address`` (``"local"``: a
    LocalCluster of ``local_workers`` started here), or ``client``, a ``distributed.Client``
    or a cluster object that the caller holds (and closes)."""

    address: str | None = None
    lease_s: float = DEFAULT_LEASE_S
    max_attempts: int = DEFAULT_MAX_ATTEMPTS
    job_function: str = DEFAULT_JOB_FUNCTION
    local_workers: int | None = None  # --dask local: worker processes (default: the cores)
    client: Any = None

    def describe(self) -> str:
        if self.client is not None:
            address = getattr(self.client, "scheduler_address", None) or self.client.scheduler.address
            return f"the Dask cluster at {address}"
        if self.address == "local":
            return f"a local Dask cluster of {self.local_workers or os.cpu_count()} workers"
        return f"the Dask cluster at {self.address}"

    def run(self, db_path: Path, sweep_dir: Path, on_tick: Callable[[JobQueue], None] | None = None) -> bool:
        """Run until every job is finished; ``True`` if interrupted (Ctrl-C / SIGTERM)."""
        with self._connect() as client, stop_signals_as_interrupt():
            link = dashboard_link(client)
            if link:
                print(f"Dask dashboard: {link}", flush=True)
            return _Session(self, client, db_path, sweep_dir).run(on_tick)

    @contextlib.contextmanager
    def _connect(self) -> Iterator[Any]:
        """A client of the cluster; what this made for it (a client, a LocalCluster) is closed after."""
        from distributed import Client

        if isinstance(self.client, Client):
            yield self.client
            return
        with contextlib.ExitStack() as made:
            if self.client is not None:  # a cluster object
                address = self.client
            elif self.address == "local":
                address = made.enter_context(_local_cluster(self.local_workers or os.cpu_count() or 1))
            else:
                address = self.address
            yield made.enter_context(Client(address, timeout="30s"))


def _local_cluster(workers: int):
    """``--dask local``: a LocalCluster of single-thread worker processes on 127.0.0.1."""
    from distributed import LocalCluster

    unguarded = unguarded_main_line()
    if unguarded is not None:  # its worker processes would re-run the script: refuse before a loop starts
        script, line = unguarded
        raise UserInputError(f"{script}, line {line}: a local Dask cluster's worker processes re-run this script from "
                             f"the top; {GUARD_HINT}, or run on local worker processes (workers=N, client=None), "
                             "which need no guard")

    # The cluster's processes ignore SIGINT (the disposition is inherited), so that Ctrl-C
    # reaches only the launcher, which stops the jobs in order.
    previous_sigint = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        return LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, host="127.0.0.1",
                            dashboard_address=None)
    finally:
        signal.signal(signal.SIGINT, previous_sigint)


@dataclass
class _Task:
    """A job's task, as its launcher tracks it."""

    future: Any
    token: str  # names this submission in the control record; a rerun by Dask keeps it
    granted: bool = False  # the launcher claimed the job for it: it may run


class _Session:
    """One launcher's run on a cluster: its lease owner id, control record and tasks."""

    def __init__(self, backend: DaskBackend, client, db_path: Path, sweep_dir: Path):
        from distributed import Variable

        self.backend, self.client, self.sweep_dir = backend, client, sweep_dir
        self.queue = JobQueue(db_path)
        self.owner = new_owner_id("dask")
        self.topic = f"slimebot-progress-{self.owner}"
        self.control_name = f"slimebot-control-{self.owner}"
        self.control = Variable(self.control_name, client=client)
        self.events: threadsafe.Queue = threadsafe.Queue()
        self.tasks: dict[str, _Task] = {}  # by job id
        self.refused: dict[str, float] = {}  # token -> when; published long enough for its task to see
        self.beat = 0
        self.stop_all = False
        self.stop_jobs: set[str] = set()
        self.checked_workers = False
        self.last_renewal = float("-inf")

    def run(self, on_tick) -> bool:
        self.client.subscribe_topic(self.topic, self.events.put)
        self._publish_control()
        stop_requests, stopping_since = 0, 0.0
        try:
            while True:
                try:
                    self._tick(stopping=stop_requests > 0)
                    if on_tick is not None:  # before the end check: a search's driver adds its next trials here
                        on_tick(self.queue)
                    if stop_requests:
                        if not self.tasks:
                            return True
                        if time.monotonic() - stopping_since > self.backend.lease_s:
                            raise KeyboardInterrupt  # the tasks did not answer: stop waiting
                    elif not self.tasks and self.queue.unfinished() == 0:
                        return False
                    time.sleep(TICK_S)
                except KeyboardInterrupt:
                    stop_requests += 1
                    self.stop_all = True
                    stopping_since = time.monotonic()
                    if stop_requests > 1:
                        # Not waiting for the checkpoints: the jobs resume from the previous
                        # ones; their tasks stop on their own when the control record stops.
                        for job_id, task in self.tasks.items():
                            if task.granted:
                                self.queue.release(job_id, self.owner)
                        return True
        finally:
            self.control.delete()
            self.queue.close()

    def _tick(self, stopping: bool) -> None:
        """Take in the tasks' events and results, renew, submit (or, stopping, cancel the
        queued tasks), and publish the control record."""
        self._take_events()
        for job_id, task in list(self.tasks.items()):
            if task.future.done():
                self._settle(job_id, task)
                del self.tasks[job_id]
                self.stop_jobs.discard(job_id)
        if time.monotonic() - self.last_renewal >= self.backend.lease_s / RENEWALS_PER_LEASE:
            self._renew()
            self.last_renewal = time.monotonic()
        if stopping:
            self._drop([job_id for job_id, task in self.tasks.items() if not task.granted])
        else:
            self._submit()
        self._publish_control()

    def _take_events(self) -> None:
        while True:
            try:
                event = self.events.get_nowait()
            except threadsafe.Empty:
                return
            message = event[1] if isinstance(event, tuple) else event
            task = self.tasks.get(message.get("job_id"))
            if "start" in message:
                self._answer_start(message["job_id"], message["start"], message.get("worker"))
            elif task is not None and task.granted:
                self.queue.report_progress(message["job_id"], self.owner, message["progress"])

    def _answer_start(self, job_id: str, token: str, worker: str | None) -> None:
        """A task started on a worker (its address ``worker``): claim its job for it, or refuse it."""
        task = self.tasks.get(job_id)
        if task is None or task.token != token:  # not a task of ours, or one we dropped
            self.refused[token] = time.monotonic()
            return
        if task.granted:
            # Dask reran the task (its worker was lost): it resumes under the same lease,
            # from its last checkpoint; the queue counts the try, the live view shows it
            self.queue.restarted(job_id, self.owner)
        elif not self.stop_all and self._claim(job_id):
            task.granted = True
        else:
            self.refused[token] = time.monotonic()
            return
        if worker:  # the lease is this launcher's; the job runs there (sweep status's worker column)
            self.queue.runs_on_place(job_id, self.owner, worker)

    def _claim(self, job_id: str) -> bool:
        """Lease the job to this launcher, if it is claimable (it may be cancelled, or another's)."""
        return self.queue.claim(self.owner, self.backend.lease_s, self.backend.max_attempts, job_id=job_id) is not None

    def _renew(self) -> None:
        """Renew the running jobs' leases; drop the queued tasks whose job nobody may claim
        any more (cancelled, or taken by another launcher)."""
        claimable = set(self.queue.claimable_ids())
        unclaimable = []
        for job_id, task in self.tasks.items():
            if task.granted:
                if self.queue.renew(job_id, self.owner, self.backend.lease_s) != "running":
                    self.stop_jobs.add(job_id)  # cancelled (or taken back): its task stops it
            elif job_id not in claimable:
                unclaimable.append(job_id)
        self._drop(unclaimable)

    def _drop(self, job_ids: list[str]) -> None:
        """Cancel tasks that hold no claim; one already started is refused, so it returns."""
        if not job_ids:
            return
        tasks = [self.tasks.pop(job_id) for job_id in job_ids]
        self.client.cancel([task.future for task in tasks])
        now = time.monotonic()
        self.refused.update((task.token, now) for task in tasks)

    def _settle(self, job_id: str, task: _Task) -> None:
        future = task.future
        if future.status == "finished":
            outcome = future.result()
            if outcome == "done":
                self.queue.complete(job_id, self.owner)
            elif outcome == "interrupted":
                self.queue.release(job_id, self.owner)
            # "refused": it ran nothing, and the job is not ours
        elif future.status == "error":
            import traceback

            error = future.exception()
            text = "".join(traceback.format_exception(type(error), error, future.traceback()))
            # An error before the claim (the worker's environment, or Dask's KilledWorker)
            # counts as an attempt too, so that a task that cannot start is not resubmitted forever.
            if task.granted or self._claim(job_id):
                self.queue.fail(job_id, self.owner, text, self.backend.max_attempts)
        elif task.granted:  # cancelled, or lost with the scheduler
            self.queue.release(job_id, self.owner)

    def _submit(self) -> None:
        """A task for every claimable job that has none: the scheduler sees the whole backlog."""
        if not self.checked_workers:
            self.checked_workers = True
            if not self.client.nthreads():
                print("the Dask cluster has no workers yet; waiting for some to join", file=sys.stderr)
        for job_id in self.queue.claimable_ids():
            if job_id in self.tasks:
                continue
            job = self.queue.job(job_id)
            token = uuid.uuid4().hex[:8]
            future = self.client.submit(
                run_task, job.config, str(self.sweep_dir / job_id), job_id, token, self.control_name, self.topic,
                self.backend.lease_s, self.backend.job_function, key=(TASK_PREFIX, job_id, token),
            )
            self.tasks[job_id] = _Task(future, token)

    def _publish_control(self) -> None:
        self.beat += 1
        now = time.monotonic()
        self.refused = {token: at for token, at in self.refused.items() if now - at < self.backend.lease_s}
        self.control.set({
            "beat": self.beat, "stop_all": self.stop_all, "stop": sorted(self.stop_jobs),
            "granted": sorted(task.token for task in self.tasks.values() if task.granted),
            "refused": sorted(self.refused),
        })


# ---- on the Dask worker ------------------------------------------------------------------


class _Control:
    """A task's view of its launcher's control record, and whether the launcher is gone
    (the record's counter has not moved for half a lease, or the record is gone)."""

    def __init__(self, name: str, lease_s: float):
        from distributed import Variable

        self.variable = Variable(name)
        self.lease_s = lease_s
        self.last_beat, self.last_change = None, time.monotonic()

    def read(self) -> dict | None:
        try:
            record = self.variable.get(timeout=1)
        except Exception:  # timed out, or the record is gone with its launcher
            return None
        if record["beat"] != self.last_beat:
            self.last_beat, self.last_change = record["beat"], time.monotonic()
        return record

    def launcher_gone(self) -> bool:
        return time.monotonic() - self.last_change > self.lease_s / 2


def run_task(config: dict, out_dir: str, job_id: str, token: str, control_name: str, topic: str, lease_s: float,
             job_function: str) -> str:
    """A Dask task: once its launcher has claimed the job for it, run the job in a child
    process, forward its progress, obey the control record. Returns ``"done"``,
    ``"interrupted"`` or ``"refused"`` (nothing ran); an error raises."""
    from distributed import get_worker

    worker = get_worker()
    control = _Control(control_name, lease_s)
    worker.log_event(topic, {"job_id": job_id, "start": token, "worker": worker.address})
    answer = _await_claim(control, token)
    if answer != "granted":
        return answer
    read_fd, write_fd = os.pipe()
    with tempfile.TemporaryFile() as stderr:
        process = subprocess.Popen(
            [sys.executable, "-m", "slimebot.orchestrator.job_process", str(write_fd)],
            stdin=subprocess.PIPE, stderr=stderr, pass_fds=(write_fd,),
            env=portable_environment() if config.get("portable_floats") else None,
            start_new_session=True,  # a terminal's Ctrl-C is for the launcher; the job gets SIGTERM from us
        )
        os.close(write_fd)
        stdin = cast(IO[bytes], process.stdin)  # stdin=PIPE: a pipe
        stdin.write(json.dumps({"config": config, "out_dir": out_dir, "job_id": job_id,
                                "job_function": job_function}).encode())
        stdin.close()
        outcome: list[str] = []

        def forward_progress() -> None:
            with os.fdopen(read_fd) as pipe:
                for line in pipe:
                    message = json.loads(line)
                    if "progress" in message:
                        worker.log_event(topic, {"job_id": job_id, "progress": message["progress"]})
                    else:
                        outcome.append(message["outcome"])

        reader = threading.Thread(target=forward_progress, daemon=True)
        reader.start()
        told_to_stop = _supervise(process, control, job_id)
        reader.join()
        if told_to_stop and process.returncode == -signal.SIGTERM:
            return "interrupted"  # stopped before it could checkpoint: it resumes from the last one
        if process.returncode != 0 or not outcome:
            stderr.seek(0)
            tail = stderr.read().decode(errors="replace")[-3000:]
            raise RuntimeError(f"job {job_id}: its process on {worker.address} ended with "
                               f"{describe_exit(process.returncode)}\n{tail}")
    return outcome[0]


def _await_claim(control: _Control, token: str) -> str:
    """Wait for the launcher's answer to this task's start: ``"granted"`` (the job is
    claimed for it), ``"refused"``, or ``"interrupted"`` (a stop, or the launcher is gone)."""
    while True:
        record = control.read()
        if record is not None:
            if record["stop_all"]:
                return "interrupted"
            if token in record["granted"]:
                return "granted"
            if token in record["refused"]:
                return "refused"
        if control.launcher_gone():
            return "interrupted"
        time.sleep(TICK_S)


def _supervise(process: subprocess.Popen, control: _Control, job_id: str) -> bool:
    """Wait for the job's process; SIGTERM it (once) when the launcher asks or is gone.
    Returns whether it was told to stop."""
    told = False
    while process.poll() is None:
        record = control.read()
        asked = record is not None and (record["stop_all"] or job_id in record["stop"])
        if not told and (asked or control.launcher_gone()):
            process.send_signal(signal.SIGTERM)
            told = True
        time.sleep(TICK_S)
    process.wait()
    return told
