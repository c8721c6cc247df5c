"""The adapters: SB3 VecEnv (with a real PPO), gymnasium SlimebotVolley-v0, PettingZoo 2v2."""

from __future__ import annotations

import sys

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from pettingzoo.test import parallel_api_test

import slimebot  # noqa: F401  (registers SlimebotVolley-v0)
from slimebot.envs.core import GameConfig, SlimeVolleyCore
from slimebot.envs.curriculum import DepthCurriculum
from slimebot.envs.pettingzoo_env import AGENTS, SlimebotVolley2v2
from slimebot.envs.vec_env import SlimeVolleyVecEnv

EPISODE_KEYS = {"seat", "length", "reward", "score", "contacts", "region_steps", "depth", "lives",
                "terminal_observation", "TimeLimit.truncated", "episode"}


class CountingOpponent:
    """Random buttons, recording the shape of every batch it is called with."""

    def __init__(self, seed: int = 0):
        self.rng = np.random.default_rng(seed)
        self.calls: list[tuple[int, ...]] = []

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        self.calls.append(obs.shape)
        return self.rng.integers(0, 2, size=(len(obs), 5))


# --- VecEnv ---------------------------------------------------------------------------
@pytest.mark.parametrize("mode, seats, obs_dim", [("1v1", 1, 18), ("2v2", 2, 30)])
def test_vec_env_calls_the_opponent_once_per_step_for_all_games(mode, seats, obs_dim):
    opponent = CountingOpponent()
    env = SlimeVolleyVecEnv(6, mode, action_space="multibinary", opponent=opponent)
    assert env.num_envs == 6 * seats and env.observation_space.shape == (obs_dim,)
    obs = env.reset()
    assert obs.shape == (6 * seats, obs_dim)
    for _ in range(10):
        env.step(np.ones((env.num_envs, 5), dtype=np.int8))
    assert opponent.calls == [(6 * seats, obs_dim)] * 10  # the opponent's seats of every game, at once


@pytest.mark.parametrize("mode", ["1v1", "2v2"])
def test_vec_env_episode_infos(mode):
    env = SlimeVolleyVecEnv(4, mode, action_space="discrete", init_depth=6.0, seed=1)
    rng = np.random.default_rng(0)
    env.reset()
    returns, lengths, ended = np.zeros(env.num_envs), np.zeros(env.num_envs, dtype=int), 0
    for _ in range(1500):
        obs, reward, done, infos = env.step(rng.integers(0, 18, size=env.num_envs))
        returns += reward
        lengths += 1
        for i in np.flatnonzero(done):
            info = infos[i]
            assert set(info) == EPISODE_KEYS
            players = env.core.n_players
            assert len(info["reward"]) == len(info["contacts"]) == len(info["region_steps"]) == players
            assert info["depth"] == 6.0 and info["length"] == lengths[i]
            assert info["episode"]["l"] == lengths[i] and info["episode"]["r"] == pytest.approx(returns[i])
            assert info["reward"][info["seat"]] == pytest.approx(returns[i])
            assert info["terminal_observation"].shape == (env.observation_space.shape[0],)
            assert not np.array_equal(info["terminal_observation"], obs[i])  # obs is the next episode's
            assert info["TimeLimit.truncated"] is False and min(info["lives"]) == 0
            returns[i], lengths[i] = 0.0, 0
            ended += 1
        assert all(not infos[i] for i in np.flatnonzero(~done))
    assert ended >= env.num_envs
    if mode == "2v2":  # two sub-envs per game, ending together
        assert (done[0::2] == done[1::2]).all()


def test_vec_env_time_limit_is_a_truncation():
    env = SlimeVolleyVecEnv(3, action_space="multibinary", max_steps=40)
    env.reset()
    for _ in range(40):
        _, _, done, infos = env.step(np.zeros((3, 5), dtype=np.int8))
    assert done.all() and all(info["TimeLimit.truncated"] for info in infos)


def test_vec_env_seeding_and_shared_depth():
    def run(env: SlimeVolleyVecEnv) -> np.ndarray:
        env.seed(5)
        first = env.reset()
        rng = np.random.default_rng(0)
        return np.concatenate([first] + [env.step(rng.integers(0, 2, size=(env.num_envs, 5)))[0] for _ in range(300)])

    a, b = (SlimeVolleyVecEnv(3, action_space="multibinary", init_depth=8.0, seed=s) for s in (0, 1))
    assert np.array_equal(run(a), run(b))  # seed() before reset() decides, as in SB3
    assert a.seed(5) == [5, 6, 7]

    env = SlimeVolleyVecEnv(2, "2v2", init_depth=2.0, eta=3.0)
    assert env.get_attr("depth") == [2.0] * 4
    assert env.env_method("increment") == [True] * 4
    assert env.depth == 5.0  # incremented once for the whole env, not once per index
    env.set_attr("opponent", CountingOpponent())
    env.reset()
    env.step(np.zeros(4, dtype=int))  # action 0: no button
    assert env.opponent.calls == [(4, 30)]


def test_vec_env_opponent_may_answer_in_discrete_actions():
    env = SlimeVolleyVecEnv(4, opponent=lambda obs: np.full(len(obs), 17))  # backward + left + jump
    env.reset()
    for _ in range(40):
        env.step(np.zeros(4, dtype=int))
    assert (env.core.pos[:, 1, 0] == -22.5).all()  # backed to the left wall


def test_vec_env_trains_with_ppo_and_a_self_play_opponent():
    import torch
    from stable_baselines3 import PPO

    torch.set_num_threads(1)
    env = SlimeVolleyVecEnv(4, "2v2", action_space="discrete", reward="shaped", max_steps=100, seed=0)
    model = PPO("MlpPolicy", env, n_steps=64, batch_size=128, n_epochs=1, seed=0, device="cpu")
    env.opponent = lambda obs: model.predict(obs, deterministic=False)[0]  # one batched pass per step
    model.learn(1024)  # two rollouts of 64 steps: every game passes its 100-step limit
    assert len(model.ep_info_buffer) > 0 and all(ep["l"] == 100 for ep in model.ep_info_buffer)


# --- gymnasium ------------------------------------------------------------------------
@pytest.mark.parametrize("kwargs", [{}, {"action_space": "discrete", "init_depth": 5.0, "training": False},
                                    {"incremental": False}])
def test_gym_env_passes_check_env(kwargs):
    env = gym.make("SlimebotVolley-v0", **kwargs)
    check_env(env.unwrapped)
    assert env.unwrapped.depth == (24.0 if kwargs.get("incremental") is False else kwargs.get("init_depth", 0.0))


def test_gym_env_terminated_by_lives_truncated_by_time():
    env = gym.make("SlimebotVolley-v0", init_depth=3.0, stuck=False, eta=2.0)
    obs, _ = env.reset(seed=3)
    terminated = truncated = False
    steps = 0
    while not (terminated or truncated):
        obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
        steps += 1
    assert terminated and not truncated and min(info["lives"]) == 0 and info["length"] == steps
    assert env.unwrapped.increment() and env.unwrapped.depth == 5.0

    short = gym.make("SlimebotVolley-v0", action_space="multibinary", max_steps=30)
    short.reset(seed=0)
    for _ in range(30):
        _, _, terminated, truncated, info = short.step(np.zeros(5, dtype=np.int8))
    assert truncated and not terminated and info["length"] == 30


def test_gym_env_seed_fixes_the_game_and_the_opponent():
    def run(seed: int) -> np.ndarray:
        env = gym.make("SlimebotVolley-v0", action_space="multibinary", init_depth=8.0)
        first, _ = env.reset(seed=seed)
        return np.stack([first] + [env.step(np.array([1, 0, 1, 0, 0]))[0] for _ in range(200)])

    assert np.array_equal(run(4), run(4))
    assert not np.array_equal(run(4), run(5))


def test_gym_env_with_a_policy_opponent():
    env = gym.make("SlimebotVolley-v0", action_space="multibinary",
                   opponent=lambda obs: np.array([[0, 1, 0, 0, 0]]))  # always backward
    env.reset(seed=0)
    for _ in range(60):
        env.step(np.zeros(5, dtype=np.int8))
    assert env.unwrapped.core.pos[0, 1, 0] == -22.5


# --- PettingZoo -----------------------------------------------------------------------
@pytest.mark.parametrize("kwargs", [{"init_depth": 6.0}, {"action_space": "discrete", "reward": "shaped", "regions": "z"}])
def test_pettingzoo_env_passes_parallel_api_test(kwargs):
    parallel_api_test(SlimebotVolley2v2(**kwargs), num_cycles=3000)


def test_pettingzoo_env_ends_for_all_agents_with_episode_infos():
    env = SlimebotVolley2v2(max_steps=25)
    obs, infos = env.reset(seed=0)
    assert list(obs) == list(AGENTS) and obs["right_1"].shape == (30,)
    for _ in range(25):
        obs, rewards, terminations, truncations, infos = env.step({a: env.action_space(a).sample() for a in env.agents})
    assert env.agents == [] and all(truncations.values()) and not any(terminations.values())
    assert [infos[a]["seat"] for a in AGENTS] == [0, 1, 2, 3] and infos["left_2"]["length"] == 25


def test_pettingzoo_env_renders_the_replays_picture_of_its_four_players(monkeypatch):
    from slimebot.envs.drawing import SEAT_COLOURS

    parallel_api_test(SlimebotVolley2v2(render_mode="rgb_array", max_steps=30), num_cycles=40)
    env = SlimebotVolley2v2(render_mode="rgb_array", max_steps=30, action_space="multibinary")
    env.reset(seed=0)
    first = env.render()
    assert first.dtype == np.uint8 and first.ndim == 3 and first.shape[2] == 3
    colours = {tuple(c) for c in first.reshape(-1, 3)}
    assert all(seat in colours for seat in SEAT_COLOURS["2v2"])  # four players, each in its seat's colour
    again = SlimebotVolley2v2(render_mode="rgb_array")
    again.reset(seed=0)
    np.testing.assert_array_equal(again.render(), first)  # a picture of the state, nothing else
    while env.agents:
        env.step({a: np.array([1, 0, 1, 0, 0], dtype=np.int8) for a in env.agents})
    last = env.render()  # the episode's last state, though the core has reset the game
    assert last.shape == first.shape and not np.array_equal(last, first)
    with pytest.warns(UserWarning, match="without a render_mode"):
        assert SlimebotVolley2v2().render() is None
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    if sys.platform.startswith("linux"):
        with pytest.raises(RuntimeError, match="needs a display.*rgb_array"):
            SlimebotVolley2v2(render_mode="human")
    with pytest.raises(ValueError, match=r"render_mode must be None or one of \['human', 'rgb_array'\]"):
        SlimebotVolley2v2(render_mode="ansi")


# --- bad input ------------------------------------------------------------------------
@pytest.mark.parametrize("make, words", [
    (lambda: GameConfig(mode="3v3"), ["mode", "1v1", "2v2"]),
    (lambda: GameConfig(reward="dense"), ["reward", "common", "shaped"]),
    (lambda: GameConfig(regions="y"), ["regions", "'x'", "'z'"]),
    (lambda: DepthCurriculum(init_depth=25.0), ["init_depth", "[0, 24]"]),
    (lambda: DepthCurriculum(init_depth=-1.0), ["init_depth", "[0, 24]"]),
    (lambda: DepthCurriculum(eta=0.0), ["eta", "(0, 24]"]),
    (lambda: DepthCurriculum(eta=30.0), ["eta", "(0, 24]"]),
    (lambda: SlimeVolleyVecEnv(2, action_space="box"), ["action_space", "multibinary", "discrete"]),
    (lambda: SlimeVolleyVecEnv(2, mode="3v3"), ["mode", "1v1", "2v2"]),
    (lambda: gym.make("SlimebotVolley-v0", init_depth=30), ["init_depth", "[0, 24]"]),
    (lambda: gym.make("SlimebotVolley-v0", eta=-1), ["eta", "(0, 24]"]),
    (lambda: gym.make("SlimebotVolley-v0", action_space="continuous"), ["action_space", "multibinary", "discrete"]),
    (lambda: SlimebotVolley2v2(reward="best"), ["reward", "common", "shaped"]),
])
def test_bad_settings_raise_value_errors_naming_the_parameter(make, words):
    with pytest.raises(ValueError) as err:
        make()
    for word in words:
        assert word in str(err.value)


def test_bad_actions_raise_value_errors_naming_the_allowed_values():
    core = SlimeVolleyCore(2)
    with pytest.raises(ValueError, match=r"buttons must have shape \(2, 2, 5\)"):
        core.step(np.zeros((2, 5)))
    with pytest.raises(ValueError, match="buttons must be 0 or 1"):
        core.step(np.full((2, 2, 5), 2))

    env = SlimeVolleyVecEnv(3, action_space="multibinary")
    env.reset()
    with pytest.raises(ValueError, match=r"actions must have shape \(3, 5\) for MultiBinary\(5\)"):
        env.step(np.zeros((3, 4)))
    with pytest.raises(ValueError, match="actions must be 0 or 1"):
        env.step(np.full((3, 5), 0.5))
    discrete = SlimeVolleyVecEnv(3, action_space="discrete")
    discrete.reset()
    with pytest.raises(ValueError, match=r"integers in \[0, 18\)"):
        discrete.step(np.array([0, 5, 18]))
    with pytest.raises(ValueError, match=r"shape \(3,\) for Discrete\(18\)"):
        discrete.step(np.zeros((3, 5), dtype=int))
    broken = SlimeVolleyVecEnv(3, opponent=lambda obs: np.zeros((len(obs), 3)))
    broken.reset()
    with pytest.raises(ValueError, match="opponent actions must have shape"):
        broken.step(np.zeros(3, dtype=int))

    gym_env = gym.make("SlimebotVolley-v0", action_space="discrete")
    gym_env.reset(seed=0)
    with pytest.raises(ValueError, match=r"action must be integers in \[0, 18\)"):
        gym_env.step(-1)
    pz = SlimebotVolley2v2(action_space="multibinary")
    pz.reset(seed=0)
    with pytest.raises(ValueError, match="missing"):
        pz.step({"right_1": np.zeros(5, dtype=np.int8)})
    with pytest.raises(ValueError, match="0 or 1"):
        pz.step({a: np.full(5, 3) for a in AGENTS})


def test_write_buttons_is_to_buttons_into_a_seat():
    from slimebot.envs.actions import N_DISCRETE, to_buttons, write_buttons

    actions = np.arange(N_DISCRETE)
    buttons = np.zeros((N_DISCRETE, 2, 5), dtype=np.int8)
    write_buttons(actions, "discrete", buttons[:, 1])
    assert np.array_equal(buttons[:, 1], to_buttons(actions, "discrete")) and not buttons[:, 0].any()
    pressed = np.random.default_rng(0).integers(0, 2, (N_DISCRETE, 5)).astype(np.float32)  # a MultiBinary sample
    write_buttons(pressed, "multibinary", buttons[:, 0])
    assert np.array_equal(buttons[:, 0], pressed)
    with pytest.raises(IndexError):
        write_buttons(np.array([N_DISCRETE]), "discrete", buttons[:1, 0])
