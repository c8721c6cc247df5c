"""One job end to end: the smoke job, its logs and folders, corrupt checkpoints, wrong resumes."""

from __future__ import annotations

import shutil
import subprocess
import sys
from collections import Counter
from pathlib import Path

import pytest
import tomllib
import torch
from stable_baselines3 import PPO

from slimebot.agents.checkpoint import CorruptCheckpointError, list_checkpoints, load_checkpoint, save_checkpoint
from slimebot.agents.config import JobConfig
from slimebot.agents.job import run_job
from slimebot.runlog.format import AFTER_TRAINING, TOPIC_FIELDS, read_log_dir
from conftest import SMOKE_JOB_FILES

REPO = Path(__file__).resolve().parents[1]
PEAK_MEMORY_LIMIT_KB = 1024 * 1024  # a job's peak resident memory stays under 1 GB
SMOKE_1V1 = SMOKE_JOB_FILES["1v1"]


def small_job(**changes) -> JobConfig:
    d = {"name": "small", "seed": 1, "total_steps": 6_144, "checkpoint_every": 2_048,
         "env": {"n_games": 8}, "curriculum": {"delta": 50.0, "eval_every": 2_048, "eval_episodes": 4},
         "selfplay": {"champion_threshold": -9.0}, "ppo": {"preset": "parallel", "n_steps": 128, "batch_size": 256}}
    return JobConfig.from_dict(d).with_overrides(changes)


def test_smoke_1v1_end_to_end(smoke_jobs, tmp_path):
    trained, proc, peak_kb = smoke_jobs["1v1"]   # slimebot train sweeps/jobs/smoke-1v1.toml, measured
    assert proc.returncode == 0, proc.stderr
    assert 0 < peak_kb < PEAK_MEMORY_LIMIT_KB
    out = tmp_path / "smoke"
    shutil.copytree(trained, out)   # the resume below runs on a copy: the replay tests read the trained folder
    assert "steps 24,576/24,576 (100.0%)" in proc.stderr  # the progress line
    records = list(read_log_dir(out / "log"))
    topics = Counter(r.topic for r in records)
    written = set(TOPIC_FIELDS) - set(AFTER_TRAINING)   # /eval/recall comes later, from slimebot eval
    assert set(topics) == written, f"missing topics: {written - set(topics)}"
    by = lambda t: [r.payload for r in records if r.topic == t]

    increments = by("/curriculum/increment")
    assert len(increments) >= 1
    assert all(i["new_depth"] == i["old_depth"] + 4.0 for i in increments)  # eta = 4
    champions = by("/selfplay/champion")
    assert [c["generation"] for c in champions] == list(range(1, len(champions) + 1))
    assert sorted(p.name for p in (out / "champions").iterdir()) == [f"gen-{g:04d}" for g in range(1, len(champions) + 1)]
    PPO.load(out / "champions" / "gen-0001" / "learner.zip", device="cpu")

    episodes = by("/train/episode")
    assert [e["episode"] for e in episodes] == list(range(1, len(episodes) + 1))
    assert all(len(e["reward"]) == 1 and len(e["contacts"]) == 1 for e in episodes)
    assert max(e["step"] for e in episodes) <= 24_576
    evals = by("/eval")
    assert all(e["n_episodes"] == 8 and len(e["lengths"]) == 8 for e in evals)
    assert [e["step"] for e in evals] == [8_192, 16_384, 24_576]
    updates = by("/ppo/update")
    assert len(updates) == 6 and all(u["agent"] == "learner" for u in updates)
    assert {"train/approx_kl", "train/clip_fraction", "train/entropy_loss", "train/value_loss"} <= set(updates[0]["values"])
    assert "fps" in updates[0]["wall"]
    # a segment per checkpoint (8k, 16k, 24k steps), and the last one after the final evaluation
    assert [r.payload["segment"] for r in records if r.topic == "/job"] == [1, 2, 3, 4]

    model = PPO.load(out / "final" / "learner.zip", device="cpu")
    assert model.num_timesteps == 24_576
    resolved = tomllib.loads((out / "job.toml").read_text())
    assert JobConfig.from_dict(resolved) == JobConfig.load(SMOKE_1V1)

    again = subprocess.run([sys.executable, "-m", "slimebot.orchestrator.cli", "train", str(SMOKE_1V1), "--out", str(out), "--quiet"],
                           capture_output=True, text=True, timeout=60)
    assert again.returncode == 0 and "resumed from step 24,576" in again.stdout  # finished: nothing re-run
    assert list(read_log_dir(out / "log")) == records


def test_corrupt_checkpoint_falls_back_and_ends_the_same(tmp_path, capsys):
    config = small_job()
    a, b = tmp_path / "a" / "small", tmp_path / "b" / "small"   # one job id: b starts as a copy of a's folder
    run_job(config, a)
    shutil.copytree(a, b)   # what a second run would write: the job is deterministic (test_agents_resume)
    newest = list_checkpoints(b / "checkpoints")[-1]
    data = bytearray(newest.read_bytes())
    data[-100] ^= 0xFF
    newest.write_bytes(bytes(data))
    with pytest.raises(CorruptCheckpointError, match=f"checkpoint {newest} is corrupt: checksum mismatch"):
        load_checkpoint(newest)

    result = run_job(config, b)  # falls back to the previous checkpoint, then redoes the last rollouts
    err = capsys.readouterr().err
    assert f"checkpoint {newest} is corrupt" in err and "falling back" in err
    assert result.resumed_from_step == 4_096 and result.steps_done == 6_144
    pa = PPO.load(a / "final" / "learner.zip", device="cpu").policy.state_dict()
    pb = PPO.load(b / "final" / "learner.zip", device="cpu").policy.state_dict()
    assert all(torch.equal(pa[k], pb[k]) for k in pa)
    strip = lambda d: {k: v for k, v in d.items() if k != "wall"}
    assert [strip(r.payload) for r in read_log_dir(a / "log") if r.topic != "/job"] == \
        [strip(r.payload) for r in read_log_dir(b / "log") if r.topic != "/job"]


def test_every_checkpoint_corrupt_is_an_error_not_a_restart(tmp_path, capsys):
    out = tmp_path / "job"
    run_job(small_job(total_steps=2_048), out)
    (only,) = list_checkpoints(out / "checkpoints")
    only.write_bytes(only.read_bytes()[:-50])  # the only checkpoint, truncated
    advice = f"no checkpoint in .* verifies .*to start it over from step 0, move its folder {out} aside"
    with pytest.raises(CorruptCheckpointError, match=advice):
        run_job(small_job(total_steps=2_048), out)
    err = capsys.readouterr().err
    assert "no earlier checkpoint" in err and "falling back" not in err  # there is none to fall back on
    with pytest.raises(CorruptCheckpointError, match=advice):  # the same command again: the same, not step 0
        run_job(small_job(total_steps=2_048), out)
    assert list(read_log_dir(out / "log"))  # the finished work is still there


def test_checkpoint_write_is_atomic_and_verified(tmp_path):
    path = save_checkpoint(tmp_path, 5, {"x": torch.arange(3), "n": 7})
    assert load_checkpoint(path)["n"] == 7
    assert not list(tmp_path.glob(".*.tmp"))
    for step in range(6, 12):
        save_checkpoint(tmp_path, step, {"n": step})
    assert [load_checkpoint(p)["n"] for p in list_checkpoints(tmp_path)] == [9, 10, 11]  # the newest three kept
    path.with_name("ckpt-000000000011.pt").write_bytes(path.with_name("ckpt-000000000011.pt").read_bytes()[:-5])
    with pytest.raises(CorruptCheckpointError, match="ckpt-000000000011.pt is corrupt"):
        load_checkpoint(tmp_path / "ckpt-000000000011.pt")


def test_resume_with_another_config_is_refused(tmp_path):
    out = tmp_path / "job"
    run_job(small_job(total_steps=2_048), out)
    with pytest.raises(ValueError, match=r"holds a checkpoint .* of another job config \(differs in curriculum\.delta\)"):
        run_job(small_job(total_steps=2_048, **{"curriculum.delta": 900.0}), out)
    # a longer budget is a resumable change: the job goes on from where it stopped
    result = run_job(small_job(total_steps=4_096), out)
    assert result.resumed_from_step == 2_048 and result.steps_done == 4_096


def test_stop_asked_during_the_last_rollout_reaches_the_caller(tmp_path):
    """A SIGTERM that comes while the job's last rollout runs: the job still finishes (its
    work is done), and the caller's own handler then gets the signal, so a worker stops
    instead of claiming another job."""
    import os
    import signal

    received = []
    previous = signal.signal(signal.SIGTERM, lambda signum, frame: received.append(signum))
    config = small_job()

    def on_progress(progress):
        if progress["steps_done"] >= config.total_steps and not received:
            os.kill(os.getpid(), signal.SIGTERM)   # after the last rollout, before the job returns

    try:
        result = run_job(config, tmp_path / "job", on_progress=on_progress)
    finally:
        signal.signal(signal.SIGTERM, previous)
    assert result.steps_done >= config.total_steps and (tmp_path / "job" / "final" / "learner.zip").is_file()
    assert received == [signal.SIGTERM]


def test_a_job_ends_at_the_evaluation_that_answers_it_and_a_raised_budget_does_not_restart_it(tmp_path):
    # random play lasts about 430 steps: the first evaluation (at 8,192) already reaches 50
    config = JobConfig.from_dict({**tomllib.loads(SMOKE_1V1.read_text()), "stop_at_eval_length": 50.0})
    first = run_job(config, tmp_path / "job")
    assert first.steps_done == 8_192 and first.last_eval_length >= 50.0
    assert all(path.is_file() for path in first.final_models.values())
    again = run_job(config.with_overrides({"total_steps": 49_152}), tmp_path / "job")
    assert again.steps_done == 8_192
    evals = [r.payload for r in read_log_dir(tmp_path / "job" / "log") if r.topic == "/eval"]
    assert [e["step"] for e in evals] == [8_192]
    with pytest.raises(ValueError, match="stop_at_eval_length"):
        JobConfig.from_dict({**tomllib.loads(SMOKE_1V1.read_text()), "stop_at_eval_length": -1.0})
