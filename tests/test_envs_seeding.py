"""Seeding: the same seed gives the same trajectories, and N games stepped together are
exactly N single games with the matching seeds."""

from __future__ import annotations

import pickle

import numpy as np
import pytest

from slimebot.envs.actions import random_buttons
from slimebot.envs.core import GameConfig, SlimeVolleyCore
from slimebot.envs.curriculum import DepthCurriculum


def _core(n: int, mode: str, seed: int) -> SlimeVolleyCore:
    reward = "shaped" if mode == "2v2" else "common"
    config = GameConfig(mode=mode, training=False, reward=reward, max_steps=700)
    return SlimeVolleyCore(n, config, DepthCurriculum(init_depth=10.0), seed=seed)


def _play(core: SlimeVolleyCore, buttons: np.ndarray) -> list[tuple]:
    """Every step's (obs, reward, done, ended lengths, ended rewards, ended contacts)."""
    out = []
    for b in buttons:
        obs, reward, done, ended = core.step(b)
        out.append((obs, reward, done, ended.index, ended.length, ended.reward, ended.contacts,
                    ended.region_steps, ended.final_obs))
    return out


@pytest.mark.parametrize("mode", ["1v1", "2v2"])
def test_batched_games_equal_single_games_with_matching_seeds(mode):
    n, steps, seed = 5, 1500, 40
    batched = _core(n, mode, seed)
    rng = np.random.default_rng(1)
    buttons = random_buttons(rng, (steps, n, batched.n_players))
    together = _play(batched, buttons)
    ends = sum(len(step[3]) for step in together)
    assert ends >= n  # episode ends (and their resets) are part of the comparison
    for i in range(n):
        alone = _play(_core(1, mode, seed + i), buttons[:, i:i + 1])
        for t, (mine, theirs) in enumerate(zip(alone, together)):
            obs, reward, done, index, length, ep_reward, contacts, region, final_obs = theirs
            assert np.array_equal(mine[0][0], obs[i]), f"game {i}, step {t}: observations differ"
            assert np.array_equal(mine[1][0], reward[i]) and mine[2][0] == done[i]
            row = np.flatnonzero(index == i)
            assert len(mine[3]) == len(row)
            if len(row):
                assert mine[4][0] == length[row[0]]
                assert np.array_equal(mine[5][0], ep_reward[row[0]])
                assert np.array_equal(mine[6][0], contacts[row[0]])
                assert np.array_equal(mine[7][0], region[row[0]])
                assert np.array_equal(mine[8][0], final_obs[row[0]])


def _trajectory(core: SlimeVolleyCore, steps: int = 600) -> np.ndarray:
    rng = np.random.default_rng(9)
    return np.stack([core.step(random_buttons(rng, (core.n_games, core.n_players)))[0] for _ in range(steps)])


def test_same_seed_same_trajectory_other_seed_other_trajectory():
    assert np.array_equal(_trajectory(_core(3, "1v1", 7)), _trajectory(_core(3, "1v1", 7)))
    assert not np.array_equal(_trajectory(_core(3, "1v1", 7)), _trajectory(_core(3, "1v1", 8)))


def test_reset_with_a_seed_restarts_the_streams():
    used = _core(3, "2v2", 0)
    _trajectory(used, 300)
    used.reset(seed=7)
    assert np.array_equal(_trajectory(used), _trajectory(_core(3, "2v2", 7)))


def test_state_round_trip_continues_exactly():
    core = _core(4, "2v2", 3)
    _trajectory(core, 250)
    state = pickle.loads(pickle.dumps(core.get_state()))
    expected = _trajectory(core)
    copy = _core(4, "2v2", 99)
    copy.set_state(state)
    assert np.array_equal(_trajectory(copy), expected)
