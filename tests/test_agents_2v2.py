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


def _threads_job(tmp_path, threads, **ppo):
    config = JobConfig.from_dict({
        "name": "threads", "mode": "2v2", "seed": 4, "total_steps": 3 * 256, "checkpoint_every": 100_000,
        "env": {"n_games": 2, "reward": "shaped"}, "curriculum": {"eval_every": 100_000},
        "ppo": {"preset": "parallel", "n_steps": 128, "batch_size": 64, **ppo}})
    return TrainingJob(config, tmp_path / f"threads-{threads}", "threads", update_threads=threads)


def test_teammates_updated_in_two_threads_give_one_thread_s_bits(tmp_path):
    """With 2 update threads the teammates' compiled updates run at once; numpy's global draws
    are made first, in the teammates' order, so parameters, Adam's state, the logged values and
    the generator after are one thread's, bit for bit."""
    ends = []
    for threads in (1, 2):
        job = _threads_job(tmp_path, threads)
        assert job.update_threads == threads and (job.update_pool is not None) == (threads == 2)
        assert job.compute_paths()["update_threads"] == str(threads)
        job.start()
        updates, write = [], job.log.write
        job.log.write = lambda topic, payload: (updates.append(payload["values"]) if topic == "/ppo/update" else None,
                                                write(topic, payload))
        for _ in range(3):
            job.rollout_and_update()
        job.log.abandon()
        ends.append(([{k: v.clone() for k, v in l.policy.state_dict().items()} for l in job.learners],
                     [l.policy.optimizer.state_dict()["state"] for l in job.learners], updates,
                     np.random.get_state()[1].copy()))
        job.release_threads()
    (params1, adam1, logs1, rng1), (params2, adam2, logs2, rng2) = ends
    assert len(logs1) == 6 and logs1 == logs2
    np.testing.assert_array_equal(rng1, rng2)
    for one, two in zip(params1 + [s[i] for s in adam1 for i in s], params2 + [s[i] for s in adam2 for i in s]):
        assert one.keys() == two.keys() and all(torch.equal(one[k], two[k]) for k in one)


def test_the_update_threads_come_from_the_environment_and_fall_back_to_one(tmp_path, monkeypatch):
    import pytest

    from slimebot.orchestrator.sweep_cli import run_sweep
    from slimebot.runlog.errors import UserInputError

    monkeypatch.setenv("SLIMEBOT_UPDATE_THREADS", "2")
    assert _threads_job(tmp_path, None).update_threads == 2
    # target_kl rewinds numpy's generator after an early stop: such updates run one after another
    assert _threads_job(tmp_path, 2, target_kl=0.01).update_pool is None
    for bad in ("two", "0", "-1"):
        monkeypatch.setenv("SLIMEBOT_UPDATE_THREADS", bad)
        with pytest.raises(UserInputError, match=f"SLIMEBOT_UPDATE_THREADS='{bad}': the update threads must be"):
            _threads_job(tmp_path, None)
        with pytest.raises(UserInputError, match="SLIMEBOT_UPDATE_THREADS"):  # the launcher refuses before any job
            run_sweep(tmp_path / "no-such-sweep.toml", tmp_path / "results")


def test_phase_times_splits_a_team_job_s_wall_time_by_its_log(smoke_jobs):
    """tools/phase_times.py: a rollout once (each teammate's record repeats its time), each
    teammate's updates, the evaluations."""
    import importlib.util
    from pathlib import Path

    import pytest

    tool = Path(__file__).resolve().parent.parent / "tools" / "phase_times.py"
    spec = importlib.util.spec_from_file_location("phase_times", tool)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    out, proc, _ = smoke_jobs["2v2"]
    assert proc.returncode == 0, proc.stderr
    times = module.phase_times(out)
    assert set(times) == {"span", "rollouts", "update:teammate-1", "update:teammate-2", "evaluations"}
    updates = [r.payload for r in read_log_dir(out / "log", ["/ppo/update"])]
    assert times["rollouts"] == pytest.approx(sum(u["wall"]["collect_s"] for u in updates) / 2, rel=1e-12)
    assert times["update:teammate-1"] == pytest.approx(sum(u["wall"]["train_s"] for u in updates if u["agent"] == "teammate-1"), rel=1e-12)
    assert times["evaluations"] == pytest.approx(sum(r.payload["wall"]["seconds"] for r in read_log_dir(out / "log", ["/eval"])), rel=1e-12)
    assert times["span"] > 0 and times["rollouts"] > 0
