"""2v2: two independent PPO teammates filled in lockstep, the smoke job, turn-based freezing."""

from __future__ import annotations

from collections import Counter

import numpy as np
import torch
from stable_baselines3 import PPO

from slimebot.agents.config import JobConfig
from slimebot.agents.job import TrainingJob
from slimebot.agents.rollout import collect_rollout, compiled as rollout_is_compiled
from slimebot.envs.actions import DISCRETE_TO_BUTTONS
from slimebot.envs.core import uniform
from slimebot.runlog.format import AFTER_TRAINING, TOPIC_FIELDS, read_log_dir
from test_agents_job import PEAK_MEMORY_LIMIT_KB


def test_smoke_2v2_end_to_end(smoke_jobs):
    out, proc, peak_kb = smoke_jobs["2v2"]   # slimebot train sweeps/jobs/smoke-2v2.toml --quiet, measured
    assert proc.returncode == 0, proc.stderr
    assert 0 < peak_kb < PEAK_MEMORY_LIMIT_KB
    records = list(read_log_dir(out / "log"))
    assert set(Counter(r.topic for r in records)) == set(TOPIC_FIELDS) - set(AFTER_TRAINING)
    by = lambda t: [r.payload for r in records if r.topic == t]
    episodes = by("/train/episode")
    assert episodes and all(len(e[k]) == 2 for e in episodes for k in ("reward", "contacts", "region_steps"))
    assert any(e["region_steps"] != [0.0, 0.0] for e in episodes)  # the region counter runs in 2v2
    assert any(e["reward"][0] != e["reward"][1] for e in episodes)  # shaped: each teammate its own reward
    assert len(by("/curriculum/increment")) >= 1 and len(by("/selfplay/champion")) >= 1
    updates = by("/ppo/update")
    assert Counter(u["agent"] for u in updates) == {"teammate-1": 3, "teammate-2": 3}
    assert all(e["n_episodes"] == 6 for e in by("/eval"))
    for g in range(1, len(by("/selfplay/champion")) + 1):
        assert sorted(p.name for p in (out / "champions" / f"gen-{g:04d}").iterdir()) == ["teammate-1.zip", "teammate-2.zip"]
    a = PPO.load(out / "final" / "teammate-1.zip", device="cpu").policy.state_dict()
    b = PPO.load(out / "final" / "teammate-2.zip", device="cpu").policy.state_dict()
    assert a.keys() == b.keys() and not all(torch.equal(a[k], b[k]) for k in a)  # two networks, not one


def _buffers_job(tmp_path):
    config = JobConfig.from_dict({
        "name": "buffers", "mode": "2v2", "env": {"n_games": 4, "reward": "shaped", "region_axis": "x"},
        "ppo": {"preset": "parallel", "n_steps": 64, "batch_size": 64}})
    return config, TrainingJob(config, tmp_path, "buffers")


def _check_teammates_buffers(job, observed, rewards):
    for learner in job.learners:
        buffer = learner.ppo.rollout_buffer
        assert buffer.full and buffer.observations.shape == (64, 4, 30)
        np.testing.assert_array_equal(buffer.observations, observed[:, :, learner.seat])
        np.testing.assert_array_equal(buffer.rewards, rewards[:, :, learner.seat])
    one, two = (l.ppo.rollout_buffer for l in job.learners)
    assert not np.array_equal(one.observations, two.observations)
    assert not np.array_equal(one.rewards, two.rewards)  # region bonus and penalty differ per teammate
    assert np.abs(one.rewards).max() > 0


def test_each_teammate_buffer_holds_its_own_observations_and_shaped_rewards_torch_path(tmp_path):
    config, job = _buffers_job(tmp_path)
    for learner in job.learners:
        learner.networks = None  # the torch path: the Python loop over core.step
    core = job.games.core
    seen = []  # (observation before the step, reward of the step), from the real core

    real_step = core.step

    def recording_step(buttons):
        before = job.games.obs.copy()
        obs, reward, done, ended = real_step(buttons)
        assert not (len(ended) and (ended.length >= core.config.max_steps).any())  # no time-limit bootstrap here
        seen.append((before, reward.copy()))
        return obs, reward, done, ended

    core.step = recording_step
    collect_rollout(job.games, job.learners, job.opponent, 64, config.env.action_space, 0)
    _check_teammates_buffers(job, np.stack([o for o, _ in seen]), np.stack([r for _, r in seen]))


def test_the_compiled_rollout_plays_what_its_buffers_say(tmp_path):
    """The compiled rollout, replayed step by step on a copy of the core through ``core.step``:
    the teammates' stored actions and the random opponent's draws (its stream, in the kernel's
    order: seat, game, button) give the stored observations and rewards."""
    config, job = _buffers_job(tmp_path)
    assert rollout_is_compiled(job.learners, job.opponent)
    core = job.games.core
    state, obs = core.get_state(), job.games.obs.copy()
    key, draw = (int(v) for v in job.opponent.stream)
    collect_rollout(job.games, job.learners, job.opponent, 64, config.env.action_space, 0)

    core.set_state(state)
    observed, rewards = [], []
    buttons = np.empty((4, 4, 5), dtype=np.int8)
    for t in range(64):
        observed.append(obs)
        for learner in job.learners:
            actions = learner.ppo.rollout_buffer.actions[t, :, 0].astype(np.int64)
            buttons[:, learner.seat] = DISCRETE_TO_BUTTONS[actions]
        for seat in (2, 3):
            for g in range(4):
                for b in range(5):
                    buttons[g, seat, b] = uniform(np.uint64(key), np.uint64(draw)) < 0.5
                    draw += 1
        obs, reward, _, _ = core.step(buttons)
        rewards.append(reward)
    _check_teammates_buffers(job, np.stack(observed), np.stack(rewards))


def test_turn_based_freezes_the_other_teammate(tmp_path):
    config = JobConfig.from_dict({
        "name": "turns", "mode": "2v2", "seed": 2, "total_steps": 3 * 512, "checkpoint_every": 100_000,
        "env": {"n_games": 4}, "curriculum": {"eval_every": 100_000},
        "ppo": {"preset": "parallel", "n_steps": 128, "batch_size": 128},
        "turn_based": {"enabled": True, "swap_every": 2}})
    job = TrainingJob(config, tmp_path, "turns")
    job.start()
    snapshot = lambda: [{k: v.clone() for k, v in l.policy.state_dict().items()} for l in job.learners]
    changed = []
    for _ in range(3):  # rollouts 0, 1: teammate-1 trains; rollout 2: teammate-2
        before = snapshot()
        job.rollout_and_update()
        after = snapshot()
        changed.append([not all(torch.equal(b[k], a[k]) for k in b) for b, a in zip(before, after)])
    assert changed == [[True, False], [True, False], [False, True]]
    job.log.abandon()


def test_bad_2v2_inputs():
    import pytest

    with pytest.raises(ValueError, match=r"key 'env.region_axis' = 'y' is not allowed"):
        JobConfig.from_dict({"name": "x", "mode": "2v2", "env": {"region_axis": "y"}})
    with pytest.raises(ValueError, match=r"key 'turn_based.swap_every' = 0 is out of range"):
        JobConfig.from_dict({"name": "x", "mode": "2v2", "turn_based": {"enabled": True, "swap_every": 0}})
    with pytest.raises(ValueError, match=r"key 'env.shaping.collision_penalty' must be a number"):
        JobConfig.from_dict({"name": "x", "mode": "2v2", "env": {"reward": "shaped", "shaping": {"collision_penalty": "big"}}})
