"""The depth curriculum of incremental training: Algorithm 6.3 (thesis sections 6.4, 7.4.2).

:class:`Curriculum` is the whole algorithm in one frozen object: the initial task (the
depth to start at, or the full court), the threshold ``delta`` on the mean evaluation
episode length, the step ``eta`` the depth grows by, and whether it may grow at all.
:class:`DepthCurriculum` is the depth a core's games are played at, moved by that rule.
The environment only *holds* the depth; the trainer evaluates its agents and hands the
mean episode length to :meth:`DepthCurriculum.after_evaluation`, which takes the decision.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from slimebot.runlog.errors import UserInputError
from slimebot.runlog.game import MAX_DEPTH, MAX_EPISODE_STEPS


class CurriculumError(UserInputError):
    """A curriculum setting out of range: ``key`` names the setting, ``problem`` what is wrong."""

    def __init__(self, key: str, problem: str):
        super().__init__(f"{key} {problem}")
        self.key = key
        self.problem = problem


@dataclass(frozen=True)
class Curriculum:
    """Algorithm 6.3: the initial task and the rule that grows it.

    Args:
        init_depth: the depth to start at, in [0, 24].
        incremental: False plays the full depth 24 from the start (the thesis's "normal"
            training); ``init_depth`` is then ignored and the depth never grows.
        stuck: keep the depth at ``init_depth`` whatever the agent does (stationary training).
        eta: the depth an increment adds, in (0, 24] (the last one is clamped to 24).
        delta: the mean evaluation episode length, in (0, 3000], that triggers an increment.
    """

    init_depth: float = 0.0
    incremental: bool = True
    stuck: bool = False
    eta: float = 1.0
    delta: float = 1500.0

    def __post_init__(self) -> None:
        # The one check of these ranges: the job config builds its [curriculum] table through it.
        _check_range("init_depth", self.init_depth, 0.0, MAX_DEPTH, low_open=False)
        _check_range("eta", self.eta, 0.0, MAX_DEPTH, low_open=True)
        _check_range("delta", self.delta, 0.0, float(MAX_EPISODE_STEPS), low_open=True)

    @property
    def start_depth(self) -> float:
        return float(self.init_depth) if self.incremental else MAX_DEPTH

    @property
    def may_grow(self) -> bool:
        """Whether the depth is ever allowed to grow (incremental and not stuck)."""
        return self.incremental and not self.stuck


def _check_range(key: str, value: Any, low: float, high: float, low_open: bool) -> None:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or math.isnan(value):
        raise CurriculumError(key, f"must be a number, got {value!r}")
    if value < low or (low_open and value == low) or value > high:
        raise CurriculumError(key, f"= {float(value)!r} is out of range {'(' if low_open else '['}{low:g}, {high:g}]")


class DepthCurriculum:
    """The current depth of a core's games, moved by a :class:`Curriculum`.

    ``DepthCurriculum(Curriculum(...))``, or the curriculum's fields as keywords:
    ``DepthCurriculum(init_depth=8.0, stuck=True)``.
    """

    def __init__(self, curriculum: Curriculum | None = None, **settings: Any):
        if curriculum is not None and settings:
            raise TypeError("give a Curriculum or its fields as keywords, not both")
        self.curriculum = curriculum if curriculum is not None else Curriculum(**settings)
        self.depth = self.curriculum.start_depth

    @property
    def can_grow(self) -> bool:
        """Whether :meth:`increment` would change the depth."""
        return self.curriculum.may_grow and self.depth < MAX_DEPTH

    def increment(self) -> bool:
        """Grow the depth by eta (the last step clamped to the maximum). Returns whether it grew."""
        if not self.can_grow:
            return False
        self.depth = min(self.depth + float(self.curriculum.eta), MAX_DEPTH)
        return True

    def after_evaluation(self, mean_length: float) -> bool:
        """Algorithm 6.3's decision: the depth grows by eta when an evaluation's mean episode
        length reached delta (and the depth may grow). Returns whether it grew."""
        return mean_length >= self.curriculum.delta and self.increment()

    def get_state(self) -> dict:
        return {"depth": self.depth}

    def set_state(self, state: dict) -> None:
        depth = float(state["depth"])
        if not 0.0 <= depth <= MAX_DEPTH:
            raise ValueError(f"depth must be in [0, {MAX_DEPTH:g}], got {depth!r}")
        self.depth = depth
