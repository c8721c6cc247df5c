"""One 2v2 game as a PettingZoo ``ParallelEnv``, all four players agents.

Agents, in the core's seat order: ``right_1``, ``right_2`` (the right team: teammate-1 in
front, teammate-2 behind), ``left_1``, ``left_2``. Every step needs an action from each
of them. The episode ends for all four at once: ``terminations`` when a side lost all its
lives, ``truncations`` when the time limit came first; the last step's ``infos`` carry
the episode's numbers (:func:`slimebot.envs.adapter_common.episode_info`) and ``agents`` becomes empty.

``render_mode="rgb_array"``: ``render()`` returns the picture ``slimebot replay`` draws of a
2v2 game (:mod:`slimebot.envs.render`: a header, a top view and a side view, the right team
warm colours, the left team blue) as uint8 [height, width, 3]; ``"human"`` shows it in a
window (where a display exists; else a clear error when the env is made).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv

from slimebot.envs.actions import DEFAULT_ACTION_SPACE, N_BUTTONS, check_action_space
from slimebot.envs.adapter_common import RENDER_MODES, DepthControl, RenderedGame, display_available
from slimebot.envs.adapter_common import action_space as make_action_space
from slimebot.envs.adapter_common import actions_to_buttons, episode_info, make_core, observation_space, truncated
from slimebot.envs.core import DT, ShapingConfig
from slimebot.runlog.game import MAX_EPISODE_STEPS

AGENTS = ("right_1", "right_2", "left_1", "left_2")


class SlimebotVolley2v2(DepthControl, RenderedGame, ParallelEnv):
    """Slimebot Volleyball, 2v2, one game.

    Args:
        **curriculum: ``init_depth``, ``incremental``, ``stuck``, ``eta``, ``delta``: the depth
            curriculum (:class:`~slimebot.envs.curriculum.Curriculum`); :meth:`increment` grows it.
        training: serve towards the right team only (the thesis's runs), else either side.
        reward: "common" (each agent its team's +-1) or "shaped" (section 8.2).
        regions, shaping, max_steps: see :class:`~slimebot.envs.core.GameConfig`.
        action_space: "discrete" (``Discrete(18)``, the thesis's 18 actions: the default) or
            "multibinary" (``MultiBinary(5)``, the buttons).
        render_mode: None, "rgb_array" or "human".
    """

    metadata = {"name": "slimebot_volley_2v2_v0", "render_modes": RENDER_MODES, "render_fps": round(1 / DT)}

    def __init__(
        self,
        training: bool = True,
        reward: str = "common",
        regions: str = "x",
        shaping: ShapingConfig | None = None,
        max_steps: int = MAX_EPISODE_STEPS,
        action_space: str = DEFAULT_ACTION_SPACE,
        render_mode: str | None = None,
        **curriculum: Any,
    ):
        self.core = make_core(1, "2v2", curriculum, training=training, reward=reward, regions=regions,
                              shaping=shaping, max_steps=max_steps)
        self.encoding = check_action_space(action_space)
        # the modes that work here (a window needs a display), as the gymnasium env declares them
        self.metadata = {**self.metadata,
                         "render_modes": [m for m in RENDER_MODES if m != "human" or display_available()]}
        self._start_rendering(render_mode, ("right team", "left team"))
        self.possible_agents = list(AGENTS)
        self.agents: list[str] = []
        # one space object per agent, returned as is (PettingZoo seeds spaces through them)
        self._observation_spaces = {a: observation_space(self.core.obs_dim) for a in AGENTS}
        self._action_spaces = {a: make_action_space(action_space) for a in AGENTS}
        self._seeded = False

    def observation_space(self, agent: str) -> spaces.Space:
        return self._observation_spaces[agent]

    def action_space(self, agent: str) -> spaces.Space:
        return self._action_spaces[agent]

    def reset(self, seed: int | None = None, options: dict | None = None) -> tuple[dict, dict]:
        """A new episode; ``seed`` seeds the game as game 0 of a core seeded ``seed``."""
        if seed is None and not self._seeded:
            seed = int(np.random.default_rng().integers(2**62))  # never seeded: a random game
        self._seeded = True
        obs = self.core.reset(seed=seed)
        self.agents = list(AGENTS)
        self._frame_after_reset()
        return self._per_agent(obs[0]), {a: {} for a in self.agents}

    def step(self, actions: dict[str, Any]) -> tuple[dict, dict, dict, dict, dict]:
        if not self.agents:
            raise ValueError("step() after the episode ended: call reset() first")
        missing = [a for a in self.agents if a not in actions]
        if missing:
            raise ValueError(f"actions must hold one action for each of {self.agents}; missing {missing}")
        batch = np.stack([np.asarray(actions[a]) for a in self.agents])
        buttons = actions_to_buttons(batch, self.encoding, len(self.agents), what="actions")
        obs, reward, done, ended = self.core.step(buttons.reshape(1, len(AGENTS), N_BUTTONS))
        self._frame_after_step(done, ended)
        rewards = {a: float(reward[0, seat]) for seat, a in enumerate(AGENTS)}
        if not done[0]:
            false = {a: False for a in AGENTS}
            return self._per_agent(obs[0]), rewards, false, dict(false), {a: {} for a in AGENTS}
        cut = bool(truncated(ended)[0])
        self.agents = []
        return (self._per_agent(ended.final_obs[0]), rewards, {a: not cut for a in AGENTS},
                {a: cut for a in AGENTS}, {a: episode_info(ended, 0, seat) for seat, a in enumerate(AGENTS)})

    def _per_agent(self, obs: np.ndarray) -> dict[str, np.ndarray]:
        return {a: obs[seat].copy() for seat, a in enumerate(AGENTS)}

    def close(self) -> None:
        self._close_window()
