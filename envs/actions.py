"""The action encodings: five buttons (``MultiBinary(5)``) or 18 discrete actions.

Buttons, in order: forward, backward, jump, right, left (thesis section 7.4.1). Opposite
buttons cancel, so 3 (x: none, forward, backward) x 3 (z: none, right, left) x 2 (jump)
= 18 distinct actions: the ``Discrete(18)`` encoding indexes :data:`DISCRETE_TO_BUTTONS`.
"""

from __future__ import annotations

import numpy as np

N_BUTTONS = 5
FORWARD, BACKWARD, JUMP, RIGHT, LEFT = range(N_BUTTONS)
ACTION_SPACES = ("multibinary", "discrete")
#: The one default, of every adapter and of a training job (slimebot.agents.config): the
#: thesis's 18 actions, so that a job's model loads onto an adapter made with no options
#: (``PPO.load(path, env=gymnasium.make("SlimebotVolley-v0"))``). "multibinary", the
#: MultiBinary(5) of the thesis's trainer, is there when asked for by name.
DEFAULT_ACTION_SPACE = "discrete"


def _discrete_table() -> np.ndarray:
    rows = []
    for x in ((0, 0), (1, 0), (0, 1)):  # none, forward, backward
        for z in ((0, 0), (1, 0), (0, 1)):  # none, right, left
            for jump in (0, 1):
                rows.append([x[0], x[1], jump, z[0], z[1]])
    return np.array(rows, dtype=np.int8)


#: Row ``a`` holds the buttons of discrete action ``a`` (0 = do nothing).
DISCRETE_TO_BUTTONS = _discrete_table()
N_DISCRETE = len(DISCRETE_TO_BUTTONS)


def check_action_space(name: str) -> str:
    if name not in ACTION_SPACES:
        raise ValueError(f"action_space must be one of {ACTION_SPACES}, got {name!r}")
    return name


def discrete_to_buttons(actions: np.ndarray) -> np.ndarray:
    """Map integer actions in [0, 18) of any shape to buttons of shape ``actions.shape + (5,)``."""
    actions = np.asarray(actions)
    if not np.issubdtype(actions.dtype, np.integer) or actions.size and (actions.min() < 0 or actions.max() >= N_DISCRETE):
        raise ValueError(f"discrete actions must be integers in [0, {N_DISCRETE}), got {actions!r}")
    return DISCRETE_TO_BUTTONS[actions]


def random_buttons(rng: np.random.Generator, shape: tuple[int, ...]) -> np.ndarray:
    """The reference random policy: each of the five buttons pressed with probability 1/2."""
    return rng.integers(0, 2, size=(*shape, N_BUTTONS), dtype=np.int8)


def to_buttons(actions: np.ndarray, action_space: str) -> np.ndarray:
    """Buttons from actions in either encoding (``[..., 5]`` buttons or ``[...]`` integers)."""
    if action_space == "discrete":
        return discrete_to_buttons(actions)
    return np.asarray(actions)


def write_buttons(actions: np.ndarray, action_space: str, out: np.ndarray) -> None:
    """:func:`to_buttons` written into ``out`` [..., 5] (a trainer's buttons for one seat), with
    no new array: the trainer's own samplers make ``actions``, so the one check left is
    ``np.take``'s (an ``IndexError`` for a discrete action at or above 18)."""
    if action_space == "discrete":
        np.take(DISCRETE_TO_BUTTONS, actions, axis=0, out=out)
    else:
        out[...] = actions
