"""Sweeps that grow: a raised total_steps continues the existing jobs in their folders (bit
for bit the job run to the longer budget from the start), a folder whose ids were made when
they hashed total_steps keeps them, a lower budget than a job ran is refused, ``sweep
remove`` takes a job out (kept aside) and the figures never split by horizon. Real trainer,
real worker processes, tiny budgets."""

from __future__ import annotations

import io
import zipfile
from pathlib import Path

import torch

from slimebot.orchestrator.queue import JobQueue
from slimebot.results.experiments import facet_keys, grid_keys
from slimebot.results.loaders import load_sweep
from slimebot.runlog.format import read_log_dir
from test_orchestrator_run import ROOT, run_sweep, slimebot, start_sweep, status, tiny_sweep

import subprocess


def policy_tensors(job_dir: Path) -> dict[str, torch.Tensor]:
    with zipfile.ZipFile(job_dir / "final" / "learner.zip") as archive:
        return torch.load(io.BytesIO(archive.read("policy.pth")), map_location="cpu")


def logged(job_dir: Path) -> list[tuple[str, dict]]:
    """Every episode and update payload, wall-clock fields left out."""
    out = []
    for record in read_log_dir(job_dir / "log"):
        if record.topic in ("/train/episode", "/ppo/update", "/eval"):
            out.append((record.topic, {k: v for k, v in record.payload.items() if k != "wall"}))
    return out


def test_a_raised_total_steps_continues_each_job_bit_for_bit(tmp_path):
    grown, fresh = tmp_path / "grown", tmp_path / "fresh"
    longer = tiny_sweep(tmp_path, [0], total_steps=8_192, name="longer.toml")
    # The job run to the longer budget from the start, on the second core meanwhile
    from_the_start = start_sweep(longer, fresh, "--quiet", "--workers", "1")
    try:
        assert run_sweep(tiny_sweep(tmp_path, [0], total_steps=4_096), grown, "--workers", "1").returncode == 0
        (job_id,) = status(grown)
        continued = run_sweep(longer, grown, "--workers", "1")  # no --allow-changes: the same job, further
        assert continued.returncode == 0, continued.stderr
        assert "1 continued to a raised total_steps" in continued.stdout
        jobs = status(grown)
        assert list(jobs) == [job_id] and jobs[job_id]["state"] == "done" and jobs[job_id]["steps_done"] == 8_192
        _, err = from_the_start.communicate(timeout=240)
        assert from_the_start.returncode == 0, err
    finally:
        from_the_start.kill()  # only still running if the test failed before it ended
        from_the_start.wait()
    a, b = policy_tensors(grown / "tiny" / job_id), policy_tensors(fresh / "tiny" / job_id)
    assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)
    assert logged(grown / "tiny" / job_id) == logged(fresh / "tiny" / job_id)

    shorter = run_sweep(tiny_sweep(tmp_path, [0], total_steps=2_048, name="shorter.toml"), grown, "--workers", "1")
    assert shorter.returncode == 2 and "has run 8,192 steps" in shorter.stderr
    assert len(shorter.stderr.strip().splitlines()) == 1


def test_a_folder_whose_ids_hashed_total_steps_keeps_its_ids(tmp_path):
    from slimebot.orchestrator.sweep import read_sweep_file

    sweep = read_sweep_file(tiny_sweep(tmp_path, [0], total_steps=4_096))
    old_id = "seed0-0123abcd"  # as a version that hashed total_steps named it
    config = {**sweep.jobs[0].config, "name": old_id}
    (tmp_path / "runs" / "tiny").mkdir(parents=True)
    with JobQueue(tmp_path / "runs" / "tiny" / "queue.sqlite", create=True) as queue:
        queue.add_jobs([(old_id, config)])
        queue._db.execute("UPDATE jobs SET state = 'done', finished = 1")
    done = run_sweep(tiny_sweep(tmp_path, [0], total_steps=6_144, name="more.toml"), tmp_path / "runs", "--workers", "1")
    assert done.returncode == 0, done.stderr
    jobs = status(tmp_path / "runs")
    assert list(jobs) == [old_id] and jobs[old_id]["steps_done"] == 6_144


def test_remove_keeps_the_folder_aside_and_the_sweep_and_figures_forget_it(tmp_path):
    results = tmp_path / "runs"
    sweep = tiny_sweep(tmp_path, [0, 1], total_steps=2_048)
    assert run_sweep(sweep, results, "--workers", "2").returncode == 0
    first, second = status(results)
    removed = subprocess.run(slimebot("sweep", "remove", "--results", str(results), first),
                             capture_output=True, text=True, cwd=ROOT)
    assert removed.returncode == 0 and first in removed.stdout, removed.stderr
    assert (results / "tiny" / "removed" / first / "job.toml").is_file() and not (results / "tiny" / first).exists()
    assert list(status(results)) == [second]
    assert list(load_sweep(results / "tiny", workers=1).jobs["job_id"]) == [second]
    rerun = run_sweep(sweep, results, "--workers", "1")  # the file still lists it: skipped, not rerun
    assert rerun.returncode == 0 and "1 removed, skipped" in rerun.stdout, rerun.stderr
    assert list(status(results)) == [second]
    unknown = subprocess.run(slimebot("sweep", "remove", "--results", str(results), "nope"),
                             capture_output=True, text=True, cwd=ROOT)
    assert unknown.returncode == 2 and "unknown job id" in unknown.stderr


def test_figures_never_split_by_the_horizon_of_a_continued_job():
    configs = [{"seed": s, "curriculum.delta": d, "total_steps": t, "checkpoint_every": 8192, "name": f"j{s}{d}"}
               for s, d, t in [(0, 500.0, 8192), (1, 500.0, 4096), (0, 800.0, 4096), (1, 800.0, 4096)]]
    assert "total_steps" not in grid_keys(configs)
    assert facet_keys(configs, ["curriculum.delta"]) == []
