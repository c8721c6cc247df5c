"""The depth curriculum of incremental training (thesis sections 6.4 and 7.4.2).

The environment only *holds* the depth; the decision to grow it is taken outside, by the
trainer's threshold rule (Algorithm 6.3): evaluate, and if the mean episode length reaches
delta, call :meth:`DepthCurriculum.increment`.
"""

from __future__ import annotations

from dataclasses import dataclass

MAX_DEPTH = 24.0


@dataclass
class DepthCurriculum:
    """The current depth of the court and how it may grow.

    Args:
        init_depth: depth at the start, in [0, 24].
        eta: the incremental step, in (0, 24].
        incremental: when False the game is played at full depth 24 (``init_depth`` and
            ``eta`` are then ignored), as the thesis's "normal" training.
        stuck: keep the depth fixed at ``init_depth`` whatever the agent does.
    """

    init_depth: float = 0.0
    eta: float = 1.0
    incremental: bool = True
    stuck: bool = False
    max_depth: float = MAX_DEPTH

    def __post_init__(self) -> None:
        if not 0.0 <= float(self.init_depth) <= self.max_depth:
            raise ValueError(f"init_depth must be in [0, {self.max_depth:g}], got {self.init_depth!r}")
        if not 0.0 < float(self.eta) <= self.max_depth:
            raise ValueError(f"eta must be in (0, {self.max_depth:g}], got {self.eta!r}")
        self.depth = float(self.init_depth) if self.incremental else float(self.max_depth)

    @property
    def can_grow(self) -> bool:
        """Whether :meth:`increment` would change the depth."""
        return self.incremental and not self.stuck and self.depth < self.max_depth

    def increment(self) -> bool:
        """Grow the depth by eta (the last step clamped to the maximum). Returns whether it grew."""
        if not self.can_grow:
            return False
        self.depth = min(self.depth + float(self.eta), self.max_depth)
        return True

    def get_state(self) -> dict:
        return {"depth": self.depth}

    def set_state(self, state: dict) -> None:
        depth = float(state["depth"])
        if not 0.0 <= depth <= self.max_depth:
            raise ValueError(f"depth must be in [0, {self.max_depth:g}], got {depth!r}")
        self.depth = depth
