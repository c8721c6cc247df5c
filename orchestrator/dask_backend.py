"""The Dask backend: a sweep's jobs on a Dask distributed cluster.

``--dask tcp://HOST:PORT`` connects to a running scheduler whose workers see the results
folder at the same path (a shared filesystem); ``--dask local`` starts a ``LocalCluster``
on this machine. Any cluster Dask can reach works, e.g. SLURM or PBS through
dask-jobqueue (see the README).

The SQLite queue stays the one source of truth, and only the launcher opens it (SQLite
must not be shared over a network filesystem). The launcher claims a job when the cluster
has a free thread, holds its lease and submits one task per job. The task, on a Dask
worker, starts the job as a child process (:mod:`orchestrator.job_process`) and forwards
its progress to the launcher as Dask events, which the launcher writes to the queue.

Losing a Dask worker: the kernel kills the job's process with it; Dask reruns the task
on another worker, and the job continues from its checkpoint (the results folder is
shared). A task that fails (an error, or Dask's ``KilledWorker`` after repeated losses)
is a failed attempt, retried up to ``--max-attempts``.

Stopping: the launcher publishes a control record (a Dask ``Variable``) with a counter it
increments every tick and the ids of jobs to stop (all of them on Ctrl-C, or cancelled
ones). A task sends SIGTERM to its job when told to, or when the counter has not moved
for half a lease (the launcher is gone), so its job checkpoints and stops well before
another launcher could take it over.
"""

from __future__ import annotations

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
from typing import Any, Callable

from orchestrator.local import describe_exit
from orchestrator.queue import JobQueue, new_owner_id
from orchestrator.worker import DEFAULT_JOB_FUNCTION

TICK_S = 0.5
_ADDRESS = re.compile(r"^(tcp|tls|ucx|ws|wss)://[^\s/:]+:\d+/?$")


def check_address(address: str) -> None:
    """``local`` or a scheduler address such as ``tcp://10.0.0.5:8786``."""
    if address != "local" and not _ADDRESS.match(address):
        raise ValueError(f"--dask {address!r}: give a scheduler address such as tcp://HOST:8786, or 'local'")


@dataclass
class DaskBackend:
    address: str
    lease_s: float = 60.0
    max_attempts: int = 3
    job_function: str = DEFAULT_JOB_FUNCTION
    local_workers: int | None = None  # --dask local: worker processes (default: the cores)

    def describe(self) -> str:
        if self.address == "local":
            return f"a local Dask cluster of {self.local_workers or os.cpu_count()} workers"
        return f"the Dask cluster at {self.address}"

    def run(self, db_path: Path, sweep_dir: Path, on_tick: Callable[[JobQueue], None] | None = None) -> bool:
        """Run until every job is finished; ``True`` if interrupted (Ctrl-C / SIGTERM)."""
        from distributed import Client, LocalCluster

        cluster = None
        if self.address == "local":
            # The cluster's processes ignore SIGINT (the disposition is inherited), so that
            # Ctrl-C reaches only the launcher, which stops the jobs in order.
            previous_sigint = signal.signal(signal.SIGINT, signal.SIG_IGN)
            try:
                cluster = LocalCluster(n_workers=self.local_workers or os.cpu_count() or 1, threads_per_worker=1,
                                       processes=True, host="127.0.0.1", dashboard_address=None)
            finally:
                signal.signal(signal.SIGINT, previous_sigint)
            client = Client(cluster)
        else:
            client = Client(self.address, timeout="30s")
        previous_sigterm = signal.signal(signal.SIGTERM, signal.default_int_handler)
        try:
            return _Session(self, client, db_path, sweep_dir).run(on_tick)
        finally:
            signal.signal(signal.SIGTERM, previous_sigterm)
            client.close()
            if cluster is not None:
                cluster.close()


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
        self.futures: dict[str, Any] = {}
        self.beat = 0
        self.stop_all = False
        self.stop_jobs: set[str] = set()
        self.warned_no_workers = False
        self.last_renewal = float("-inf")

    def run(self, on_tick) -> bool:
        self.client.subscribe_topic(self.topic, self.events.put)
        self._publish_control()
        stop_requests, stopping_since = 0, 0.0
        try:
            while True:
                try:
                    self._tick()
                    if stop_requests:
                        if not self.futures:
                            return True
                        if time.monotonic() - stopping_since > self.backend.lease_s:
                            raise KeyboardInterrupt  # the tasks did not answer: stop waiting
                    elif not self.futures and self.queue.unfinished() == 0:
                        return False
                    else:
                        self._submit()
                    if on_tick is not None:
                        on_tick(self.queue)
                    time.sleep(TICK_S)
                except KeyboardInterrupt:
                    stop_requests += 1
                    self.stop_all = True
                    stopping_since = time.monotonic()
                    if stop_requests > 1:
                        # Not waiting for the checkpoints: the jobs resume from the previous
                        # ones; their tasks stop on their own when the control record stops.
                        for job_id in list(self.futures):
                            self.queue.release(job_id, self.owner)
                        return True
        finally:
            self.control.delete()
            self.queue.close()

    def _publish_control(self) -> None:
        self.beat += 1
        self.control.set({"beat": self.beat, "stop_all": self.stop_all, "stop": sorted(self.stop_jobs)})

    def _tick(self) -> None:
        self._publish_control()
        while True:
            try:
                event = self.events.get_nowait()
            except threadsafe.Empty:
                break
            message = event[1] if isinstance(event, tuple) else event
            if message.get("job_id") in self.futures:
                self.queue.report_progress(message["job_id"], self.owner, message["progress"])
        renew = time.monotonic() - self.last_renewal >= self.backend.lease_s / 4
        for job_id, future in list(self.futures.items()):
            if future.done():
                self._settle(job_id, future)
                del self.futures[job_id]
                self.stop_jobs.discard(job_id)
            elif renew and self.queue.renew(job_id, self.owner, self.backend.lease_s) != "running":
                self.stop_jobs.add(job_id)  # cancelled (or taken back): its task stops it
        if renew:
            self.last_renewal = time.monotonic()

    def _settle(self, job_id: str, future) -> None:
        if future.status == "finished":
            if future.result() == "done":
                self.queue.complete(job_id, self.owner)
            else:
                self.queue.release(job_id, self.owner)
        elif future.status == "error":
            import traceback

            error = future.exception()
            text = "".join(traceback.format_exception(type(error), error, future.traceback()))
            self.queue.fail(job_id, self.owner, text, self.backend.max_attempts)
        else:  # cancelled
            self.queue.release(job_id, self.owner)

    def _submit(self) -> None:
        capacity = sum(self.client.nthreads().values())
        if capacity == 0 and not self.warned_no_workers:
            print("the Dask cluster has no workers yet; waiting for some to join", file=sys.stderr)
            self.warned_no_workers = True
        while len(self.futures) < capacity:
            job = self.queue.claim(self.owner, self.backend.lease_s, self.backend.max_attempts)
            if job is None:
                return
            self.futures[job.id] = self.client.submit(
                run_task, job.config, str(self.sweep_dir / job.id), job.id, self.control_name, self.topic,
                self.backend.lease_s, self.backend.job_function,
                key=f"slimebot-job-{job.id}-{uuid.uuid4().hex[:8]}", pure=False,
            )


# ---- on the Dask worker ------------------------------------------------------------------


def run_task(config: dict, out_dir: str, job_id: str, control_name: str, topic: str, lease_s: float,
             job_function: str) -> str:
    """A Dask task: run one job in a child process, forward its progress, obey the control
    record. Returns ``"done"`` or ``"interrupted"``; an error raises."""
    from distributed import Variable, get_worker

    worker = get_worker()
    control = Variable(control_name)
    read_fd, write_fd = os.pipe()
    with tempfile.TemporaryFile() as stderr:
        process = subprocess.Popen(
            [sys.executable, "-m", "orchestrator.job_process", str(write_fd)],
            stdin=subprocess.PIPE, stderr=stderr, pass_fds=(write_fd,),
            start_new_session=True,  # a terminal's Ctrl-C is for the launcher; the job gets SIGTERM from us
        )
        os.close(write_fd)
        process.stdin.write(json.dumps({"config": config, "out_dir": out_dir, "job_id": job_id,
                                        "job_function": job_function}).encode())
        process.stdin.close()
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
        told_to_stop = _supervise(process, control, job_id, lease_s)
        reader.join()
        if told_to_stop and process.returncode == -signal.SIGTERM:
            return "interrupted"  # stopped before it could checkpoint: it resumes from the last one
        if process.returncode != 0 or not outcome:
            stderr.seek(0)
            tail = stderr.read().decode(errors="replace")[-3000:]
            raise RuntimeError(f"job {job_id}: its process on {worker.address} ended with "
                               f"{describe_exit(process.returncode)}\n{tail}")
    return outcome[0]


def _supervise(process: subprocess.Popen, control, job_id: str, lease_s: float) -> bool:
    """Wait for the job's process; SIGTERM it (once) when the launcher asks or is gone.
    Returns whether it was told to stop."""
    last_beat, last_change = None, time.monotonic()
    told = False
    while process.poll() is None:
        try:
            record = control.get(timeout=1)
        except Exception:  # timed out, or the record is gone with its launcher
            record = None
        if record is not None and record["beat"] != last_beat:
            last_beat, last_change = record["beat"], time.monotonic()
        asked = record is not None and (record["stop_all"] or job_id in record["stop"])
        launcher_gone = time.monotonic() - last_change > lease_s / 2
        if not told and (asked or launcher_gone):
            process.send_signal(signal.SIGTERM)
            told = True
        time.sleep(TICK_S)
    process.wait()
    return told
