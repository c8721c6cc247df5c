"""A stable-baselines3 ``VecEnv`` over the learner's seats of one batched core.

One :class:`SlimeVolleyVecEnv` holds one :class:`~slimebot.envs.core.SlimeVolleyCore` of
``n_games`` games. Its sub-environments are the learner's seats:

- 1v1: one per game, the right player (seat 0); ``num_envs = n_games``, env ``i`` is game ``i``.
- 2v2: two per game, the right team (seats 0 and 1, teammate-1 and teammate-2);
  ``num_envs = 2 * n_games``, env ``2 * g + k`` is teammate ``k + 1`` of game ``g``.
  One PPO learner then shares its policy between the two teammates.

The other seats (1v1: seat 1; 2v2: seats 2, 3) are driven by ``opponent``: a callable from
their observations ``[M, obs_dim]`` (M = n_games * opponent seats, in the same game-major
order) to actions ``[M, 5]`` (buttons) or ``[M]`` (``Discrete(18)``), called once per
step for every game together, so a self-play opponent costs one batched forward pass,
e.g. ``opponent=lambda obs: model.predict(obs)[0]``. The default is :class:`RandomButtons`.

At an episode's end its ``info`` carries the episode's numbers (see
:func:`slimebot.envs.adapter_common.episode_info`), ``terminal_observation``, ``TimeLimit.truncated`` and
SB3's ``episode`` dict (``r``, ``l``, ``t``) as ``Monitor`` would write it; the game is
already reset and ``obs`` holds its first observation (SB3's convention).

The games share one depth: ``env.depth``, ``env.increment()``. Because they share one
core, ``get_attr``/``set_attr``/``env_method`` act once on this object and give the result
for every index asked.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvIndices, VecEnvStepReturn

from slimebot.envs.actions import DEFAULT_ACTION_SPACE
from slimebot.envs.adapter_common import action_space as make_action_space
from slimebot.envs.adapter_common import LearnerSeats, OpponentPolicy, RandomButtons, episode_info, make_core, observation_space, truncated
from slimebot.envs.core import ShapingConfig
from slimebot.runlog.game import MAX_EPISODE_STEPS

__all__ = ["RandomButtons", "SlimeVolleyVecEnv"]


class SlimeVolleyVecEnv(LearnerSeats, VecEnv):
    """N games of Slimebot Volleyball as an SB3 ``VecEnv`` of the learner's seats.

    Args:
        n_games: games stepped together.
        mode: "1v1" or "2v2".
        action_space: the learner's: "discrete" (``Discrete(18)``, the thesis's 18 actions: the
            default) or "multibinary" (``MultiBinary(5)``, the buttons).
        opponent: the batched policy of the other seats, answering in either encoding
            (told apart by shape); default :class:`~slimebot.envs.adapter_common.RandomButtons`.
        seed: game ``i`` gets seed ``seed + i``; the default opponent is seeded with it too.
        **curriculum: ``init_depth``, ``incremental``, ``stuck``, ``eta``, ``delta``: the depth
            curriculum (:class:`~slimebot.envs.curriculum.Curriculum`).
        training, reward, regions, shaping, max_steps: the rules (:class:`~slimebot.envs.core.GameConfig`).
    """

    render_mode = None

    def __init__(
        self,
        n_games: int = 1,
        mode: str = "1v1",
        *,
        action_space: str = DEFAULT_ACTION_SPACE,
        opponent: OpponentPolicy | None = None,
        seed: int = 0,
        training: bool = True,
        reward: str = "common",
        regions: str = "x",
        shaping: ShapingConfig | None = None,
        max_steps: int = MAX_EPISODE_STEPS,
        **curriculum: Any,
    ):
        core = make_core(n_games, mode, curriculum, training=training, reward=reward, regions=regions,
                         shaping=shaping, max_steps=max_steps, seed=seed)
        self._set_up_seats(core, action_space, opponent if opponent is not None else RandomButtons(seed))
        self.mode = mode
        self.n_games = self.core.n_games
        self._actions: np.ndarray | None = None
        self._started = time.time()  # Monitor's clock: an episode's "t" is the time since then
        super().__init__(self.n_seats, observation_space(self.core.obs_dim), make_action_space(action_space))

    # --- VecEnv ---------------------------------------------------------------------
    def reset(self) -> np.ndarray:
        """Start new episodes in every game (seeded by the last :meth:`seed` call, if any)."""
        seed = self._seeds[0]
        self._reset_seeds()
        self._reset_options()
        return self._reset_seats(seed)

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = actions

    def step_wait(self) -> VecEnvStepReturn:
        if self._actions is None:
            raise ValueError("step_wait needs step_async(actions) first")
        actions, self._actions = self._actions, None
        obs, reward, done, ended = self._step_seats(actions)
        infos: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
        if len(ended):
            elapsed = round(time.time() - self._started, 6)
            cut = truncated(ended)
            for row, seat, env in zip(*self._ended_seats(ended)):
                info = episode_info(ended, row, seat)
                info["terminal_observation"] = ended.final_obs[row, seat]
                info["TimeLimit.truncated"] = bool(cut[row])
                info["episode"] = {"r": float(ended.reward[row, seat]), "l": int(ended.length[row]), "t": elapsed}
                infos[env] = info
        return obs, reward, done, infos

    def seed(self, seed: int | None = None) -> Sequence[int | None]:
        """Seed the next :meth:`reset`: game ``i`` gets ``seed + i`` (SB3's convention)."""
        return super().seed(seed)

    def close(self) -> None:
        pass

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        return [getattr(self, attr_name)] * len(list(self._get_indices(indices)))

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        setattr(self, attr_name, value)

    def env_method(self, method_name: str, *method_args, indices: VecEnvIndices = None, **method_kwargs) -> list[Any]:
        result = getattr(self, method_name)(*method_args, **method_kwargs)
        return [result] * len(list(self._get_indices(indices)))

    def env_is_wrapped(self, wrapper_class: type[gym.Wrapper], indices: VecEnvIndices = None) -> list[bool]:
        # Each ended episode's info holds Monitor's "episode" dict already: evaluate_policy
        # may read it (and need not warn that a Monitor is missing).
        from stable_baselines3.common.monitor import Monitor

        return [wrapper_class is Monitor] * len(list(self._get_indices(indices)))
