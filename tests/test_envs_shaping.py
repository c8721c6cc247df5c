"""Shaping and counting in scripted 2v2 (and 1v1) situations, built by setting the core's state.

Seats: 0 = teammate-1 (right, front), 1 = teammate-2 (right, back), 2, 3 = the left team.
"""

from __future__ import annotations

import numpy as np
import pytest

from slimebot.envs.core import BALL_RADIUS, PLAYER_RADIUS, GameConfig, ShapingConfig, SlimeVolleyCore
from slimebot.envs.curriculum import DepthCurriculum

# distinct constants, so each term of a reward can be told apart
SHAPING = ShapingConfig(own_region_bonus=0.001, teammate_region_penalty=0.01, collision_penalty=0.05,
                        landing_penalty=2.0, other_landing_penalty=0.5, point_reward=1.0)
IDLE = np.zeros((1, 4, 5), dtype=np.int8)


def _core(regions: str = "x", depth: float = 0.0, shaping: ShapingConfig = SHAPING) -> SlimeVolleyCore:
    config = GameConfig(mode="2v2", reward="shaped", regions=regions, shaping=shaping)
    core = SlimeVolleyCore(1, config, DepthCurriculum(init_depth=depth), seed=0)
    core.delay[:] = 0  # the ball is in play
    return core


def _drop_ball(core: SlimeVolleyCore, x: float, z: float = 0.0) -> None:
    """A ball just above the floor at (x, z), falling: it lands on this step."""
    core.ball_pos[0] = (x, BALL_RADIUS + 0.05, z)
    core.ball_vel[0] = (0.0, -3.0, 0.0)


def test_ball_landing_in_teammate_1_region_charges_teammate_1_only():
    core = _core(regions="x")
    _drop_ball(core, x=5.0)  # right half, |x| < 12: the front player's (teammate-1's) region
    _, reward, _, _ = core.step(IDLE)
    # both right players stand in their own region (x = 9 and 15): +bonus each
    assert reward[0, 0] == pytest.approx(0.001 - 2.0)  # responsible: the landing penalty
    assert reward[0, 1] == pytest.approx(0.001 - 0.5)  # the other: only other_landing_penalty
    assert reward[0, 2] == pytest.approx(0.001 + 1.0) and reward[0, 3] == pytest.approx(0.001 + 1.0)
    assert core.lives[0].tolist() == [4, 5]


def test_ball_landing_in_teammate_2_region_charges_teammate_2_only():
    core = _core(regions="x", shaping=ShapingConfig())  # defaults: the other teammate pays nothing
    _drop_ball(core, x=20.0)  # |x| >= 12: the back player's (teammate-2's) region
    _, reward, _, _ = core.step(IDLE)
    assert reward[0, 0] == pytest.approx(0.001)
    assert reward[0, 1] == pytest.approx(0.001 - 2.0)


@pytest.mark.parametrize("z, responsible", [(-2.5, 0), (2.5, 1)])
def test_regions_along_z_split_at_zero(z, responsible):
    core = _core(regions="z", depth=12.0)
    core.pos[0, 0, 2], core.pos[0, 1, 2] = -3.0, 3.0  # each in its own region: z < 0 is teammate-1's
    _drop_ball(core, x=5.0, z=z)
    _, reward, _, _ = core.step(IDLE)
    other = 1 - responsible
    assert reward[0, responsible] == pytest.approx(0.001 - 2.0)
    assert reward[0, other] == pytest.approx(0.001 - 0.5)


def test_a_region_visit_counts_every_step_and_costs_the_penalty():
    core = _core(regions="x")
    core.ball_pos[0] = (-10.0, 20.0, 0.0)  # far away, on the other side
    core.pos[0, 0, 0] = 18.0  # teammate-1 stands in teammate-2's region
    steps = 5
    for _ in range(steps):
        _, reward, _, _ = core.step(IDLE)
        assert reward[0, 0] == pytest.approx(-0.01)
        assert reward[0, 1] == pytest.approx(0.001)
    assert core.ep_region[0].tolist() == [steps, 0, 0, 0]
    # the count reaches the episode's statistics
    core.t[:] = core.config.max_steps - 1
    _, _, done, ended = core.step(IDLE)
    assert done[0] and ended.region_steps[0].tolist() == [steps + 1, 0, 0, 0]


def test_bumping_the_teammate_in_its_region_costs_the_collision_penalty():
    core = _core(regions="x")
    core.ball_pos[0] = (-10.0, 20.0, 0.0)
    core.pos[0, 0, 0], core.pos[0, 1, 0] = 16.0, 17.0  # overlapping, teammate-1 in teammate-2's region
    _, reward, _, _ = core.step(IDLE)
    gap = core.pos[0, 1, 0] - core.pos[0, 0, 0]
    assert gap >= 2 * PLAYER_RADIUS  # pushed apart
    assert abs(core.pos[0, 0, 0]) >= 12.0  # still in teammate-2's region
    assert reward[0, 0] == pytest.approx(-0.01 - 0.05)
    assert reward[0, 1] == pytest.approx(0.001)  # bumped too, but in its own region


def test_common_reward_gives_each_seat_its_team_point():
    core = SlimeVolleyCore(1, GameConfig(mode="2v2", reward="common"), seed=0)
    core.delay[:] = 0
    _drop_ball(core, x=-5.0)  # lands on the left side: the right team wins the point
    _, reward, _, _ = core.step(IDLE)
    assert reward[0].tolist() == [1.0, 1.0, -1.0, -1.0]


@pytest.mark.parametrize("mode", ["1v1", "2v2"])
def test_a_ball_contact_counts_once_per_contact(mode):
    core = SlimeVolleyCore(1, GameConfig(mode=mode), seed=0)
    core.delay[:] = 0
    idle = np.zeros((1, core.n_players, 5), dtype=np.int8)
    seat = 0

    def touch() -> None:
        """Put a still ball on seat 0's head, overlapping it."""
        core.ball_pos[0] = core.pos[0, seat] + (0.0, PLAYER_RADIUS + BALL_RADIUS - 0.2, 0.0)
        core.ball_vel[0] = 0.0

    touch()
    core.step(idle)
    assert core.ep_contacts[0, seat] == 1
    touch()  # still touching on the next step: the same contact
    core.step(idle)
    assert core.ep_contacts[0, seat] == 1
    core.ball_pos[0] = (core.pos[0, seat, 0], 20.0, 0.0)  # apart for a step
    core.ball_vel[0] = 0.0
    core.step(idle)
    touch()  # a new contact
    core.step(idle)
    assert core.ep_contacts[0].tolist() == [2] + [0] * (core.n_players - 1)
    core.t[:] = core.config.max_steps - 1
    _, _, done, ended = core.step(idle)
    assert done[0] and ended.contacts[0, seat] == 2


@pytest.mark.parametrize("line, mate_region, charged", [
    ("shared", [False, False], [0, 1]),     # on a flat court no one is out of region; a lost point charges both
    ("thesis", [True, False], [1]),         # z >= 0 is teammate-2's: teammate-1 pays every step, teammate-2 every point
    ("reference", [True, False], [0]),      # players at z = 0 on teammate-2's side, a ball there charged to teammate-1
])
def test_who_owns_z_0_on_a_court_with_no_depth(line, mate_region, charged):
    config = GameConfig(mode="2v2", reward="shaped", regions="z", region_line=line, shaping=SHAPING)
    core = SlimeVolleyCore(1, config, DepthCurriculum(init_depth=0.0), seed=0)
    core.delay[:] = 0
    _drop_ball(core, x=5.0, z=0.0)
    _, reward, _, _ = core.step(IDLE)
    assert core.ep_region[0, :2].astype(bool).tolist() == mate_region
    for seat in (0, 1):
        standing = -0.01 if mate_region[seat] else 0.001
        landing = 2.0 if seat in charged else 0.5
        assert reward[0, seat] == pytest.approx(standing - landing)
