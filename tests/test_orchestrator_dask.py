"""The Dask backend on clusters that grow and shrink, and the ways into it.

With the small step job of test_orchestrator_stepjob: an adaptive ``distributed.LocalCluster``
grows while jobs wait and shrinks after; dask-jobqueue's ``LocalCluster`` (SLURMCluster's
machinery, local processes for batch jobs) grows too, and a batch job SIGKILLed mid-job,
as a walltime would, loses nothing: its job resumes from its checkpoint, every job run
once. With the real trainer: ``--dask-scheduler-file``, ``slimebot.orchestrator.run_sweep`` with a
Client or a cluster object, and the SLURM recipe of docs/sweeps.md run as written on
dask-jobqueue's LocalCluster."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import psutil
import pytest

from slimebot.orchestrator.dask_backend import DaskBackend, dashboard_link
from test_orchestrator_run import wait_for
from slimebot.orchestrator.queue import JobQueue
from test_orchestrator_queue import STEP_JOB, make_queue, step_configs
from test_orchestrator_stepjob import logged_steps

TESTS = Path(__file__).resolve().parent


@pytest.fixture
def step_job_importable(monkeypatch):
    """The job processes, children of the Dask workers, import the step job from tests/."""
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join(filter(None, [str(TESTS), os.environ.get("PYTHONPATH")])))




def joined_workers(cluster) -> int:
    return len(cluster.scheduler_info["workers"])


def assert_each_job_ran_once(db: Path, sweep_dir: Path, steps: int) -> None:
    """Done, on its first attempt, its function called once, every step logged once."""
    with JobQueue(db) as queue:
        rows = queue.jobs()
    for row in rows:
        assert (row.state, row.attempts) == ("done", 1), row
        assert (sweep_dir / row.id / "attempts.txt").read_text() == "1", row.id
        assert logged_steps(sweep_dir / row.id) == list(range(1, steps + 1)), row.id


def test_an_adaptive_local_cluster_grows_while_jobs_wait_and_shrinks_after(tmp_path, step_job_importable):
    from distributed import LocalCluster

    steps = 300
    db = make_queue(tmp_path, step_configs(6, steps, step_seconds=0.02))  # about 6 s a job
    seen: list[tuple[int, int]] = []  # at each launcher tick: (workers, jobs waiting)
    with LocalCluster(n_workers=0, threads_per_worker=1, processes=True, host="127.0.0.1",
                      dashboard_address=None) as cluster:
        cluster.adapt(minimum=1, maximum=2, interval="500ms", wait_count=2)
        backend = DaskBackend(client=cluster, lease_s=10, job_function=STEP_JOB)
        interrupted = backend.run(db, tmp_path, on_tick=lambda q: seen.append((joined_workers(cluster),
                                                                               q.counts()["pending"])))
        assert interrupted is False
        wait_for(lambda: joined_workers(cluster) == 1, what="the cluster to shrink back to its minimum")
    assert any(workers == 2 and waiting >= 2 for workers, waiting in seen), seen
    assert max(workers for workers, _ in seen) == 2
    assert_each_job_ran_once(db, tmp_path, steps)


# ---- the ways in: a scheduler file, and slimebot.orchestrator.run_sweep (with the real trainer) --


def test_a_sweep_runs_on_a_scheduler_file_s_cluster_and_from_python_with_a_client_or_a_cluster(tmp_path):
    from distributed import Client, LocalCluster

    from slimebot import orchestrator
    from test_orchestrator_run import assert_all_done_once, run_sweep as run_sweep_command, tiny_sweep

    sweep = tiny_sweep(tmp_path, [0])
    scheduler_file = tmp_path / "scheduler.json"
    with (LocalCluster(n_workers=1, threads_per_worker=1, processes=True, host="127.0.0.1",
                       dashboard_address=None) as cluster,
          Client(cluster) as client):
        client.write_scheduler_file(str(scheduler_file))  # what 'dask scheduler --scheduler-file' writes
        command = run_sweep_command(sweep, tmp_path / "cli", "--dask-scheduler-file", str(scheduler_file))
        assert command.returncode == 0, command.stderr
        assert f"the Dask cluster at {cluster.scheduler_address}" in command.stdout
        assert_all_done_once(tmp_path / "cli", attempts=1)
        with JobQueue(tmp_path / "cli" / "tiny" / "queue.sqlite") as queue:  # where it ran: the Dask worker
            assert [row.runs_on for row in queue.jobs()] == list(client.scheduler_info()["workers"])

        states = orchestrator.run_sweep(sweep, tmp_path / "py", client=client, progress=False)
        assert [(s["state"], s["attempts"], s["steps_done"]) for s in states.values()] == [("done", 1, 12_288)]
        assert_all_done_once(tmp_path / "py", attempts=1)
        # Again with the cluster object: it resumes, so nothing runs again.
        assert orchestrator.run_sweep(sweep, tmp_path / "py", client=cluster, progress=False) == states
        assert client.status == "running"  # what the caller passed stays open


def test_the_dashboard_link_is_given_only_when_the_scheduler_runs_a_dashboard():
    class NoDashboard:  # a Client whose scheduler has no dashboard service
        @property
        def dashboard_link(self):
            raise KeyError("dashboard")

    class Dashboard:
        dashboard_link = "http://127.0.0.1:8787/status"

    class ClusterWithout:  # a cluster object says so with ""
        dashboard_link = ""

    assert dashboard_link(Dashboard()) == "http://127.0.0.1:8787/status"
    assert dashboard_link(NoDashboard()) is None and dashboard_link(ClusterWithout()) is None


# ---- dask-jobqueue: the job-script machinery of SLURMCluster / PBSCluster, run locally --------


def batch_job_processes(cluster) -> list[list[psutil.Process]]:
    """For each of the cluster's batch jobs running a job process: the batch job's process
    and everything under it (its nanny, Dask worker, job process)."""
    trees = []
    for job in list(cluster.workers.values()):
        if getattr(job, "job_id", None) is None:
            continue
        try:
            top = psutil.Process(int(job.job_id))
            tree = [top, *top.children(recursive=True)]
        except psutil.NoSuchProcess:
            continue
        if any("slimebot.orchestrator.job_process" in _cmdline(process) for process in tree):
            trees.append(tree)
    return trees


def _cmdline(process: psutil.Process) -> list[str]:
    """A process's command line, or none if it ended (or is a zombie) since it was listed."""
    try:
        return process.cmdline()
    except psutil.Error:
        return []


def test_a_dask_jobqueue_cluster_grows_and_a_batch_job_killed_at_its_walltime_loses_nothing(
        tmp_path, step_job_importable):
    import dask
    from dask_jobqueue.local import LocalCluster  # what SLURMCluster is, with local processes for batch jobs

    steps = 400
    db = make_queue(tmp_path, step_configs(6, steps, step_seconds=0.012))  # about 5 s a job
    seen: list[tuple[int, int]] = []  # at each launcher tick: (workers, jobs waiting)
    started: set[str] = set()  # the batch jobs' ids (here: their process ids)
    killed: list[psutil.Process] = []

    def watch(queue: JobQueue) -> None:
        seen.append((joined_workers(cluster), queue.counts()["pending"]))
        started.update(job.job_id for job in list(cluster.workers.values()) if job.job_id)
        running = [row for row in queue.jobs() if row.state == "running"]
        if not killed and len(running) == 2 and all((row.steps_done or 0) >= 100 for row in running):
            tree = batch_job_processes(cluster)[0]
            for process in tree:  # a walltime's end at its worst: SIGKILL, no time to checkpoint
                process.kill()
            killed.extend(tree)

    # The cluster forgets a lost batch job after lost-worker-timeout (15 s by default), then
    # adapt() submits the next one: 1 s here, so that it happens within the test's seconds.
    with (dask.config.set({"distributed.deploy.lost-worker-timeout": "1s"}),
          LocalCluster(cores=1, processes=1, memory="1GB", interface="lo",
                       scheduler_options={"dashboard_address": None}) as cluster):
        cluster.adapt(minimum_jobs=1, maximum_jobs=2, interval="500ms", wait_count=2)
        assert DaskBackend(client=cluster, lease_s=10, job_function=STEP_JOB).run(db, tmp_path, on_tick=watch) is False
    assert killed and not any(p.is_running() and p.status() != psutil.STATUS_ZOMBIE for p in killed)
    assert any(workers == 2 and waiting >= 2 for workers, waiting in seen), seen
    assert len(started) >= 3, started  # the killed batch job was replaced
    with JobQueue(db) as queue:
        rows = queue.jobs()
    reruns = [row.id for row in rows if (tmp_path / row.id / "attempts.txt").read_text() != "1"]
    assert len(reruns) == 1 and (tmp_path / reruns[0] / "attempts.txt").read_text() == "2"
    for row in rows:  # the killed job resumed from its checkpoint: every step logged once
        assert (row.state, row.attempts) == ("done", 1), row
        assert logged_steps(tmp_path / row.id) == list(range(1, steps + 1)), row.id


def readme_slurm_recipe() -> str:
    """The SLURM block of docs/sweeps.md, as written."""
    text = (TESTS.parent / "docs" / "sweeps.md").read_text()
    return re.search(r"```python\n(# run_on_slurm\.py.*?)```", text, re.S)[1]


def test_the_docs_slurm_recipe_runs_as_written_on_dask_jobqueue_s_local_cluster(tmp_path):
    from test_orchestrator_run import ROOT, assert_all_done_once, tiny_sweep

    recipe = readme_slurm_recipe()
    # What differs: the cluster class and its site's arguments, the sweep and the results folder.
    local = {
        "from dask_jobqueue import SLURMCluster": "from dask_jobqueue.local import LocalCluster as SLURMCluster",
        "maximum_jobs=8": "maximum_jobs=2",
        '"sweeps/thesis-incremental.toml"': repr(str(tiny_sweep(tmp_path, [0, 1]))),
        '"/scratch/runs"': repr(str(tmp_path / "runs")),
    }
    for site, here in local.items():
        assert recipe.count(site) == 1, site
        recipe = recipe.replace(site, here)
    recipe, n = re.subn(r"SLURMCluster\(\n.*?\n\)", 'SLURMCluster(cores=1, processes=1, memory="2GB", interface="lo")',
                        recipe, flags=re.S)
    assert n == 1
    done = subprocess.run([sys.executable, "-c", recipe], cwd=ROOT, capture_output=True, text=True, timeout=300,
                          env=dict(os.environ, OMP_NUM_THREADS="1", MKL_NUM_THREADS="1"))
    assert done.returncode == 0, done.stderr[-3000:]
    assert "2 of 2 jobs done" in done.stdout
    assert_all_done_once(tmp_path / "runs", attempts=1)
