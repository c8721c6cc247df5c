"""``slimebot bench sweep``'s cluster modes, run small, and the projection's arithmetic.

``--launcher``: tiny jobs run by the real LocalBackend, worker processes contending for one
queue file; ``--dask``: tiny jobs through the DaskBackend on a real ``distributed.LocalCluster``
on 127.0.0.1. Each job must end done on its first claim, and every figure be positive and
finite. Nothing here checks a speed: the figures are the bench's to print."""

from __future__ import annotations

import json
import math

import pytest

from slimebot.orchestrator import bench, cluster, measurements
from slimebot.orchestrator import queue as queue_module
from slimebot.orchestrator.cli import main as slimebot
from slimebot.orchestrator.queue import QUEUE_FILENAME, JobQueue, new_owner_id
from slimebot.orchestrator.worker import run_claimed_job
from slimebot.results.projection import SWEEPS_DIR, ProgramJob, program_files, shipped_program

HOUR = 3600.0
# Rates that never limit: the compute bound is the one left.
UNLIMITED = cluster.ClusterRates(launcher_jobs_per_s=1e9, launcher_transactions_per_s=1e9, task_overhead_s=0.0,
                               fs_checkpoints_per_s=1e9)


def assert_positive_and_finite(figures: dict) -> None:
    for key, value in figures.items():
        assert isinstance(value, (int, float)) and math.isfinite(value) and value > 0, (key, value)


# ---- the tiny job ----------------------------------------------------------------------------


def test_a_tiny_job_is_the_transactions_the_bench_counts_for_it(tmp_path, monkeypatch):
    """What the launcher figures multiply by: claim, renewal, progress, final progress, completion."""
    db = tmp_path / QUEUE_FILENAME
    measurements.add_tiny_jobs(db, 1, measurements.TINY_RENEWALS, lease_s=60.0)
    monkeypatch.setattr(measurements, "_tiny_job_queues", {})
    began = []
    enter = queue_module._Transaction.__enter__

    def counting_enter(self):
        if not self._db.in_transaction:  # an outer BEGIN IMMEDIATE, on any connection
            began.append(self)
        return enter(self)

    monkeypatch.setattr(queue_module._Transaction, "__enter__", counting_enter)
    owner = new_owner_id("test")
    with JobQueue(db) as queue:
        job = queue.claim(owner, 60.0, 3)
        assert run_claimed_job(queue, job, tmp_path, owner, 60.0, 3, measurements.tiny_job) == "done"
        row = queue.job(job.id)
    for tiny_queue in measurements._tiny_job_queues.values():
        tiny_queue.close()
    assert len(began) == measurements.TRANSACTIONS_PER_TINY_JOB == 5
    assert (row.state, row.attempts, row.steps_done) == ("done", 1, 1)
    assert row.heartbeat > row.started  # the job's renewal reached the queue


def test_a_sustained_rate_leaves_out_the_start_and_the_end():
    # a slow start (workers starting) and a slow end around 80 jobs at 100 a second
    times = [0.0, 5.0] + [10.0 + i / 100 for i in range(80)] + [20.0, 30.0]
    first, last = round(0.1 * 83), round(0.9 * 83)
    assert measurements.sustained_rate(times) == pytest.approx((last - first) / (times[last] - times[first]))
    assert measurements.sustained_rate(times) == pytest.approx(100.0, rel=0.01)
    with pytest.raises(ValueError, match="too few"):
        measurements.sustained_rate([1.0, 1.0])


# ---- --launcher and --dask, for real, small ------------------------------------------------


def test_the_launcher_mode_runs_each_tiny_job_once_on_worker_processes_sharing_one_queue(tmp_path):
    figures = measurements.measure_launcher(jobs=30, workers=3, folder=tmp_path)
    rows = measurements.done_once(tmp_path / "launcher-3" / QUEUE_FILENAME)  # raises unless done on the first claim
    assert len(rows) == 30 and all(row.steps_done == 1 for row in rows)
    assert (figures["workers"], figures["jobs"]) == (3, 30)
    assert_positive_and_finite(figures)
    assert figures["sustained_transactions_per_s"] == pytest.approx(
        measurements.TRANSACTIONS_PER_TINY_JOB * figures["sustained_jobs_per_s"])


def test_the_dask_mode_runs_each_tiny_job_once_on_a_local_cluster(tmp_path):
    figures = measurements.measure_dask_overhead(jobs=12, workers=2, folder=tmp_path)
    rows = measurements.done_once(tmp_path / "dask" / QUEUE_FILENAME)
    assert len(rows) == 12 and all(row.steps_done == 1 for row in rows)  # the progress came back through Dask
    assert_positive_and_finite(figures)
    assert figures["wall_per_task_s"] == pytest.approx(figures["wall_s"] / 12)
    assert figures["worker_s_per_task"] == pytest.approx(2 * figures["wall_s"] / 12)


# ---- the projection ------------------------------------------------------------------------


def test_with_more_cores_than_jobs_the_longest_job_bounds_the_wall_time():
    durations = [10 * HOUR, 1 * HOUR, 1 * HOUR]
    row = cluster.wall_time(durations, checkpoints=3, cores=16, rates=UNLIMITED)
    assert (row["limit"], row["cores_used"]) == ("longest job", 3)
    assert row["wall_s"] == pytest.approx(10 * HOUR)
    assert row["bounds_s"]["cores"] == pytest.approx(12 * HOUR / 16)


def test_with_more_jobs_than_cores_the_core_time_bounds_the_wall_time():
    row = cluster.wall_time([HOUR] * 64, checkpoints=64, cores=16, rates=UNLIMITED)
    assert (row["limit"], row["wall_s"]) == ("cores", pytest.approx(4 * HOUR))
    # jobs that do not divide into the cores run in waves: the packing, above the core-time bound
    row = cluster.wall_time([HOUR] * 17, checkpoints=17, cores=16, rates=UNLIMITED)
    assert (row["limit"], row["wall_s"]) == ("cores", pytest.approx(2 * HOUR))
    assert row["bounds_s"]["cores"] == pytest.approx(17 * HOUR / 16)


def test_a_slow_launcher_bounds_the_wall_time():
    rates = cluster.ClusterRates(launcher_jobs_per_s=0.01, launcher_transactions_per_s=10.0, task_overhead_s=0.0,
                               fs_checkpoints_per_s=1e9, queue_writes_per_job_s=1.0)
    durations = [60.0] * 100
    row = cluster.wall_time(durations, checkpoints=100, cores=100, rates=rates)
    # 100 jobs at 0.01 a second, and 6,000 job-seconds of one write a second at 10 a second
    assert row["limit"] == "launcher"
    assert row["wall_s"] == pytest.approx(100 / 0.01 + 6000 * 1.0 / 10.0)


def test_a_slow_filesystem_bounds_the_wall_time():
    rates = cluster.ClusterRates(launcher_jobs_per_s=1e9, launcher_transactions_per_s=1e9, task_overhead_s=0.0,
                               fs_checkpoints_per_s=0.1)
    row = cluster.wall_time([60.0] * 10, checkpoints=1000, cores=10, rates=rates)
    assert (row["limit"], row["wall_s"]) == ("filesystem", pytest.approx(10_000.0))


def test_the_programs_are_the_sweep_files_jobs():
    thesis = cluster.program_jobs(program_files("thesis"))
    # the same program results/budget.py projects from a sweep's logs, and bench train from its rates
    assert thesis == shipped_program("thesis") and len(thesis) == 129
    assert {(job.mode, job.preset) for job in thesis} == {("1v1", "thesis"), ("2v2", "thesis")}
    incremental = [job for job in thesis if job.steps == 20_000_000]
    assert all(job.checkpoints == 20_000_000 // 500_000 + 1 for job in incremental)
    repro = cluster.program_jobs(program_files("repro"))
    assert len(repro) == 54 and {job.preset for job in repro} == {"fast"}


def test_a_program_takes_each_job_at_its_mode_and_preset_s_rate_plus_the_task_overhead():
    jobs = [ProgramJob("incremental", "1v1", "fast", 3_600_000, 5), ProgramJob("team-3d", "2v2", "fast", 7_200_000, 8)]
    rates = cluster.ClusterRates(1e9, 1e9, task_overhead_s=36.0, fs_checkpoints_per_s=1e9)
    program = cluster.project_program(jobs, {("1v1", "fast"): 1000.0, ("2v2", "fast"): 1000.0}, rates, cores=(1, 2))
    assert program["core_hours"] == pytest.approx(1.01 + 2.01)
    assert program["checkpoints"] == 13
    assert program["longest_job"] == {"mode": "2v2", "preset": "fast", "steps": 7_200_000, "hours": pytest.approx(2.01)}
    assert [row["wall_s"] / HOUR for row in program["cores"]] == [pytest.approx(3.02), pytest.approx(2.01)]
    with pytest.raises(ValueError, match="2v2 fast"):
        cluster.project_program(jobs, {("1v1", "fast"): 1000.0}, rates)


def test_the_rates_come_from_bench_train_s_figures_and_the_command_line():
    figures = {"1v1": {"fast": {"steps_per_s_with_eval": 40_000.0, "steps_per_s": 50_000.0}},
               "2v2": {"fast": {"steps_per_s_with_eval": 20_000.0}}, "trained": {"steps_per_s_with_eval": 1.0}}
    assert cluster.train_rates(figures) == {("1v1", "fast"): 40_000.0, ("2v2", "fast"): 20_000.0}
    older = {"fast": figures["1v1"]["fast"], "2v2": figures["2v2"]}  # a file saved before 0.3.0
    assert cluster.train_rates(older) == cluster.train_rates(figures)
    assert bench.parse_rate("2v2:thesis=1500") == (("2v2", "thesis"), 1500.0)
    assert bench.parse_rate("fast=4.4e4") == (("1v1", "fast"), 44_000.0)
    for wrong in ("fast", "3v3:fast=1", "fast=-1", "=5"):
        with pytest.raises(Exception):
            bench.parse_rate(wrong)


def test_the_projection_runs_from_saved_figures_and_says_what_is_missing(tmp_path, capsys):
    train = tmp_path / "train.json"
    train.write_text(json.dumps({"1v1": {"thesis": {"steps_per_s_with_eval": 3000.0}},
                                 "2v2": {"thesis": {"steps_per_s_with_eval": 1500.0}}}))
    sweep = tmp_path / "sweep.json"
    sweep.write_text(json.dumps({
        "launcher": {"runs": [{"sustained_jobs_per_s": 400.0, "sustained_transactions_per_s": 2000.0},
                              {"sustained_jobs_per_s": 300.0, "sustained_transactions_per_s": 1500.0}]},
        "dask": {"worker_s_per_task": 1.0}}))
    command = ["bench", "sweep", "--project", "--train-figures", str(train), "--sweep-figures", str(sweep)]
    assert slimebot([*command, "--program", f"thesis={SWEEPS_DIR / 'thesis-team-3d.toml'}", "--json"]) == 0
    figures = json.loads(capsys.readouterr().out)
    rates = figures["projection"]["rates"]
    assert (rates["launcher_jobs_per_s"], rates["launcher_transactions_per_s"]) == (300.0, 1500.0)  # the slowest run
    team_3d = figures["projection"]["programs"]["thesis"]
    assert [row["cores"] for row in team_3d["cores"]] == [16, 128, 1024]
    assert all(row["limit"] == "longest job" for row in team_3d["cores"])  # 2 jobs
    assert team_3d["longest_job"]["hours"] == pytest.approx((200e6 / 1500 + 1) / HOUR)

    assert slimebot([*command, "--cores", "2"]) == 2  # the repro program's fast preset has no rate
    assert "1v1 fast, 2v2 fast" in capsys.readouterr().err
    assert slimebot([*command, "--cores", "2", "--rate", "fast=40000", "--rate", "2v2:fast=20000"]) == 0
    text = capsys.readouterr().out
    assert "**thesis**: 129 jobs" in text and "**repro**: 54 jobs" in text
    assert text.count("| 2 (2) | ") == 2

    assert slimebot(["bench", "sweep", "--project", "--sweep-figures", str(sweep)]) == 2
    assert "--train-figures" in capsys.readouterr().err
    assert slimebot(["bench", "sweep", "--project", "--rate", "thesis=3000"]) == 2  # before measuring anything
    assert "--launcher" in capsys.readouterr().err
