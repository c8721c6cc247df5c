"""Physics invariants of the batched core over long random play, and the reference behaviour."""

from __future__ import annotations

import numpy as np
import pytest

from slimebot.envs.actions import random_buttons
from slimebot.envs.core import (BALL_MAX_SPEED, BALL_RADIUS, COURT_HALF_LENGTH, COURT_HEIGHT, DT, GRAVITY, NET_HALF_WIDTH,
                       PLAYER_RADIUS, SERVE_DELAY_FRAMES, GameConfig, SlimeVolleyCore)
from slimebot.envs.curriculum import DepthCurriculum

EPS = 1e-9


def player_z_bound(depth: float) -> float:
    """The spec's bound on a player's |z|: D/2 - 1.5 when D >= 1.5, else D/2."""
    return depth / 2 - PLAYER_RADIUS if depth >= PLAYER_RADIUS else depth / 2


@pytest.mark.parametrize("mode", ["1v1", "2v2"])
@pytest.mark.parametrize("depth", [0.0, 1.0, 3.0, 10.0, 24.0])
def test_random_play_keeps_every_invariant(mode, depth):
    n, steps = 32, 2000
    core = SlimeVolleyCore(n, GameConfig(mode=mode, training=False), DepthCurriculum(init_depth=depth), seed=11)
    rng = np.random.default_rng(5)
    side = core.dir  # +1 right team, -1 left team
    episodes = 0
    lost = np.zeros((n, 2), dtype=np.int64)  # lives lost this episode: right side, left side
    for _ in range(steps):
        lives_before, t_before = core.lives.copy(), core.t.copy()
        obs, reward, done, ended = core.step(random_buttons(rng, (n, core.n_players)))

        for array in (core.pos, core.vel, core.ball_pos, core.ball_vel, obs, reward):
            assert np.isfinite(array).all()
        # players: on or above the floor, in their own half, inside the depth
        x_on_side = core.pos[..., 0] * side
        assert (x_on_side >= NET_HALF_WIDTH + PLAYER_RADIUS - EPS).all()
        assert (x_on_side <= COURT_HALF_LENGTH - PLAYER_RADIUS + EPS).all()
        assert (core.pos[..., 1] >= 0).all()
        assert (np.abs(core.pos[..., 2]) <= player_z_bound(depth) + EPS).all()
        # the ball: inside the court, above the floor (a landed ball is served again)
        ball = core.ball_pos
        assert (np.abs(ball[:, 0]) <= COURT_HALF_LENGTH - BALL_RADIUS + EPS).all()
        assert (ball[:, 1] > BALL_RADIUS).all() and (ball[:, 1] <= COURT_HEIGHT - BALL_RADIUS + EPS).all()
        assert (np.abs(ball[:, 2]) <= max(depth / 2 - BALL_RADIUS, 0.0) + EPS).all()
        if depth == 0.0:  # the 2D game in 3D coordinates: nothing ever moves along z
            assert not core.pos[..., 2].any() and not core.vel[..., 2].any() and not core.ball_vel[:, 2].any()

        # lives: at most one lost per step, by one side, and the seat-0 reward says which
        right_point = np.rint(reward[:, 0] * side[0]).astype(np.int64)  # +1: the left side lost a life
        assert set(np.unique(right_point)) <= {-1, 0, 1}
        step_lost = np.stack([right_point == -1, right_point == 1], axis=1).astype(np.int64)
        lost += step_lost
        running = ~done
        assert (core.lives[running] == lives_before[running] - step_lost[running]).all()
        assert (core.lives[running] >= 1).all() and (core.t[running] == t_before[running] + 1).all()
        # ends: exactly when a side has no life left or at the time limit
        lives_at_end = lives_before - step_lost
        expected_done = (lives_at_end.min(axis=1) == 0) | (t_before + 1 >= core.config.max_steps)
        assert (done == expected_done).all()
        if len(ended):
            assert (ended.lives == lives_at_end[ended.index]).all()
            assert (ended.lives == core.config.lives - lost[ended.index]).all()
            assert (ended.length == t_before[ended.index] + 1).all()
            # the summed unshaped reward of each seat: lives taken minus lives lost
            seat0 = lost[ended.index, 1] - lost[ended.index, 0]
            assert np.allclose(ended.score, seat0[:, None] * side[None, :])
            # ended games start afresh
            assert (core.lives[ended.index] == core.config.lives).all() and (core.t[ended.index] == 0).all()
            lost[ended.index] = 0
            episodes += len(ended)
    assert episodes > n  # the run covered several episodes per game


@pytest.mark.parametrize("mode", ["1v1", "2v2"])
@pytest.mark.parametrize("depth", [4.0, 12.0, 24.0])
def test_serve_z_speed_scales_with_depth(mode, depth):
    """Eq. 8.1 at serve time: |vz| <= 10 * D/24, and the draws fill that range."""
    n = 64
    core = SlimeVolleyCore(n, GameConfig(mode=mode), DepthCurriculum(init_depth=depth), seed=3)
    rng = np.random.default_rng(0)
    serve_vz = []
    for _ in range(1500):
        core.step(random_buttons(rng, (n, core.n_players)))
        just_served = core.delay == SERVE_DELAY_FRAMES
        serve_vz.append(core.ball_vel[just_served, 2])
    vz = np.concatenate(serve_vz)
    assert len(vz) > 200
    limit = 10.0 * depth / 24.0
    assert np.abs(vz).max() <= limit + EPS
    assert np.abs(vz).max() > 0.95 * limit


def _one_ball_core(depth: float) -> SlimeVolleyCore:
    core = SlimeVolleyCore(1, GameConfig(mode="1v1"), DepthCurriculum(init_depth=depth), seed=0)
    core.delay[:] = 0  # the ball is in play
    return core


@pytest.mark.parametrize("depth", [6.0, 12.0, 24.0])
def test_speed_limit_scales_the_z_component_by_depth(depth):
    core = _one_ball_core(depth)
    core.ball_pos[0] = (-10.0, 20.0, 0.0)  # far from players, walls and net
    core.ball_vel[0] = (20.0, 5.0, 20.0)
    core.step(np.zeros((1, 2, 5), dtype=np.int8))
    v = np.array([20.0, 5.0 + GRAVITY * DT, 20.0])
    expected = v * BALL_MAX_SPEED / np.linalg.norm(v)
    expected[2] *= depth / 24.0
    assert np.allclose(core.ball_vel[0], expected)
    assert np.allclose(core.ball_pos[0], np.array([-10.0, 20.0, 0.0]) + expected * DT)


@pytest.mark.parametrize("depth", [6.0, 12.0])
def test_depth_wall_keeps_depth_over_24_of_the_z_speed(depth):
    core = _one_ball_core(depth)
    wall = depth / 2 - BALL_RADIUS
    core.ball_pos[0] = (-10.0, 20.0, wall - 0.05)
    core.ball_vel[0] = (0.0, 0.0, 3.0)
    core.step(np.zeros((1, 2, 5), dtype=np.int8))
    assert core.ball_vel[0, 2] == pytest.approx(-3.0 * depth / 24.0)
    assert core.ball_pos[0, 2] < wall


def test_random_against_random_matches_the_reference_episode_length():
    """Depth 0, training mode: the mean length of 300 first episodes is about 430 (spec)."""
    n = 300
    core = SlimeVolleyCore(n, GameConfig(mode="1v1", training=True), DepthCurriculum(init_depth=0.0), seed=2026)
    rng = np.random.default_rng(2026)
    first_length = np.zeros(n, dtype=np.int64)
    learner_lost_all = np.zeros(n, dtype=bool)
    while not first_length.all():
        _, _, _, ended = core.step(random_buttons(rng, (n, 2)))
        fresh = first_length[ended.index] == 0
        first_length[ended.index[fresh]] = ended.length[fresh]
        learner_lost_all[ended.index[fresh]] = ended.lives[fresh, 0] == 0
    mean = first_length.mean()
    assert 410 <= mean <= 460, mean
    assert learner_lost_all.mean() > 0.9  # the learner almost always loses all five lives
