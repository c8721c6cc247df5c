"""The gymnasium side: the vector env (``make_vec``), rendering and RecordVideo, making with no import first."""

from __future__ import annotations

import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from gymnasium.vector import AutoresetMode

from slimebot.envs import ENV_ID
from slimebot.envs.drawing import count_frames
from slimebot.envs.gym_vector_env import SlimebotVolleyVectorEnv


def mirror_opponent(obs: np.ndarray) -> np.ndarray:
    """A deterministic batched opponent: buttons from the signs of its first five observed numbers."""
    return (obs[:, :5] > 0).astype(np.int8)


# --- the vector env -------------------------------------------------------------------
def test_make_vec_builds_the_batched_vector_env():
    env = gym.make_vec(ENV_ID, num_envs=64, vectorization_mode="vector_entry_point")
    assert isinstance(env, SlimebotVolleyVectorEnv) and env.num_envs == 64
    assert env.metadata["autoreset_mode"] is AutoresetMode.SAME_STEP
    assert env.single_observation_space.shape == (18,) and env.observation_space.shape == (64, 18)
    obs, infos = env.reset(seed=0)
    assert obs in env.observation_space and infos == {}
    obs, reward, terminated, truncated, infos = env.step(env.action_space.sample())
    assert obs in env.observation_space and obs.dtype == np.float32
    assert reward.shape == terminated.shape == truncated.shape == (64,)
    assert reward.dtype == np.float64 and terminated.dtype == truncated.dtype == bool
    assert gym.make_vec(ENV_ID, num_envs=2).__class__ is SlimebotVolleyVectorEnv  # the default mode too
    discrete = gym.make_vec(ENV_ID, num_envs=3, action_space="discrete")
    assert discrete.action_space == gym.spaces.MultiDiscrete([18, 18, 18])


def test_vector_env_matches_gymnasiums_sync_vector_env_step_for_step():
    """The same games as gymnasium's own SyncVectorEnv (same-step autoreset) over one-game envs:
    observations, rewards, ends and the vector ``infos`` (keys, masks, final_obs, final_info)."""
    kwargs = {"init_depth": 6.0, "max_steps": 400, "opponent": mirror_opponent, "action_space": "multibinary"}
    ours = gym.make_vec(ENV_ID, num_envs=6, vectorization_mode="vector_entry_point", **kwargs)
    sync = gym.make_vec(ENV_ID, num_envs=6, vectorization_mode="sync",
                        vector_kwargs={"autoreset_mode": AutoresetMode.SAME_STEP}, **kwargs)
    first, _ = ours.reset(seed=11)
    np.testing.assert_array_equal(first, sync.reset(seed=11)[0])
    rng = np.random.default_rng(0)
    ends = {"terminated": 0, "truncated": 0}
    for _ in range(900):
        actions = rng.integers(0, 2, size=(6, 5), dtype=np.int8)
        *mine, my_infos = ours.step(actions)
        *theirs, their_infos = sync.step(actions)
        for a, b in zip(mine, theirs):
            np.testing.assert_array_equal(a, b)
        assert set(my_infos) == set(their_infos)
        if not their_infos:
            continue
        ended = their_infos["_final_obs"]
        np.testing.assert_array_equal(my_infos["_final_obs"], ended)
        np.testing.assert_array_equal(my_infos["_final_info"], their_infos["_final_info"])
        assert set(my_infos["final_info"]) == set(their_infos["final_info"])
        for env in np.flatnonzero(ended):
            np.testing.assert_array_equal(my_infos["final_obs"][env], their_infos["final_obs"][env])
            for key, values in their_infos["final_info"].items():  # sync keeps lists in object arrays
                np.testing.assert_array_equal(my_infos["final_info"][key][env], np.asarray(values[env]))
        ends["terminated"] += int(mine[2].sum())
        ends["truncated"] += int(mine[3].sum())
    assert ends["terminated"] > 0 and ends["truncated"] > 0  # both ways an episode ends were compared


def test_vector_env_seeding_opponent_and_shared_depth():
    def run(seed: int | None, env: SlimebotVolleyVectorEnv | None = None) -> np.ndarray:
        env = env or SlimebotVolleyVectorEnv(4, action_space="multibinary", init_depth=8.0)
        first, _ = env.reset(seed=seed)
        return np.stack([first] + [env.step(np.ones((4, 5), dtype=np.int8))[0] for _ in range(100)])

    env = SlimebotVolleyVectorEnv(4, action_space="multibinary", init_depth=8.0)
    assert np.array_equal(run(3), run(3, env)) and np.array_equal(run(3, env), run(3, env))  # the opponent too
    assert not np.array_equal(run(3), run(4))
    assert not np.array_equal(run(None), run(None))  # never seeded: a random seed, as gymnasium's envs

    calls = []
    backward = SlimebotVolleyVectorEnv(5, opponent=lambda obs: calls.append(obs.shape) or np.tile([0, 1, 0, 0, 0], (len(obs), 1)))
    backward.reset(seed=0)
    for _ in range(60):
        backward.step(np.zeros(5, dtype=int))  # action 0: no button
    assert set(calls) == {(5, 18)} and len(calls) == 60  # one batched call per step
    assert np.all(backward.core.pos[:, 1, 0] == -22.5)  # every left player backed off to the wall

    assert backward.increment() and backward.depth == 1.0  # one depth for all games
    with pytest.raises(TypeError, match="seed must be an int"):
        backward.reset(seed=[1, 2, 3, 4, 5])
    with pytest.raises(ValueError, match="render_mode must be None for the vector env"):
        SlimebotVolleyVectorEnv(2, render_mode="rgb_array")


def test_vector_env_works_with_gymnasiums_episode_statistics_wrapper():
    env = gym.wrappers.vector.RecordEpisodeStatistics(SlimebotVolleyVectorEnv(8, max_steps=50))
    env.reset(seed=0)
    for step in range(50):
        *_, infos = env.step(env.action_space.sample())
    assert step == 49 and infos["_episode"].all() and np.all(infos["episode"]["l"] == 50)
    np.testing.assert_array_equal(infos["final_info"]["length"], np.full(8, 50))


# --- rendering ------------------------------------------------------------------------
def test_rgb_array_renders_the_replay_picture_of_each_state():
    check_env(gym.make(ENV_ID, render_mode="rgb_array").unwrapped)  # every render mode declared here
    env = gym.make(ENV_ID, render_mode="rgb_array", max_steps=40, action_space="multibinary")
    env.reset(seed=0)
    first = env.render()
    assert first.dtype == np.uint8 and first.ndim == 3 and first.shape[2] == 3
    again = gym.make(ENV_ID, render_mode="rgb_array")
    again.reset(seed=0)
    np.testing.assert_array_equal(again.render(), first)  # a picture of the state, nothing else
    truncated = False
    while not truncated:
        *_, truncated, _ = env.step(np.array([1, 0, 1, 0, 0]))
    last = env.render()  # the episode's last state, though the core has reset the game
    assert last.shape == first.shape and not np.array_equal(last, first)
    plain = gym.make(ENV_ID)
    plain.reset(seed=0)
    with pytest.warns(UserWarning, match="without a render_mode"):
        assert plain.render() is None  # no picture


def test_record_video_writes_a_video_of_an_episode(tmp_path):
    env = gym.make(ENV_ID, render_mode="rgb_array", max_steps=45)
    env = gym.wrappers.RecordVideo(env, str(tmp_path / "videos"), episode_trigger=lambda episode: True)
    env.reset(seed=0)
    truncated = terminated = False
    while not (terminated or truncated):
        _, _, terminated, truncated, _ = env.step(env.action_space.sample())
    env.close()
    videos = list((tmp_path / "videos").glob("*.mp4"))
    assert len(videos) == 1 and count_frames(videos[0]) == 46  # the reset's state, then one per step


def test_human_mode_needs_a_display(monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    if sys.platform.startswith("linux"):
        with pytest.raises(RuntimeError, match="needs a display.*rgb_array"):
            gym.make(ENV_ID, render_mode="human")
    with pytest.raises(ValueError, match=r"render_mode must be None or one of \['human', 'rgb_array'\]"):
        gym.make(ENV_ID, render_mode="ansi")


# --- made with no import first ---------------------------------------------------------
def test_env_id_with_its_module_needs_no_import_first(tmp_path):
    """gymnasium 1.x has no plugin entry points: "slimebot:SlimebotVolley-v0" imports the package itself."""
    script = ("import gymnasium as gym\n"
              "env = gym.make('slimebot:SlimebotVolley-v0'); env.reset(seed=0); env.step(env.action_space.sample())\n"
              "vec = gym.make_vec('slimebot:SlimebotVolley-v0', num_envs=4, vectorization_mode='vector_entry_point')\n"
              "print(type(env.unwrapped).__name__, type(vec).__name__)\n")
    # outside the checkout: the installed package is what gymnasium imports
    done = subprocess.run([sys.executable, "-c", script], cwd=tmp_path, capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    assert done.stdout.split() == ["SlimebotVolleyEnv", "SlimebotVolleyVectorEnv"]
