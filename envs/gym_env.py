"""One 1v1 game as a gymnasium ``Env`` (registered as ``SlimebotVolley-v0``).

The agent plays the right seat; the left seat is driven by ``opponent``, a callable from
its observation batch ``[1, 18]`` to actions ``[1, 5]`` (buttons) or ``[1]``
(``Discrete(18)``); the default presses random buttons drawn from the env's
``np_random``, so ``reset(seed=s)`` fixes the opponent too.

``terminated``: a side lost all its lives; ``truncated``: the time limit (3000 steps)
came first. The last step's ``info`` carries the episode's numbers
(:func:`envs.spaces.episode_info`). ``reset(seed=s)`` seeds the game as game 0 of a core
seeded ``s``.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from envs.actions import N_BUTTONS, check_action_space, random_buttons
from envs.spaces import DepthControl
from envs.spaces import action_space as make_action_space
from envs.spaces import Opponent, actions_to_buttons, episode_info, make_core, observation_space, opponent_buttons, truncated


class SlimebotVolleyEnv(DepthControl, gym.Env):
    """Slimebot Volleyball, 1v1, one game.

    Args:
        init_depth, eta, incremental, stuck: the depth curriculum
            (:class:`~envs.curriculum.DepthCurriculum`); ``env.unwrapped.increment()``
            grows the depth, ``env.unwrapped.depth`` reads it.
        training: serve towards the agent only (the thesis's runs), else either side.
        action_space: "multibinary" (``MultiBinary(5)``) or "discrete" (``Discrete(18)``).
        opponent: the left seat's policy; default random buttons.
        max_steps: the time limit.
    """

    metadata = {"render_modes": []}

    def __init__(
        self,
        init_depth: float = 0.0,
        stuck: bool = False,
        incremental: bool = True,
        eta: float = 1.0,
        training: bool = True,
        action_space: str = "multibinary",
        opponent: Opponent | None = None,
        max_steps: int = 3000,
        render_mode: str | None = None,
    ):
        if render_mode is not None:
            raise ValueError(f"render_mode must be None (this env does not render; see slimebot replay), got {render_mode!r}")
        self.core = make_core(1, "1v1", init_depth=init_depth, eta=eta, incremental=incremental,
                              stuck=stuck, training=training, max_steps=max_steps)
        self.encoding = check_action_space(action_space)
        self.opponent = opponent
        self.observation_space = observation_space(self.core.obs_dim)
        self.action_space = make_action_space(action_space)
        self.render_mode = render_mode
        self._obs = self.core.observations()

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict]:
        first = self._np_random is None
        super().reset(seed=seed)
        if seed is not None or first:
            # never seeded: gymnasium picks a random seed for np_random; derive the game's from it
            game_seed = seed if seed is not None else int(self.np_random.integers(2**62))
            self._obs = self.core.reset(seed=game_seed)
        else:
            self._obs = self.core.reset()
        return self._obs[0, 0].copy(), {}

    def step(self, action) -> tuple[np.ndarray, float, bool, bool, dict]:
        buttons = np.empty((1, 2, N_BUTTONS), dtype=np.int8)
        buttons[0, 0] = actions_to_buttons(np.asarray(action)[None], self.encoding, 1, what="action")[0]
        if self.opponent is None:
            buttons[0, 1] = random_buttons(self.np_random, ())
        else:
            buttons[0, 1] = opponent_buttons(self.opponent, self._obs[:, 1])[0]
        obs, reward, done, ended = self.core.step(buttons)
        self._obs = obs
        if not done[0]:
            return obs[0, 0].copy(), float(reward[0, 0]), False, False, {}
        cut = bool(truncated(ended)[0])
        return ended.final_obs[0, 0].copy(), float(reward[0, 0]), not cut, cut, episode_info(ended, 0, 0)
