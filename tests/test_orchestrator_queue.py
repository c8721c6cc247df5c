"""The SQLite job queue: claims, leases, attempts, cancel and retry; and the local
backend's worker processes, with the small step job of test_orchestrator_stepjob."""

from __future__ import annotations

import multiprocessing
import os
import signal
import time
from pathlib import Path

import pytest

from slimebot.orchestrator.local import LocalBackend
from slimebot.orchestrator.queue import JobQueue
from test_orchestrator_stepjob import logged_steps

STEP_JOB = "test_orchestrator_stepjob:step_job"


def make_queue(tmp_path: Path, configs: dict[str, dict]) -> Path:
    db = tmp_path / "queue.sqlite"
    with JobQueue(db, create=True) as queue:
        queue.add_jobs(configs.items())
    return db


def test_claims_go_to_one_owner_each_in_order(tmp_path):
    db = make_queue(tmp_path, {f"j{i}": {"i": i} for i in range(3)})
    queue = JobQueue(db)
    assert queue.add_jobs([("j0", {"i": 99})]) == 0  # already there: left alone
    claims = [queue.claim(f"w{i}", lease_s=60, max_attempts=3) for i in range(4)]
    assert [c.id for c in claims[:3]] == ["j0", "j1", "j2"] and claims[3] is None
    assert claims[0].config == {"i": 0} and claims[0].attempts == 1
    assert queue.renew("j0", "w1", 60) is None  # not w1's job
    assert queue.report_progress("j0", "w0", {"steps_done": 5, "steps_total": 10, "depth": 0.5})
    assert queue.complete("j0", "w0")
    assert queue.counts() == {"pending": 0, "running": 2, "done": 1, "failed": 0, "cancelled": 0}
    row = queue.job("j0")
    assert (row.state, row.steps_done, row.lease_owner) == ("done", 5, None)


def test_expired_lease_is_taken_back_until_attempts_run_out(tmp_path):
    queue = JobQueue(make_queue(tmp_path, {"j": {}}))
    assert queue.claim("dead-1", lease_s=0.2, max_attempts=2).id == "j"
    assert queue.claim("w", lease_s=0.2, max_attempts=2) is None  # lease still live
    time.sleep(0.3)
    second = queue.claim("dead-2", lease_s=0.2, max_attempts=2)
    assert (second.id, second.attempts) == ("j", 2)
    assert queue.renew("j", "dead-1", 60) is None  # the first worker lost it
    time.sleep(0.3)
    assert queue.claim("w", lease_s=60, max_attempts=2) is None
    row = queue.job("j")
    assert row.state == "failed" and "dead-2 was lost" in row.error and "attempt 2 of 2" in row.error


def test_errors_retry_then_fail_and_retry_resets(tmp_path):
    queue = JobQueue(make_queue(tmp_path, {"j": {}}))
    queue.claim("w", 60, max_attempts=2)
    assert queue.fail("j", "w", "Traceback ...\nValueError: first", max_attempts=2) == "pending"
    queue.claim("w", 60, max_attempts=2)
    assert queue.fail("j", "w", "x" * 10_000 + "ValueError: second", max_attempts=2) == "failed"
    row = queue.job("j")
    assert row.error.endswith("ValueError: second") and len(row.error) == 4000
    assert queue.retry() == ["j"]
    assert (queue.job("j").state, queue.job("j").attempts) == ("pending", 0)
    with pytest.raises(ValueError, match="unknown job id"):
        queue.cancel(["nope"])


def test_cancel_reaches_the_running_worker_and_release_does_not_count(tmp_path):
    queue = JobQueue(make_queue(tmp_path, {"a": {}, "b": {}}))
    queue.claim("w", 60, 3)
    assert queue.release("a", "w")
    assert (queue.job("a").state, queue.job("a").attempts) == ("pending", 0)
    queue.claim("w", 60, 3)
    assert queue.cancel(["a"]) == ["a"]
    assert queue.renew("a", "w", 60) == "cancelled"  # the worker's heartbeat sees it
    assert not queue.complete("a", "w")
    assert queue.job("a").state == "cancelled"


def _claim_all(db: str, owner: str, out: "multiprocessing.Queue") -> None:
    queue = JobQueue(db)
    claimed = []
    while (job := queue.claim(owner, 60, 3)) is not None:
        claimed.append(job.id)
    out.put(claimed)


def test_concurrent_claimers_never_share_a_job(tmp_path):
    db = make_queue(tmp_path, {f"j{i:03d}": {} for i in range(200)})
    context = multiprocessing.get_context("spawn")
    out = context.Queue()
    processes = [context.Process(target=_claim_all, args=(str(db), f"w{i}", out)) for i in range(4)]
    for p in processes:
        p.start()
    claimed = [out.get(timeout=60) for _ in processes]
    for p in processes:
        p.join()
    everything = [job for part in claimed for job in part]
    assert sorted(everything) == [f"j{i:03d}" for i in range(200)]


# ---- the local backend with real worker processes -------------------------------------


def step_configs(n: int, steps: int, **extra) -> dict[str, dict]:
    return {f"job{i}": {"seed": i, "total_steps": steps, "checkpoint_every": 20, **extra} for i in range(n)}


def test_local_backend_runs_every_job_once_with_failures_retried(tmp_path):
    configs = step_configs(3, 60, step_seconds=0.001)
    configs["flaky"] = {**configs["job0"], "seed": 7, "fail_on_attempt": [1]}
    configs["broken"] = {**configs["job0"], "seed": 8, "fail_on_attempt": [1, 2]}
    db = make_queue(tmp_path, configs)
    backend = LocalBackend(workers=2, lease_s=5, max_attempts=2, job_function=STEP_JOB)
    assert backend.run(db, tmp_path) is False
    queue = JobQueue(db)
    states = {row.id: row.state for row in queue.jobs()}
    assert states == {"job0": "done", "job1": "done", "job2": "done", "flaky": "done", "broken": "failed"}
    assert "planned failure of broken on attempt 2" in queue.job("broken").error
    for job_id in ("job0", "job1", "job2", "flaky"):
        assert logged_steps(tmp_path / job_id) == list(range(1, 61))
        assert queue.job(job_id).steps_done == 60


def _sigkill_when_running(db: Path, job_id: str, after_step: int) -> int:
    queue = JobQueue(db)
    while True:
        row = queue.job(job_id)
        if row.state == "running" and (row.steps_done or 0) >= after_step:
            pid = int(row.lease_owner.split(":")[1])
            os.kill(pid, signal.SIGKILL)
            return pid
        time.sleep(0.02)


def test_a_sigkilled_worker_s_job_resumes_and_logs_every_step_once(tmp_path):
    import threading

    db = make_queue(tmp_path, step_configs(2, 200, step_seconds=0.005))
    killed = []
    killer = threading.Thread(target=lambda: killed.append(_sigkill_when_running(db, "job0", 50)))
    killer.start()
    assert LocalBackend(workers=2, lease_s=5, max_attempts=3, job_function=STEP_JOB).run(db, tmp_path) is False
    killer.join()
    queue = JobQueue(db)
    row = queue.job("job0")
    assert killed and row.state == "done" and row.attempts == 2
    assert "killed by SIGKILL" in row.error
    for job_id in ("job0", "job1"):
        assert logged_steps(tmp_path / job_id) == list(range(1, 201))


def test_a_stop_that_comes_before_the_job_s_own_handlers_reaches_the_job(tmp_path):
    """SIGTERM to a worker whose job has started but not yet installed its handlers (a
    training job being built) is caught by the worker's flag: the worker passes it on at
    the job's first progress report, and the job stops there instead of running to its end."""
    import psutil
    import threading

    db = make_queue(tmp_path, step_configs(1, 100, pause_on_first_start=True))

    def stop_the_paused_worker() -> None:
        while True:
            for child in psutil.Process().children():
                if child.status() == psutil.STATUS_STOPPED:
                    child.send_signal(signal.SIGTERM)
                    child.send_signal(signal.SIGCONT)
                    return
            time.sleep(0.02)

    stopper = threading.Thread(target=stop_the_paused_worker)
    stopper.start()
    assert LocalBackend(workers=1, lease_s=5, max_attempts=3, job_function=STEP_JOB).run(db, tmp_path) is False
    stopper.join()
    row = JobQueue(db).job("job0")
    # stopped after its first step, then run again by a new worker: every step logged once
    assert (row.state, row.tries, row.attempts) == ("done", 2, 1)
    assert logged_steps(tmp_path / "job0") == list(range(1, 101))


def test_every_registered_backend_offers_the_backend_interface():
    from slimebot.orchestrator.backend import BACKENDS, Backend, make_backend
    from slimebot.orchestrator.dask_backend import DaskBackend

    made = {name: make_backend(name, "local" if name == "dask" else None, workers=3, lease_s=7, max_attempts=2)
            for name in BACKENDS}
    assert set(made) == {"local", "dask"} and all(isinstance(backend, Backend) for backend in made.values())
    assert isinstance(made["local"], LocalBackend) and made["local"].workers == 3
    assert isinstance(made["dask"], DaskBackend) and made["dask"].local_workers == 3
    assert all((b.lease_s, b.max_attempts) == (7, 2) for b in made.values())
    assert not isinstance(object(), Backend)


def test_every_start_is_a_try_with_the_step_it_resumed_from(tmp_path):
    queue = JobQueue(make_queue(tmp_path, {"j": {}}))
    first = queue.claim("w1", lease_s=0.2, max_attempts=5)
    assert (first.tries, first.resumed_from) == (1, None)
    queue.report_progress("j", "w1", {"steps_done": 5000, "checkpoint_step": 4096})
    time.sleep(0.3)  # w1 is lost: its lease runs out and w2 takes the job
    second = queue.claim("w2", lease_s=60, max_attempts=5)
    assert (second.tries, second.resumed_from) == (2, 4096)
    queue.report_progress("j", "w2", {"steps_done": 9000, "checkpoint_step": 8192})
    assert queue.restarted("j", "w2") and not queue.restarted("j", "w1")  # a rerun under the same lease
    assert (queue.job("j").tries, queue.job("j").resumed_from, queue.job("j").attempts) == (3, 8192, 2)
    queue.release("j", "w2")  # stopped (Ctrl-C): not an attempt, but the next start is a try
    assert queue.claim("w3", 60, max_attempts=5).tries == 4


def test_a_queue_made_before_tries_were_counted_gets_them(tmp_path):
    db = make_queue(tmp_path, {"j": {}})
    with JobQueue(db) as queue:
        queue.claim("w", 60, max_attempts=3)
        queue._db.execute("ALTER TABLE jobs DROP COLUMN tries")
        queue._db.execute("ALTER TABLE jobs DROP COLUMN resumed_from")
    with JobQueue(db) as queue:
        assert (queue.job("j").tries, queue.job("j").resumed_from) == (1, None)


def test_a_job_shows_where_it_runs_when_its_lease_owner_is_a_dask_launcher(tmp_path):
    from slimebot.orchestrator.status import job_status

    queue = JobQueue(make_queue(tmp_path, {"j0": {"i": 0}}))
    queue.claim("dask@host:1:abc", lease_s=60, max_attempts=3)
    assert job_status(queue.job("j0"))["worker"] == "dask@host:1:abc"
    assert not queue.runs_on_place("j0", "someone-else", "tcp://127.0.0.1:1")  # only the owner says
    assert queue.runs_on_place("j0", "dask@host:1:abc", "tcp://127.0.0.1:40001")
    assert job_status(queue.job("j0"))["worker"] == "tcp://127.0.0.1:40001"  # the Dask worker, not the launcher
    queue.release("j0", "dask@host:1:abc")
    queue.claim("worker@host:2:def", lease_s=60, max_attempts=3)
    assert job_status(queue.job("j0"))["worker"] == "worker@host:2:def"  # a new claim: its owner again
