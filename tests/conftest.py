"""Session set-up: compile the game's step once (or load it from numba's cache) before any
test starts worker processes, so that they all load the cached machine code rather than
each compiling it on a fresh checkout (slimebot.envs.jit)."""

from __future__ import annotations


def pytest_sessionstart(session) -> None:
    import numpy as np

    from slimebot.envs.core import SlimeVolleyCore

    core = SlimeVolleyCore(1)
    core.step(np.zeros((1, core.n_players, 5), dtype=np.int8))
    core.observations()
