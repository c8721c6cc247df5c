"""What the three adapters (SB3 ``VecEnv``, gymnasium ``Env``, PettingZoo ``ParallelEnv``) share.

Building a core from the adapters' keyword arguments, the depth, the gymnasium spaces of a seat,
checking a batch of actions in either encoding, and the ``info`` of an ended episode.
Only numpy and gymnasium here: importing this never imports torch.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
from gymnasium import spaces

from envs.actions import N_BUTTONS, N_DISCRETE, check_action_space, discrete_to_buttons
from envs.core import EpisodeStats, GameConfig, ShapingConfig, SlimeVolleyCore
from envs.curriculum import DepthCurriculum

#: A batched policy for the seats the adapter does not expose: observations [M, obs_dim]
#: to actions [M, 5] (buttons) or [M] (Discrete(18)).
Opponent = Callable[[np.ndarray], np.ndarray]


def make_core(
    n_games: int,
    mode: str = "1v1",
    *,
    init_depth: float = 0.0,
    eta: float = 1.0,
    incremental: bool = True,
    stuck: bool = False,
    training: bool = True,
    reward: str = "common",
    regions: str = "x",
    shaping: ShapingConfig | None = None,
    max_steps: int = 3000,
    seed: int = 0,
) -> SlimeVolleyCore:
    """A core from flat keyword arguments; GameConfig and DepthCurriculum check them."""
    config = GameConfig(mode=mode, training=bool(training), reward=reward, regions=regions,
                        shaping=shaping or ShapingConfig(), max_steps=int(max_steps))
    curriculum = DepthCurriculum(init_depth=init_depth, eta=eta, incremental=bool(incremental), stuck=bool(stuck))
    return SlimeVolleyCore(n_games, config, curriculum, seed=seed)


#: A bound on every observed number. Positions are within 4.8 (48 / 10); speeds are at
#: most 22.5 after the limit, plus twice a player's (< 28.2) per bounce off a player and
#: a 2v2 ball meets at most two in one step: < 14 after the division by 10.
OBS_BOUND = 20.0


class DepthControl:
    """The depth of an adapter's games (one core, one depth for all): read it, grow it."""

    core: SlimeVolleyCore

    @property
    def curriculum(self) -> DepthCurriculum:
        return self.core.curriculum

    @property
    def depth(self) -> float:
        return self.core.depth

    def increment(self) -> bool:
        """Grow the depth by eta; returns whether it grew."""
        return self.core.curriculum.increment()


def observation_space(obs_dim: int) -> spaces.Box:
    """One seat's observation: ``obs_dim`` float32 numbers."""
    return spaces.Box(-OBS_BOUND, OBS_BOUND, shape=(obs_dim,), dtype=np.float32)


def action_space(name: str) -> spaces.Space:
    """``MultiBinary(5)`` for "multibinary", ``Discrete(18)`` for "discrete"."""
    if check_action_space(name) == "discrete":
        return spaces.Discrete(N_DISCRETE)
    return spaces.MultiBinary(N_BUTTONS)


def actions_to_buttons(actions: Any, encoding: str, count: int, what: str = "actions") -> np.ndarray:
    """Check ``count`` actions in an encoding and return their buttons, int8 [count, 5].

    "multibinary": shape [count, 5], every entry 0 or 1 (floats 0.0/1.0 too, as SB3's
    Bernoulli policies give). "discrete": shape [count] (or [count, 1]), integers in
    [0, 18) (floats with integral values too). ``what`` names the input in the error.
    """
    a = np.asarray(actions)
    if encoding == "discrete":
        if a.shape == (count, 1):
            a = a[:, 0]
        if a.shape != (count,):
            raise ValueError(f"{what} must have shape ({count},) for Discrete({N_DISCRETE}), got {a.shape}")
        if a.dtype.kind == "f" and np.all(np.isfinite(a)) and np.all(a == np.round(a)):
            a = a.astype(np.int64)
        if a.dtype.kind not in "iu" or (a.size and (a.min() < 0 or a.max() >= N_DISCRETE)):
            raise ValueError(f"{what} must be integers in [0, {N_DISCRETE}) for Discrete({N_DISCRETE}), got {a!r}")
        return discrete_to_buttons(a)
    check_action_space(encoding)
    if a.shape != (count, N_BUTTONS):
        raise ValueError(f"{what} must have shape ({count}, {N_BUTTONS}) for MultiBinary({N_BUTTONS}) "
                         f"(forward, backward, jump, right, left), got {a.shape}")
    if a.dtype != bool and not np.all((a == 0) | (a == 1)):
        raise ValueError(f"{what} must be 0 or 1 for MultiBinary({N_BUTTONS}), got {a!r}")
    return a.astype(np.int8)


def episode_info(ended: EpisodeStats, j: int, seat: int) -> dict[str, Any]:
    """The ``info`` of ended episode ``j`` (a row of ``ended``) as seen by ``seat``.

    Per-player lists run over every seat of the game (seat order of the core).
    """
    return {
        "seat": seat,
        "length": int(ended.length[j]),
        "reward": ended.reward[j].tolist(),  # summed training reward per player
        "score": ended.score[j].tolist(),  # lives taken minus lives lost, per player
        "contacts": ended.contacts[j].tolist(),
        "region_steps": ended.region_steps[j].tolist(),  # 2v2; zeros in 1v1
        "depth": float(ended.depth),
        "lives": ended.lives[j].tolist(),  # left at the end: right side, left side
    }


def truncated(ended: EpisodeStats) -> np.ndarray:
    """[k] bool: the episode ended on the time limit (both sides still had lives)."""
    return ended.lives.min(axis=1) > 0


def opponent_buttons(opponent: Opponent, obs: np.ndarray) -> np.ndarray:
    """Call ``opponent`` on a batch of observations; its actions as buttons [M, 5].

    Actions of shape [M, 5] are buttons, of shape [M] ``Discrete(18)`` actions.
    """
    actions = np.asarray(opponent(obs))
    encoding = "multibinary" if actions.ndim == 2 and actions.shape[1] == N_BUTTONS else "discrete"
    return actions_to_buttons(actions, encoding, len(obs), what="opponent actions")
