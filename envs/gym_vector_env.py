"""N 1v1 games as one gymnasium ``VectorEnv``: the ``vector_entry_point`` of ``SlimebotVolley-v0``.

``gymnasium.make_vec("SlimebotVolley-v0", num_envs=64)`` builds a
:class:`SlimebotVolleyVectorEnv`: one batched core of ``num_envs`` games stepped together,
sub-env ``i`` being the agent's seat (the right player, seat 0) of game ``i``, as in
:class:`~slimebot.envs.gym_env.SlimebotVolleyEnv`, which takes the same keyword arguments. The left
seats are played by ``opponent``, called once per step with their observations of every
game ``[num_envs, 18]``: a callable written for the one-game env (``[1, 18]``) works here
too. The default presses random buttons.

Autoreset: ``metadata["autoreset_mode"]`` is ``AutoresetMode.SAME_STEP``, what the core
does: a game whose episode ends is reset within the same ``step``, which returns the new
episode's first observation, and ``infos`` carries (gymnasium's vector form: arrays over
the sub-envs, each with a ``_key`` mask) ``final_obs`` (an object array of the ended
episodes' last observations) and ``final_info``: the episode's numbers
(:func:`slimebot.envs.adapter_common.episode_info`), one array per field. Steps where nothing ended give
``infos == {}``. Rewards are float64, as gymnasium's own vector envs give them.

``reset(seed=s)``: game ``i`` gets seed ``s + i`` (gymnasium's ``SyncVectorEnv`` seeds its
env ``i`` with ``s + i`` too, and game ``i`` then plays as the one-game env seeded
``s + i``), the random opponent ``s``. The games share one depth: ``env.depth``,
``env.increment()``. It does not render: make single envs with ``render_mode``.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from slimebot.envs.actions import DEFAULT_ACTION_SPACE
from slimebot.envs.adapter_common import action_space as make_action_space
from slimebot.envs.adapter_common import (LearnerSeats, OpponentPolicy, RandomButtons, episode_arrays, make_core, observation_space,
                         truncated, vector_info)
from slimebot.runlog.game import MAX_EPISODE_STEPS


class SlimebotVolleyVectorEnv(LearnerSeats, VectorEnv):
    """``num_envs`` games of Slimebot Volleyball, 1v1, as a gymnasium ``VectorEnv`` of the agent's seats.

    Args:
        num_envs: games stepped together.
        **curriculum: ``init_depth``, ``incremental``, ``stuck``, ``eta``, ``delta``: the depth
            curriculum (:class:`~slimebot.envs.curriculum.Curriculum`).
        training: serve towards the agent only (the thesis's runs), else either side.
        action_space: "discrete" (``Discrete(18)``, the thesis's 18 actions: the default) or
            "multibinary" (``MultiBinary(5)``, the buttons) per sub-env.
        opponent: the left seats' batched policy; default random buttons.
        max_steps: the time limit.
        render_mode: None only.
    """

    metadata = {"autoreset_mode": AutoresetMode.SAME_STEP, "render_modes": []}

    def __init__(
        self,
        num_envs: int = 1,
        training: bool = True,
        action_space: str = DEFAULT_ACTION_SPACE,
        opponent: OpponentPolicy | None = None,
        max_steps: int = MAX_EPISODE_STEPS,
        render_mode: str | None = None,
        **curriculum: Any,
    ):
        if render_mode is not None:
            raise ValueError(f"render_mode must be None for the vector env, got {render_mode!r}; "
                             f'render one game: gym.make("SlimebotVolley-v0", render_mode="rgb_array")')
        core = make_core(num_envs, "1v1", curriculum, training=training, max_steps=max_steps)
        self._set_up_seats(core, action_space, opponent if opponent is not None else RandomButtons())
        self.num_envs = self.n_seats
        self.single_observation_space = observation_space(core.obs_dim)
        self.single_action_space = make_action_space(action_space)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.render_mode = None
        self._seeded = False

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict]:
        """New episodes in every game; ``seed``: game ``i`` gets ``seed + i``."""
        if seed is not None and not isinstance(seed, (int, np.integer)):
            raise TypeError(f"seed must be an int or None (game i gets seed + i), got {seed!r}")
        super().reset(seed=seed)
        if seed is None and not self._seeded:
            # never seeded: gymnasium draws np_random's seed at random; derive the games' from it
            seed = int(self.np_random.integers(2**62))
        self._seeded = True
        return self._reset_seats(seed), {}

    def step(self, actions: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        obs, reward, _, ended = self._step_seats(actions)
        terminated = np.zeros(self.num_envs, dtype=bool)
        cut = np.zeros(self.num_envs, dtype=bool)
        infos: dict[str, Any] = {}
        if len(ended):
            rows, seats, envs = self._ended_seats(ended)
            cut[envs] = truncated(ended)[rows]
            terminated[envs] = ~cut[envs]
            ended_mask = np.zeros(self.num_envs, dtype=bool)
            ended_mask[envs] = True
            final_obs = np.full(self.num_envs, None, dtype=object)  # gymnasium's form: one array per ended env
            for row, seat, env in zip(rows, seats, envs):
                final_obs[env] = ended.final_obs[row, seat]
            infos = {"final_obs": final_obs, "_final_obs": ended_mask,
                     "final_info": vector_info(episode_arrays(ended, rows, seats), envs, self.num_envs),
                     "_final_info": ended_mask.copy()}
        return obs, reward.astype(np.float64), terminated, cut, infos
