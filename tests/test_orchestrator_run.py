"""Sweeps run end to end with the real trainer: the smoke sweep on 2 workers, a worker
SIGKILLed mid-job, the launcher SIGKILLed and rerun, two launchers at once, a changed grid,
and the Dask backend against real ``dask scheduler`` / ``dask worker`` processes."""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time
import tomllib
from pathlib import Path

import psutil
import pytest

from slimebot.orchestrator.queue import JobQueue
from slimebot.runlog.format import AGENT_NAMES, read_log_dir

ROOT = Path(__file__).resolve().parent.parent
TINY = """
[sweep]
name = "tiny"
[base]
mode = "1v1"
total_steps = {total_steps}
checkpoint_every = 4096
[base.env]
n_games = 16
[base.curriculum]
delta = 50.0
eval_every = 8192
eval_episodes = 4
[base.selfplay]
champion_threshold = -9.0
[base.ppo]
preset = "parallel"
n_steps = 128
batch_size = 256
[grid]
seed = {seeds}
"""


# A test that stops, kills or cancels a running job holds it first (the conftest's ``hold``):
# three rollouts in, past the first checkpoint (4,096) and before the second. The job waits
# there until it is stopped, killed or released, so the test acts on a running job at a
# known step however fast the machine is.
HELD_AT = 6_144


def tiny_sweep(tmp_path: Path, seeds: list[int], total_steps: int = 12_288, name: str = "tiny.toml") -> Path:
    path = tmp_path / name
    path.write_text(TINY.format(total_steps=total_steps, seeds=seeds))
    return path


def slimebot(*args: str) -> list[str]:
    return [sys.executable, "-m", "slimebot.orchestrator.cli", *args]


def run_sweep(sweep_file: Path, results: Path, *options: str, timeout: float = 240,
              env: dict[str, str] | None = None) -> subprocess.CompletedProcess:
    return subprocess.run(slimebot("sweep", "run", str(sweep_file), "--results", str(results), "--quiet", *options),
                          capture_output=True, text=True, timeout=timeout, cwd=ROOT, env=env)


def start_sweep(sweep_file: Path, results: Path, *options: str, **popen) -> subprocess.Popen:
    """A launcher in the background (output captured unless told otherwise)."""
    popen = {"stdout": subprocess.PIPE, "stderr": subprocess.PIPE, "text": True, **popen}
    return subprocess.Popen(slimebot("sweep", "run", str(sweep_file), "--results", str(results), *options),
                            cwd=ROOT, **popen)


def assert_all_done_once(results: Path, sweep: str = "tiny", attempts: int | None = None) -> dict[str, dict]:
    """Every job done, with every step in its log exactly once."""
    jobs = status(results)
    for job_id, job in jobs.items():
        assert job["state"] == "done", (job_id, job)
        assert attempts is None or job["attempts"] == attempts, (job_id, job)
        assert_logged_once(results / sweep / job_id)
    return jobs


def status(results: Path) -> dict[str, dict]:
    out = subprocess.run(slimebot("sweep", "status", "--results", str(results), "--json"),
                         capture_output=True, text=True, check=True, cwd=ROOT).stdout
    return {job["id"]: job for job in json.loads(out)}


def assert_logged_once(job_dir: Path) -> None:
    """Every rollout's update and every episode is in the log exactly once, none missing."""
    config = tomllib.loads((job_dir / "job.toml").read_text())
    rollout = config["env"]["n_games"] * config["ppo"]["n_steps"]
    updates: dict[str, list[int]] = {}
    episodes, segments = [], []
    for record in read_log_dir(job_dir / "log"):
        if record.topic == "/ppo/update":
            updates.setdefault(record.payload["agent"], []).append(record.payload["step"])
        elif record.topic == "/train/episode":
            episodes.append(record.payload["episode"])
        elif record.topic == "/job":
            segments.append(record.payload["segment"])
    expected = list(range(rollout, config["total_steps"] + 1, rollout))
    assert sorted(updates) == AGENT_NAMES[config["mode"]]
    for agent, steps in updates.items():
        assert steps == expected, f"{job_dir.name}: {agent}'s updates are not every rollout exactly once"
    assert episodes == list(range(1, len(episodes) + 1)) and episodes
    assert segments == list(range(1, len(segments) + 1))


def wait_for(condition, timeout: float = 120, what: str = "condition"):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = condition()
        if value:
            return value
        time.sleep(0.1)
    raise AssertionError(f"timed out waiting for {what}")


def owner_pid(db: Path, job_id: str) -> int:
    """The process id of the worker that holds ``job_id``'s lease."""
    with JobQueue(db) as queue:
        owner = queue.job(job_id).lease_owner
    return int(owner.split(":")[1])


def test_smoke_sweep_end_to_end_with_two_workers_then_figures(tmp_path):
    results = tmp_path / "runs"
    done = run_sweep(ROOT / "sweeps" / "smoke.toml", results, "--workers", "2", timeout=400)
    assert done.returncode == 0, done.stderr
    jobs = assert_all_done_once(results, "smoke", attempts=1)
    assert len(jobs) >= 6
    for job in jobs.values():
        assert job["steps_done"] == job["steps_total"] > 0 and job["depth"] is not None
    # Running it again resumes: everything is done, nothing runs again.
    again = run_sweep(ROOT / "sweeps" / "smoke.toml", results, "--workers", "2")
    assert again.returncode == 0 and {j["attempts"] for j in status(results).values()} == {1}
    # The README's main job (its set-up command): figures from the sweep's logs.
    figures = subprocess.run(slimebot("figures", "--results", str(results), "--out", str(results / "figures")),
                             capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert figures.returncode == 0, figures.stderr
    assert list((results / "figures").glob("*.png"))


def test_a_sigkilled_worker_s_job_resumes_from_its_checkpoint(tmp_path, hold):
    results = tmp_path / "runs"
    sweep = tiny_sweep(tmp_path, [0, 1])
    launcher = start_sweep(sweep, results, "--workers", "2", "--lease-seconds", "5", env=hold.environment(HELD_AT))
    job_id = hold.wait(results / "tiny", HELD_AT)[0]
    os.kill(owner_pid(results / "tiny" / "queue.sqlite", job_id), signal.SIGKILL)
    hold.release(results / "tiny")  # the other job goes on
    out, err = launcher.communicate(timeout=240)
    assert launcher.returncode == 0, err
    jobs = assert_all_done_once(results)
    assert jobs[job_id]["attempts"] == 2 and jobs[job_id]["tries"] == 2 and jobs[job_id]["resumed_from"] == 4_096
    # the restart is visible: a line in the live view, the tries and the step in the table
    assert f"{job_id}: running again (restart: try 2, resumed from step {jobs[job_id]['resumed_from']:,})" in out
    row = next(line for line in out.splitlines() if line.startswith(job_id))
    assert row.split()[-2:] == ["2", f"{jobs[job_id]['resumed_from']:,}"]
    with JobQueue(results / "tiny" / "queue.sqlite") as queue:
        assert "killed by SIGKILL" in queue.job(job_id).error


def test_a_sigkilled_launcher_or_a_crash_then_a_rerun_completes(tmp_path, hold):
    results = tmp_path / "runs"
    sweep = tiny_sweep(tmp_path, [0, 1], total_steps=16_384)
    db = results / "tiny" / "queue.sqlite"
    holding = hold.environment(HELD_AT, HELD_AT + 4_096)
    launcher = start_sweep(sweep, results, "--quiet", "--workers", "2", stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                           env=holding)
    hold.wait(results / "tiny", HELD_AT)
    workers = psutil.Process(launcher.pid).children()
    launcher.kill()
    launcher.wait()
    # Its workers are told (the kernel's parent-death signal): they checkpoint and give their jobs back.
    psutil.wait_procs(workers, timeout=60)
    assert not any(w.is_running() and w.status() != psutil.STATUS_ZOMBIE for w in workers)
    with JobQueue(db) as queue:
        assert queue.counts()["running"] == 0
        assert all(row.attempts == 0 for row in queue.jobs() if row.state == "pending")
    # Again, and this time the whole machine "crashes": launcher and workers SIGKILLed at
    # once, leaving leases nobody renews. The next run takes the jobs back when they run out.
    launcher = start_sweep(sweep, results, "--quiet", "--workers", "2", "--lease-seconds", "3",
                           stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=holding)
    hold.wait(results / "tiny", HELD_AT + 4_096)  # a job resumed, and held again further on
    everyone = [psutil.Process(launcher.pid), *psutil.Process(launcher.pid).children()]
    for process in everyone:
        process.kill()
    psutil.wait_procs(everyone, timeout=30)
    with JobQueue(db) as queue:
        assert queue.counts()["running"] >= 1  # held by the dead
    rerun = run_sweep(sweep, results, "--workers", "2", "--lease-seconds", "3")
    assert rerun.returncode == 0, rerun.stderr
    jobs = assert_all_done_once(results)
    assert max(job["attempts"] for job in jobs.values()) == 2  # the lost attempt counts


def test_two_launchers_at_once_never_run_a_job_twice(tmp_path):
    results = tmp_path / "runs"
    sweep = tiny_sweep(tmp_path, [0, 1, 2, 3])
    launchers = [start_sweep(sweep, results, "--workers", "1") for _ in range(2)]
    outputs = [launcher.communicate(timeout=240) for launcher in launchers]
    assert [launcher.returncode for launcher in launchers] == [0, 0], outputs
    jobs = assert_all_done_once(results, attempts=1)
    assert all(job["tries"] == 1 for job in jobs.values()), jobs   # each job started once, by one worker
    # The launchers print the starts they see, with the worker that runs the job: never two
    # workers for one job. (A launcher sees a state when it polls the queue: a job that
    # starts and ends between two polls has its start told without the worker, gone by then.)
    workers: dict[str, set[str]] = {}
    for out, _ in outputs:
        for line in out.splitlines():
            if ": running (" in line and " on " in line:
                job_id, worker = line.split("] ", 1)[1].split(":", 1)[0], line.rsplit(" on ", 1)[1]
                workers.setdefault(job_id, set()).add(worker)
    assert workers and set(workers) <= set(jobs) and all(len(w) == 1 for w in workers.values()), workers


def test_a_changed_grid_is_refused_unless_allowed(tmp_path):
    results = tmp_path / "runs"
    assert run_sweep(tiny_sweep(tmp_path, [0], total_steps=4096), results, "--workers", "1").returncode == 0
    before = status(results)
    grown = tiny_sweep(tmp_path, [0, 1], total_steps=4096, name="grown.toml")
    refused = run_sweep(grown, results, "--workers", "1")
    assert refused.returncode == 2
    assert "changed" in refused.stderr and "--allow-changes" in refused.stderr and "1 new" in refused.stderr
    assert status(results) == before
    allowed = run_sweep(grown, results, "--workers", "1", "--allow-changes")
    assert allowed.returncode == 0, allowed.stderr
    after = status(results)
    assert len(after) == 2 and {j["state"] for j in after.values()} == {"done"}
    assert {k: after[k]["attempts"] for k in before} == {k: 1 for k in before}  # the old job did not rerun



def test_a_sweep_folder_made_before_the_curriculum_keys_moved_is_refused_with_the_reason(tmp_path):
    """Its queue holds configs with eta, init_depth, incremental and stuck under [env], and
    ids hashed from that layout: every job id changed, so the folder cannot resume."""
    from slimebot.orchestrator.sweep import read_sweep_file
    from slimebot.runlog.config_keys import MOVED_KEYS

    sweep = read_sweep_file(tiny_sweep(tmp_path, [0]))
    old = sweep.jobs[0].config
    for key in (moved.split(".")[1] for moved in MOVED_KEYS):
        old["env"][key] = old["curriculum"].pop(key)
    (tmp_path / "runs" / "tiny").mkdir(parents=True)
    with JobQueue(tmp_path / "runs" / "tiny" / "queue.sqlite", create=True) as queue:
        queue.add_jobs([("seed0-0123abcd", old)])
    refused = run_sweep(tiny_sweep(tmp_path, [0]), tmp_path / "runs", "--workers", "1")
    assert refused.returncode == 2 and len(refused.stderr.strip().splitlines()) == 1
    assert "made before slimebot 0.2.0 moved env.init_depth" in refused.stderr
    assert "finish it with the version that made it" in refused.stderr

# ---- Dask: a real scheduler and workers on 127.0.0.1 ------------------------------------------


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def dask_cluster(tmp_path_factory, module_hold):
    """A scheduler and two single-thread workers (each with its nanny), shared by the tests;
    their jobs hold at ``HELD_AT`` (``module_hold``)."""
    port = free_port()
    address = f"tcp://127.0.0.1:{port}"
    logs = open(tmp_path_factory.mktemp("dask") / "dask.log", "w")
    # `python -m dask`: this interpreter's Dask, whether or not its bin/ is on PATH
    dask = [sys.executable, "-m", "dask"]
    scheduler = subprocess.Popen([*dask, "scheduler", "--host", "127.0.0.1", "--port", str(port),
                                  "--no-dashboard"], stdout=logs, stderr=logs, cwd=ROOT)
    workers = subprocess.Popen([*dask, "worker", address, "--host", "127.0.0.1", "--nworkers", "2", "--nthreads", "1",
                                "--no-dashboard"], stdout=logs, stderr=logs, cwd=ROOT, env=module_hold.environment(HELD_AT))
    from distributed import Client

    with Client(address, timeout="60s") as client:
        client.wait_for_workers(2, timeout=60)
    yield address
    for process in (workers, scheduler):
        process.terminate()
    for process in (workers, scheduler):
        try:
            process.wait(timeout=30)
        except subprocess.TimeoutExpired:
            process.kill()
    logs.close()


def job_processes() -> list[psutil.Process]:
    found = []
    for process in psutil.process_iter(["cmdline"]):
        if "slimebot.orchestrator.job_process" in (process.info["cmdline"] or []):
            found.append(process)
    return found


def job_process_of(job_id: str) -> psutil.Process | None:
    """The running job process that has a file of ``job_id``'s folder open (its log segment)."""
    for process in job_processes():
        try:
            if process.is_running() and any(f"/{job_id}/" in f.path for f in process.open_files()):
                return process
        except psutil.Error:
            continue
    return None


def test_dask_backend_survives_a_lost_worker(tmp_path, dask_cluster, module_hold):
    results = tmp_path / "runs"
    sweep = tiny_sweep(tmp_path, [0, 1])
    launcher = start_sweep(sweep, results, "--dask", dask_cluster)
    job_id = module_hold.wait(results / "tiny", HELD_AT)[0]
    # that job's process (the one whose open log segment is in its folder), not the other job's
    victims = [wait_for(lambda: job_process_of(job_id), what=f"the job process of {job_id}")]
    dask_worker = victims[0].parent()
    dask_worker.kill()  # the Dask worker process (its nanny restarts it); its job process dies with it
    psutil.wait_procs([victims[0]], timeout=10)
    assert not victims[0].is_running() or victims[0].status() == psutil.STATUS_ZOMBIE
    module_hold.release(results / "tiny")  # the other job goes on
    out, err = launcher.communicate(timeout=300)
    assert launcher.returncode == 0, err
    jobs = assert_all_done_once(results)
    # the rerun on another worker is a try of its own, resumed from a checkpoint, and is shown
    assert jobs[job_id]["tries"] == 2 and jobs[job_id]["resumed_from"] is not None, jobs[job_id]
    assert f"{job_id}: running again (restart: try 2, resumed from" in out


def default_sigint() -> None:
    """The launcher as a terminal starts it: SIGINT at its default (a test run in the
    background of a non-interactive shell inherits SIGINT ignored)."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def ignored_sigint() -> None:
    """The launcher as a script starts it in the background (``slimebot sweep run ... &``):
    SIGINT ignored, as a shell starts every background command."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def test_kill_int_stops_a_launcher_started_in_the_background_by_a_script(tmp_path, hold):
    results = tmp_path / "runs"
    sweep = tiny_sweep(tmp_path, [0])
    launcher = start_sweep(sweep, results, "--quiet", "--workers", "1", start_new_session=True,
                           preexec_fn=ignored_sigint, env=hold.environment(HELD_AT))
    hold.wait(results / "tiny", HELD_AT)
    os.kill(launcher.pid, signal.SIGINT)  # kill -INT PID: the launcher restored Python's handler
    out, err = launcher.communicate(timeout=120)
    assert launcher.returncode == 130 and "run the same command again to resume" in err


@pytest.mark.parametrize("backend", [["--workers", "2"], ["--dask", "local"]], ids=["local", "dask-local"])
def test_ctrl_c_checkpoints_running_jobs_and_a_rerun_resumes(tmp_path, backend, hold):
    results = tmp_path / "runs"
    sweep = tiny_sweep(tmp_path, [0, 1])
    db = results / "tiny" / "queue.sqlite"
    launcher = start_sweep(sweep, results, "--quiet", *backend, start_new_session=True, preexec_fn=default_sigint,
                           env=hold.environment(HELD_AT))
    hold.wait(results / "tiny", HELD_AT)
    os.killpg(launcher.pid, signal.SIGINT)  # what Ctrl-C in a terminal does: SIGINT to the whole process group
    out, err = launcher.communicate(timeout=120)
    assert launcher.returncode == 130 and "run the same command again to resume" in err
    with JobQueue(db) as queue:
        rows = queue.jobs()
    interrupted = [row for row in rows if row.state == "pending" and row.steps_done]
    assert interrupted and all(row.attempts == 0 and row.lease_owner is None for row in interrupted), rows
    for row in interrupted:  # each stopped at a checkpoint of its own
        assert list((results / "tiny" / row.id / "checkpoints").glob(f"*{row.steps_done}*"))
    rerun = run_sweep(sweep, results, *backend)
    assert rerun.returncode == 0, rerun.stderr
    assert_all_done_once(results, attempts=1)


def test_cancel_stops_a_running_job_and_retry_finishes_it(tmp_path, hold):
    results = tmp_path / "runs"
    sweep = tiny_sweep(tmp_path, [0, 1])
    launcher = start_sweep(sweep, results, "--quiet", "--workers", "1", "--lease-seconds", "4",
                           env=hold.environment(HELD_AT))
    job_id = hold.wait(results / "tiny", HELD_AT)[0]
    cancel = subprocess.run(slimebot("sweep", "cancel", "--results", str(results), job_id),
                            capture_output=True, text=True, cwd=ROOT)
    assert cancel.returncode == 0 and job_id in cancel.stdout
    # its worker sees the cancel at a heartbeat and stops the job, which checkpoints where it held
    wait_for(lambda: list((results / "tiny" / job_id / "checkpoints").glob(f"*{HELD_AT:012d}*")),
             what="the cancelled job's checkpoint")
    hold.release(results / "tiny")  # the other job goes on
    out, err = launcher.communicate(timeout=180)
    assert launcher.returncode == 0, err  # the other job ran; the cancelled one stopped
    jobs = status(results)
    assert jobs[job_id]["state"] == "cancelled" and jobs[job_id]["steps_done"] < jobs[job_id]["steps_total"]
    assert [j["state"] for k, j in jobs.items() if k != job_id] == ["done"]
    retry = subprocess.run(slimebot("sweep", "retry", "--results", str(results)), capture_output=True, text=True, cwd=ROOT)
    assert retry.returncode == 0 and job_id in retry.stdout
    assert run_sweep(sweep, results, "--workers", "1").returncode == 0
    assert_all_done_once(results)


def test_dask_tasks_stop_when_their_launcher_is_lost_and_a_new_launcher_resumes(tmp_path, dask_cluster, module_hold):
    results = tmp_path / "runs"
    sweep = tiny_sweep(tmp_path, [0])
    launcher = start_sweep(sweep, results, "--quiet", "--dask", dask_cluster, "--lease-seconds", "4")
    module_hold.wait(results / "tiny", HELD_AT)
    job = wait_for(lambda: [p for p in job_processes() if p.is_running()], what="the job's process")[0]
    launcher.kill()  # the task keeps running on the cluster, but hears nothing from its launcher
    launcher.communicate()
    psutil.wait_procs([job], timeout=30)  # after half a lease it stops the job, which checkpoints
    assert not job.is_running() or job.status() == psutil.STATUS_ZOMBIE
    rerun = run_sweep(sweep, results, "--dask", dask_cluster, "--lease-seconds", "4")  # waits out the old lease
    assert rerun.returncode == 0, rerun.stderr
    assert_all_done_once(results)


def test_cancel_names_its_jobs_or_says_all(tmp_path):
    """An empty list of job ids (a script's variable that came out empty) cancels nothing:
    'sweep cancel' needs the jobs or --all."""
    done = subprocess.run(slimebot("sweep", "cancel", "--results", str(tmp_path)), capture_output=True, text=True)
    assert done.returncode == 2
    assert done.stderr.strip().splitlines()[-1] == (
        "slimebot sweep: error: cancel: no job named; name the jobs to cancel (JOB_ID ...), or pass --all to cancel "
        "every pending and running job")
