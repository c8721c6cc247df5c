"""Playing a replay: every state recorded, the last state of each episode read back exactly."""

from __future__ import annotations

import numpy as np
import pytest

from slimebot.agents.replay.models import Side
from slimebot.agents.replay.play import bodies_from_observation, play
from slimebot.envs.actions import random_buttons
from slimebot.envs.core import GameConfig, SlimeVolleyCore
from slimebot.envs.curriculum import DepthCurriculum


@pytest.mark.parametrize("mode", ["1v1", "2v2"])
def test_bodies_from_seat_0_observation_match_the_state(mode):
    core = SlimeVolleyCore(4, GameConfig(mode=mode), DepthCurriculum(init_depth=16.0, stuck=True), seed=5)
    rng = np.random.default_rng(0)
    obs = core.reset()
    for _ in range(40):  # players spread over the court, the ball in flight
        obs, *_ = core.step(random_buttons(rng, (4, core.n_players)))
    for game in range(4):
        players, ball = bodies_from_observation(obs[game, 0], mode)
        np.testing.assert_allclose(players, core.pos[game], atol=1e-5)
        np.testing.assert_allclose(ball, core.ball_pos[game], atol=1e-5)


@pytest.mark.parametrize("mode", ["1v1", "2v2"])
def test_frames_are_steps_plus_episodes_and_episodes_end_with_a_side_out(mode):
    tr = play(Side.random(), Side.random(), mode, depth=6.0, episodes=2, seed=11)
    episodes = [np.flatnonzero(tr.episode == e) for e in (0, 1)]
    assert set(tr.episode) == {0, 1} and tr.ended.sum() == 2
    for frames in episodes:
        steps = tr.step[frames]
        np.testing.assert_array_equal(steps, np.arange(len(frames)))  # steps 0 .. L, one frame each
        assert tr.ended[frames[-1]] and not tr.ended[frames[:-1]].any()
        assert tr.lives[frames[0]].tolist() == [5, 5]
        assert tr.lives[frames[-1]].min() == 0  # random play ends by lives, not by the time limit
        # lives only ever go down within an episode
        assert (np.diff(tr.lives[frames], axis=0) <= 0).all()
    assert len(tr) == int(tr.metadata["steps"]) + 2
    # every body stays on the court at this depth
    assert (np.abs(tr.pos[..., 2]) <= 3.0 + 1e-5).all() and (np.abs(tr.ball[:, 2]) <= 3.0).all()


def test_max_steps_cuts_the_replay_mid_episode():
    tr = play(Side.random(), Side.random(), "1v1", depth=0.0, episodes=3, max_steps=120, seed=2)
    assert len(tr) == 121 and not tr.ended.any()
    assert (tr.pos[..., 2] == 0).all() and (tr.ball[:, 2] == 0).all()  # depth 0: the 2D game


def test_a_seed_gives_the_same_replay():
    a = play(Side.random(), Side.random(), "2v2", depth=12.0, max_steps=200, seed=4)
    b = play(Side.random(), Side.random(), "2v2", depth=12.0, max_steps=200, seed=4)
    c = play(Side.random(), Side.random(), "2v2", depth=12.0, max_steps=200, seed=5)
    np.testing.assert_array_equal(a.pos, b.pos)
    assert not np.array_equal(a.pos, c.pos)


def test_bad_arguments_are_named():
    with pytest.raises(ValueError, match="depth"):
        play(Side.random(), Side.random(), "1v1", depth=30.0)
    with pytest.raises(ValueError, match="episodes"):
        play(Side.random(), Side.random(), "1v1", depth=0.0, episodes=0)
    with pytest.raises(ValueError, match="plays 2v2 but this replay is 1v1"):
        play(Side("team", policies=[], mode="2v2"), Side.random(), "1v1", depth=0.0)
