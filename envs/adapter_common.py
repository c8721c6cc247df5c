"""What the adapters (SB3 ``VecEnv``, gymnasium ``Env`` and ``VectorEnv``, PettingZoo ``ParallelEnv``) share.

Building a core from the adapters' keyword arguments, the depth, the gymnasium spaces of a seat,
checking a batch of actions in either encoding, the ``info`` of an ended episode (one
episode's dict, or gymnasium's vector form), :class:`LearnerSeats`: the learner's
seats of one batched core as sub-environments, the other seats played by an opponent
(the two vector adapters), and :class:`RenderedGame`: the render modes of the one-game
envs (gymnasium's 1v1, PettingZoo's 2v2). Only numpy and gymnasium here: importing this never imports torch.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import numpy as np
from gymnasium import spaces

from slimebot.envs.actions import N_BUTTONS, N_DISCRETE, check_action_space, discrete_to_buttons, random_buttons
from slimebot.envs.core import EpisodeStats, GameConfig, ShapingConfig, SlimeVolleyCore
from slimebot.envs.curriculum import DepthCurriculum
from slimebot.runlog.game import MAX_EPISODE_STEPS

if TYPE_CHECKING:
    from slimebot.envs.render import GameFrames, Window

#: A batched policy for the seats the adapter does not expose: observations [M, obs_dim]
#: to actions [M, 5] (buttons) or [M] (Discrete(18)).
OpponentPolicy = Callable[[np.ndarray], np.ndarray]


def make_core(
    n_games: int,
    mode: str = "1v1",
    curriculum: dict[str, Any] | None = None,
    *,
    training: bool = True,
    reward: str = "common",
    regions: str = "x",
    shaping: ShapingConfig | None = None,
    max_steps: int = MAX_EPISODE_STEPS,
    seed: int = 0,
) -> SlimeVolleyCore:
    """A core from the adapters' keyword arguments; ``curriculum`` holds
    :class:`~slimebot.envs.curriculum.Curriculum`'s fields. GameConfig and Curriculum check them."""
    config = GameConfig(mode=mode, training=bool(training), reward=reward, regions=regions,
                        shaping=shaping or ShapingConfig(), max_steps=int(max_steps))
    return SlimeVolleyCore(n_games, config, DepthCurriculum(**(curriculum or {})), seed=seed)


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


RENDER_MODES = ["human", "rgb_array"]


def display_available() -> bool:
    """Whether a window can open here: on Linux an X11 or Wayland display must be set; elsewhere one is assumed."""
    if not sys.platform.startswith("linux"):
        return True
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


class RenderedGame:
    """Render modes for an env of one game (game 0 of its core): the picture ``slimebot
    replay`` draws (:mod:`slimebot.envs.render`).

    ``"rgb_array"``: :meth:`render` returns it, uint8 [height, width, 3]; ``"human"``: shows
    it in a window, where a display exists (else a clear error when the env is made). The
    env calls :meth:`_start_rendering` in its constructor, :meth:`_frame_after_reset` and
    :meth:`_frame_after_step` after its core's, and :meth:`_close_window` in ``close``.
    """

    core: SlimeVolleyCore
    render_mode: str | None
    #: what the error for a missing window suggests instead
    no_window_hint = "use render_mode='rgb_array' instead, or `slimebot replay` for a trained model"

    def _start_rendering(self, render_mode: str | None, side_names: tuple[str, str]) -> None:
        if render_mode == "human" and not display_available():
            raise RuntimeError(f"render_mode='human' needs a display, and none is set (DISPLAY, WAYLAND_DISPLAY); "
                               f"{self.no_window_hint}")
        if render_mode is not None and render_mode not in RENDER_MODES:
            raise ValueError(f"render_mode must be None or one of {RENDER_MODES}, got {render_mode!r}")
        self.render_mode = render_mode
        self._frames: GameFrames | None = None  # the states the pictures need, kept only when rendering
        self._window: Window | None = None
        if render_mode is not None:
            from slimebot.envs import render  # PIL (and matplotlib for a window) only for an env that renders

            self._frames = render.GameFrames(self.core.config.mode, self.core.config.lives, side_names)

    def _frame_after_reset(self) -> None:
        if self._frames is not None:
            self._frames.reset(self.core)
            if self.render_mode == "human":
                self.render()

    def _frame_after_step(self, done: np.ndarray, ended: EpisodeStats) -> None:
        if self._frames is not None:
            self._frames.step(self.core, done, ended)
            if self.render_mode == "human":
                self.render()

    def render(self) -> np.ndarray | None:
        """The current state's picture ("rgb_array"), or show it in a window ("human": returns None)."""
        if self._frames is None:
            import gymnasium

            gymnasium.logger.warn(f"render() called on {type(self).__name__} made without a render_mode: "
                                  'pass render_mode="rgb_array" (or "human")')
            return None
        picture = self._frames.picture(self.core.depth)
        if self.render_mode == "rgb_array":
            return picture
        if self._window is None:
            from slimebot.envs.render import Window

            self._window = Window(self.no_window_hint)
        self._window.show(picture)
        return None

    def _close_window(self) -> None:
        if self._window is not None:
            self._window.close()
            self._window = None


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


def episode_arrays(ended: EpisodeStats, rows: np.ndarray, seats: np.ndarray) -> dict[str, np.ndarray]:
    """The numbers of ended episodes ``rows`` (rows of ``ended``), each seen by its seat in ``seats``.

    One row per (episode, seat) pair; per-player fields are [k, P] over every seat of the
    game (seat order of the core). The fields of :func:`episode_info`.
    """
    return {
        "seat": np.asarray(seats, dtype=np.int64),
        "length": ended.length[rows],
        "reward": ended.reward[rows],  # summed training reward per player
        "score": ended.score[rows],  # lives taken minus lives lost, per player
        "contacts": ended.contacts[rows],
        "region_steps": ended.region_steps[rows],  # 2v2; zeros in 1v1
        "depth": np.full(len(rows), float(ended.depth)),
        "lives": ended.lives[rows],  # left at the end: right side, left side
    }


def episode_info(ended: EpisodeStats, j: int, seat: int) -> dict[str, Any]:
    """The ``info`` of ended episode ``j`` (a row of ``ended``) as seen by ``seat``.

    Per-player lists run over every seat of the game (seat order of the core).
    """
    arrays = episode_arrays(ended, np.array([j]), np.array([seat]))
    return {key: value[0].tolist() for key, value in arrays.items()}  # plain ints, floats and lists


def vector_info(rows: dict[str, np.ndarray], envs: np.ndarray, num_envs: int) -> dict[str, np.ndarray]:
    """Values of some sub-environments in gymnasium's vector ``infos`` form.

    ``rows[key][i]`` belongs to sub-environment ``envs[i]``. Each key becomes an array over
    all ``num_envs`` sub-environments (zeros where absent), and ``"_" + key`` its bool mask
    (what ``gymnasium.vector.VectorEnv._add_info`` builds one env at a time).
    """
    mask = np.zeros(num_envs, dtype=bool)
    mask[envs] = True
    info: dict[str, np.ndarray] = {}
    for key, values in rows.items():
        values = np.asarray(values)
        full = np.zeros((num_envs, *values.shape[1:]), dtype=values.dtype)
        full[envs] = values
        info[key], info["_" + key] = full, mask.copy()
    return info


def truncated(ended: EpisodeStats) -> np.ndarray:
    """[k] bool: the episode ended on the time limit (both sides still had lives)."""
    return ended.lives.min(axis=1) > 0


def opponent_buttons(opponent: OpponentPolicy, obs: np.ndarray) -> np.ndarray:
    """Call ``opponent`` on a batch of observations; its actions as buttons [M, 5].

    Actions of shape [M, 5] are buttons, of shape [M] ``Discrete(18)`` actions.
    """
    actions = np.asarray(opponent(obs))
    encoding = "multibinary" if actions.ndim == 2 and actions.shape[1] == N_BUTTONS else "discrete"
    return actions_to_buttons(actions, encoding, len(obs), what="opponent actions")


class RandomButtons:
    """The reference random policy as a batched opponent: each button pressed with p = 1/2."""

    def __init__(self, seed: int | None = None):
        self.rng = np.random.default_rng(seed)

    def seed(self, seed: int | None) -> None:
        self.rng = np.random.default_rng(seed)

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        return random_buttons(self.rng, (len(obs),))


class LearnerSeats(DepthControl):
    """The learner's seats of one batched core as sub-environments; ``opponent`` plays the others.

    What the SB3 ``VecEnv`` (:mod:`slimebot.envs.vec_env`) and the gymnasium ``VectorEnv``
    (:mod:`slimebot.envs.gym_vector_env`) share. The learner's team is the right side, the first
    half of the seats: 1v1: sub-env ``i`` is seat 0 of game ``i``; 2v2: sub-env ``2 * g + k``
    is seat ``k`` (teammate ``k + 1``) of game ``g``. The opponent gets the other seats'
    observations of every game at once ([M, obs_dim], game-major): one call per step.
    Call :meth:`_set_up_seats` from the adapter's constructor.
    """

    core: SlimeVolleyCore
    encoding: str
    team_size: int
    opponent: OpponentPolicy
    _obs: np.ndarray  # every seat's last observation [N, P, obs_dim]: what the opponent answers

    def _set_up_seats(self, core: SlimeVolleyCore, action_space: str, opponent: OpponentPolicy) -> None:
        self.core = core
        self.encoding = check_action_space(action_space)
        self.team_size = core.n_players // 2
        self.opponent = opponent
        self._obs = core.observations()

    @property
    def n_seats(self) -> int:
        """How many sub-environments: the learner's seats of every game."""
        return self.core.n_games * self.team_size

    def _reset_seats(self, seed: int | None) -> np.ndarray:
        """New episodes in every game; with a seed, game ``i`` gets ``seed + i`` and the default opponent ``seed``."""
        if seed is not None:
            self.core.seed(int(seed))
            if isinstance(self.opponent, RandomButtons):
                self.opponent.seed(int(seed))
        self._obs = self.core.reset()
        return self._learner_view(self._obs)

    def _step_seats(self, actions: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray, EpisodeStats]:
        """Step every game with the learner's actions (one per sub-env) and the opponent's answer.

        Returns the learner's observations [n_seats, obs_dim], rewards [n_seats], done
        [n_seats] and the core's :class:`~slimebot.envs.core.EpisodeStats` (those games are reset).
        """
        n, team, dim = self.core.n_games, self.team_size, self.core.obs_dim
        buttons = np.empty((n, 2 * team, N_BUTTONS), dtype=np.int8)
        buttons[:, :team] = actions_to_buttons(actions, self.encoding, n * team).reshape(n, team, N_BUTTONS)
        buttons[:, team:] = opponent_buttons(self.opponent, self._obs[:, team:].reshape(n * team, dim)).reshape(n, team, N_BUTTONS)
        obs, reward, done, ended = self.core.step(buttons)
        self._obs = obs
        return self._learner_view(obs), reward[:, :team].reshape(-1), np.repeat(done, team), ended

    def _learner_view(self, obs: np.ndarray) -> np.ndarray:
        return obs[:, :self.team_size].reshape(self.n_seats, self.core.obs_dim)

    def _ended_seats(self, ended: EpisodeStats) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Each ended episode once per learner seat: (rows of ``ended``, seats, sub-env indices)."""
        team = self.team_size
        rows = np.repeat(np.arange(len(ended)), team)
        seats = np.tile(np.arange(team), len(ended))
        return rows, seats, ended.index[rows] * team + seats
