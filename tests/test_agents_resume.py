"""Bit-for-bit resume: a job killed with SIGKILL and run again ends exactly as an uninterrupted one."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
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


# The job's own CLI, in a process that stops itself (SIGSTOP) at argv[1]: once the rollout
# that reaches that step is collected, before its update, or with "build", once the job's
# learners are built (before its first step). The test then signals it from outside. The
# job is signalled at a count of steps, not after a delay, so the test is the same on a fast
# machine and a loaded one (with a delay, a fast job could end before its signal came).
PAUSING_TRAIN = """
import os, runpy, signal, sys
from slimebot.agents import job
where = sys.argv.pop(1)
def pause():
    os.kill(os.getpid(), signal.SIGSTOP)
if where == "build":
    make_learners = job.make_learners
    def make_learners_then_pause(config, obs_dim):
        learners = make_learners(config, obs_dim)
        pause()
        return learners
    job.make_learners = make_learners_then_pause
else:
    pause_at, collect = int(where), job.collect_rollout
    def collect_then_pause(games, learners, opponent, n_steps, action_space_name, steps_before):
        rollout = collect(games, learners, opponent, n_steps, action_space_name, steps_before)
        if steps_before < pause_at <= steps_before + rollout.steps:
            pause()
        return rollout
    job.collect_rollout = collect_then_pause
runpy.run_module("slimebot.orchestrator.cli", run_name="__main__")
"""


def signal_at_step(job_file: Path, out: Path, step: int | str, sig: signal.Signals) -> int:
    """Start (or resume) the job, stop it once it has collected the rollout reaching ``step``
    (mid-iteration: the rollout is in memory, its update not done) or, with ``"build"``, while
    it is built; send ``sig`` and let it go on. Returns the exit code (negative: the signal
    that ended it)."""
    command = [sys.executable, "-c", PAUSING_TRAIN, str(step), *train_command(job_file, out)[3:]]
    proc = subprocess.Popen(command)
    _, status = os.waitpid(proc.pid, os.WUNTRACED)  # returns when the job stops itself (or ends)
    if not os.WIFSTOPPED(status):
        proc.returncode = os.waitstatus_to_exitcode(status)
        where = f"step {step:,}" if isinstance(step, int) else step
        pytest.fail(f"the job ended (exit {proc.returncode}) before it was stopped at {where} (its stderr is above)")
    proc.send_signal(sig)
    proc.send_signal(signal.SIGCONT)
    return proc.wait(timeout=120)


def newest_checkpoint_step(out: Path) -> int:
    return int(list_checkpoints(out / "checkpoints")[-1].stem.removeprefix("ckpt-"))


@pytest.mark.parametrize("job", [JOB_1V1, JOB_2V2], ids=["1v1", "2v2"])
def test_sigkill_then_resume_equals_uninterrupted(tmp_path, job):
    config = JobConfig.from_dict(job)
    names = ["learner"] if config.mode == "1v1" else ["teammate-1", "teammate-2"]
    job_file = tmp_path / "job.toml"
    job_file.write_text(tomli_w.dumps(job))

    # The uninterrupted run goes on beside the interrupted one (the jobs run one torch
    # thread each, and their bits do not depend on the timing).
    straight = tmp_path / "straight"
    straight_run = subprocess.Popen(train_command(job_file, straight))
    rollout, every = config.steps_per_rollout, config.checkpoint_every
    assert every % rollout == 0 and 3 * every + rollout < config.total_steps  # the stages below fit
    try:
        killed = tmp_path / "killed"
        # SIGKILL a rollout past the first checkpoint: that rollout and its update are lost
        assert signal_at_step(job_file, killed, every + rollout, signal.SIGKILL) == -signal.SIGKILL
        assert newest_checkpoint_step(killed) == every
        # SIGTERM: the job updates, checkpoints there (off the checkpoint_every grid), exits 143
        assert signal_at_step(job_file, killed, 2 * every + rollout, signal.SIGTERM) == 143
        assert newest_checkpoint_step(killed) == 2 * every + rollout
        # SIGKILL again: the job resumed from that checkpoint and wrote the next one on the grid
        assert signal_at_step(job_file, killed, 3 * every + rollout, signal.SIGKILL) == -signal.SIGKILL
        assert newest_checkpoint_step(killed) == 3 * every
        subprocess.run(train_command(job_file, killed), check=True)
        assert straight_run.wait(timeout=120) == 0
    finally:
        straight_run.kill()  # only still running if the test failed before its wait
        straight_run.wait()

    assert_same_run(straight, killed, names)
    assert payloads(straight)["/selfplay/champion"], "the run should have made champions"


def test_a_stop_asked_for_while_the_job_is_built_stops_it_after_its_first_rollout(tmp_path):
    """Building a job (its learners and their optimizers) takes seconds; a SIGTERM then is
    the job's to obey: it checkpoints after its first rollout and exits 143."""
    config = JobConfig.from_dict(JOB_1V1)
    job_file = tmp_path / "job.toml"
    job_file.write_text(tomli_w.dumps(JOB_1V1))
    assert signal_at_step(job_file, tmp_path / "out", "build", signal.SIGTERM) == 143
    assert newest_checkpoint_step(tmp_path / "out") == config.steps_per_rollout
