"""One 1v1 game as a gymnasium ``Env`` (registered as ``SlimebotVolley-v0``).

The agent plays the right seat; the left seat is driven by ``opponent``, a callable from
its observation batch ``[1, 18]`` to actions ``[1, 5]`` (buttons) or ``[1]``
(``Discrete(18)``); the default presses random buttons drawn from the env's
``np_random``, so ``reset(seed=s)`` fixes the opponent too.

``terminated``: a side lost all its lives; ``truncated``: the time limit (3000 steps)
came first. The last step's ``info`` carries the episode's numbers
(:func:`slimebot.envs.adapter_common.episode_info`). ``reset(seed=s)`` seeds the game as game 0 of a core
seeded ``s``; ``reset()`` after an episode's end takes the episode the core started by
itself, so the env plays exactly as that game of a batched core does.

``render_mode="rgb_array"``: ``render()`` returns the picture ``slimebot replay`` draws
(:mod:`slimebot.envs.render`) as uint8 [height, width, 3], so ``gymnasium.wrappers.RecordVideo`` records
episodes; ``"human"`` shows it in a window (where a display exists; else a clear error).
Many games at once: :mod:`slimebot.envs.gym_vector_env`, the ``vector_entry_point`` of the same id.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from slimebot.envs.actions import (DEFAULT_ACTION_SPACE, DISCRETE_TO_BUTTONS, N_BUTTONS, N_DISCRETE, check_action_space,
                                   random_buttons)
from slimebot.envs.adapter_common import RENDER_MODES, DepthControl, RenderedGame, display_available
from slimebot.envs.adapter_common import action_space as make_action_space
from slimebot.envs.adapter_common import OpponentPolicy, actions_to_buttons, episode_info, make_core, observation_space, opponent_buttons, truncated
from slimebot.envs.core import DT
from slimebot.runlog.game import MAX_EPISODE_STEPS

NO_WINDOW_HINT = ("use render_mode='rgb_array' instead (gymnasium.wrappers.RecordVideo writes its frames to a "
                  "video), or `slimebot replay` for a trained model")


class SlimebotVolleyEnv(DepthControl, RenderedGame, gym.Env):
    """Slimebot Volleyball, 1v1, one game.

    Args:
        **curriculum: ``init_depth``, ``incremental``, ``stuck``, ``eta``, ``delta``: the depth
            curriculum (:class:`~slimebot.envs.curriculum.Curriculum`); ``env.unwrapped.increment()``
            grows the depth, ``env.unwrapped.depth`` reads it.
        training: serve towards the agent only (the thesis's runs), else either side.
        action_space: "discrete" (``Discrete(18)``, the thesis's 18 actions: the default) or
            "multibinary" (``MultiBinary(5)``, the buttons).
        opponent: the left seat's policy; default random buttons.
        max_steps: the time limit.
        render_mode: None, "rgb_array" or "human".
    """

    # Every mode, for gym.make (it reads the class's metadata): "human" without a display then
    # reaches the clear error below instead of gymnasium's pygame HumanRendering fallback.
    metadata = {"render_modes": RENDER_MODES, "render_fps": round(1 / DT)}
    no_window_hint = NO_WINDOW_HINT

    def __init__(
        self,
        training: bool = True,
        action_space: str = DEFAULT_ACTION_SPACE,
        opponent: OpponentPolicy | None = None,
        max_steps: int = MAX_EPISODE_STEPS,
        render_mode: str | None = None,
        **curriculum: Any,
    ):
        # The instance declares only the modes that work here, so that gymnasium's check_env
        # (which makes every declared mode) passes on a machine without a display.
        self.metadata = {**self.metadata,
                         "render_modes": [m for m in RENDER_MODES if m != "human" or display_available()]}
        self.core = make_core(1, "1v1", curriculum, training=training, max_steps=max_steps)
        self.encoding = check_action_space(action_space)
        self.opponent = opponent
        self.observation_space = observation_space(self.core.obs_dim)
        self.action_space = make_action_space(action_space)
        self._obs = self.core.observations()
        self._fresh = False  # the core has just started a new episode by itself
        self._start_rendering(render_mode, ("agent", "random buttons" if opponent is None else "opponent"))

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict]:
        first = self._np_random is None
        super().reset(seed=seed)
        if seed is not None or first:
            # never seeded: gymnasium picks a random seed for np_random; derive the game's from it
            game_seed = seed if seed is not None else int(self.np_random.integers(2**62))
            self._obs = self.core.reset(seed=game_seed)
        elif not self._fresh:
            self._obs = self.core.reset()
        # else the core started the next episode when the last one ended (inside step): resetting
        # again would skip a serve, and the game would no longer play as game 0 of a batched core
        self._fresh = False
        self._frame_after_reset()
        return self._obs[0, 0].copy(), {}

    def step(self, action) -> tuple[np.ndarray, float, bool, bool, dict]:
        buttons = np.empty((1, 2, N_BUTTONS), dtype=np.int8)
        buttons[0, 0] = self._agent_buttons(action)
        if self.opponent is None:
            buttons[0, 1] = random_buttons(self.np_random, ())
        else:
            buttons[0, 1] = opponent_buttons(self.opponent, self._obs[:, 1])[0]
        obs, reward, done, ended = self.core.step(buttons)
        self._obs = obs
        self._fresh = bool(done[0])
        self._frame_after_step(done, ended)
        if not done[0]:
            return obs[0, 0].copy(), float(reward[0, 0]), False, False, {}
        cut = bool(truncated(ended)[0])
        return ended.final_obs[0, 0].copy(), float(reward[0, 0]), not cut, cut, episode_info(ended, 0, 0)

    def _agent_buttons(self, action) -> np.ndarray:
        """The agent's buttons [5]. What the action spaces' ``sample()`` gives (int8 buttons of
        0 and 1, a Discrete integer) goes straight through: one game's step is a few
        microseconds, and the general check costs as much again."""
        if self.encoding == "multibinary":
            # an int8 array whose bytes are all 0 or 1 (strip leaves nothing)
            if type(action) is np.ndarray and action.dtype == np.int8 and action.shape == (N_BUTTONS,) \
                    and not action.tobytes().strip(b"\x00\x01"):
                return action
        elif type(action) in (int, np.int64) and 0 <= action < N_DISCRETE:
            return DISCRETE_TO_BUTTONS[action]
        return actions_to_buttons(np.asarray(action)[None], self.encoding, 1, what="action")[0]

    def close(self) -> None:
        self._close_window()
        super().close()
