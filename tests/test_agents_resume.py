"""Bit-for-bit resume: a job killed with SIGKILL and run again ends exactly as an uninterrupted one."""

from __future__ import annotations

import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import tomli_w
import torch
from stable_baselines3 import PPO

from slimebot.agents.checkpoint import list_checkpoints
from slimebot.agents.config import JobConfig
from slimebot.runlog.format import read_log_dir

JOB_1V1 = {
    "name": "resume-1v1", "mode": "1v1", "seed": 3, "total_steps": 20_480, "checkpoint_every": 4_096,
    "env": {"n_games": 16},
    "curriculum": {"eta": 2.0, "delta": 50.0, "eval_every": 6_000, "eval_episodes": 6},
    "selfplay": {"champion_threshold": -9.0},
    "ppo": {"preset": "parallel", "n_steps": 128, "batch_size": 256},
}

# 2v2 with the shaped reward and turn-based training: two PPOs, the turn counter resumed too.
JOB_2V2 = {
    "name": "resume-2v2", "mode": "2v2", "seed": 5, "total_steps": 12_288, "checkpoint_every": 2_048,
    "env": {"n_games": 8, "reward": "shaped"},
    "curriculum": {"eta": 2.0, "delta": 50.0, "eval_every": 3_000, "eval_episodes": 4},
    "selfplay": {"champion_threshold": -9.0},
    "ppo": {"preset": "parallel", "n_steps": 128, "batch_size": 256},
    "turn_based": {"enabled": True, "swap_every": 3},
}


def payloads(out_dir: Path) -> dict[str, list[dict]]:
    """Every logged payload by topic, wall-clock fields dropped (``/job`` differs per segment)."""
    by_topic: dict[str, list[dict]] = {}
    for record in read_log_dir(out_dir / "log"):
        if record.topic == "/job":
            continue
        payload = {k: v for k, v in record.payload.items() if k != "wall"}
        by_topic.setdefault(record.topic, []).append(payload)
    return by_topic


def final_parameters(out_dir: Path, names: list[str]) -> dict[str, dict[str, torch.Tensor]]:
    return {name: PPO.load(out_dir / "final" / f"{name}.zip", device="cpu").policy.state_dict() for name in names}


def assert_same_run(a: Path, b: Path, names: list[str]) -> None:
    pa, pb = final_parameters(a, names), final_parameters(b, names)
    for name in names:
        for key in pa[name]:
            assert torch.equal(pa[name][key], pb[name][key]), f"{name}: parameter {key} differs"
    la, lb = payloads(a), payloads(b)
    assert la.keys() == lb.keys()
    for topic in la:
        assert la[topic] == lb[topic], f"{topic} payloads differ"


def train_command(job_file: Path, out: Path) -> list[str]:
    return [sys.executable, "-m", "slimebot.orchestrator.cli", "train", str(job_file), "--out", str(out), "--quiet"]


def kill_after_checkpoints(job_file: Path, out: Path, n_checkpoints: int, extra_delay_s: float,
                           sig: signal.Signals = signal.SIGKILL) -> int:
    """Start (or resume) the job; send ``sig`` once it has written ``n_checkpoints`` new
    checkpoints, plus a delay (so mid-rollout). Returns the exit code."""
    folder = out / "checkpoints"
    before = list_checkpoints(folder)[-1].name if folder.is_dir() and list_checkpoints(folder) else ""
    proc = subprocess.Popen(train_command(job_file, out), stderr=subprocess.PIPE)
    deadline = time.monotonic() + 120
    while len([p for p in list_checkpoints(folder) if p.name > before]) < n_checkpoints if folder.is_dir() else True:
        assert proc.poll() is None, f"job ended before it was killed: {proc.stderr.read().decode()}"
        assert time.monotonic() < deadline
        time.sleep(0.01)
    time.sleep(extra_delay_s)
    proc.send_signal(sig)
    return proc.wait(timeout=60)


@pytest.mark.parametrize("job", [JOB_1V1, JOB_2V2], ids=["1v1", "2v2"])
def test_sigkill_then_resume_equals_uninterrupted(tmp_path, job):
    config = JobConfig.from_dict(job)
    names = ["learner"] if config.mode == "1v1" else ["teammate-1", "teammate-2"]
    job_file = tmp_path / "job.toml"
    job_file.write_text(tomli_w.dumps(job))

    # The uninterrupted run goes on beside the interrupted one (the second core is free:
    # the jobs run one torch thread each, and their bits do not depend on the timing).
    straight = tmp_path / "straight"
    straight_run = subprocess.Popen(train_command(job_file, straight))
    try:
        killed = tmp_path / "killed"
        kill_after_checkpoints(job_file, killed, n_checkpoints=1, extra_delay_s=0.3)
        # SIGTERM: the job checkpoints at the end of its rollout and exits with 143
        newest = list_checkpoints(killed / "checkpoints")[-1].name
        assert kill_after_checkpoints(job_file, killed, n_checkpoints=1, extra_delay_s=0.1, sig=signal.SIGTERM) == 143
        assert list_checkpoints(killed / "checkpoints")[-1].name > newest
        kill_after_checkpoints(job_file, killed, n_checkpoints=1, extra_delay_s=0.0)
        subprocess.run(train_command(job_file, killed), check=True)
        assert straight_run.wait(timeout=120) == 0
    finally:
        straight_run.kill()  # only still running if the test failed before its wait
        straight_run.wait()

    assert_same_run(straight, killed, names)
    assert payloads(straight)["/selfplay/champion"], "the run should have made champions"
