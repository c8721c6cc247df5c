"""Make ``tests/fixtures/env-golden.json``: hashes of the core's trajectories, the bits of the game.

    python tools/env_golden_fixture.py            # writes the fixture from the installed core
    python tools/env_golden_fixture.py --check    # compares the installed core with it

Each case steps a :class:`~slimebot.envs.core.SlimeVolleyCore` with random buttons
(``np.random.default_rng``) for a few thousand steps: 1v1 and 2v2 (common and shaped
rewards, the region axes and lines), depths 0, 24 and fractional ones, N = 1 and N = 64,
serves in training mode and not, short time limits (episodes end on time and on lives),
the curriculum growing the depth mid-run and a reseed. After every step a SHA-256 runs on,
over the full state (every array of ``get_state``), the observations, rewards, dones
and the ended episodes' numbers; the fixture keeps the first 16 hex digits of that
running hash every ``EVERY`` steps, so a change shows the first window where the bits
part. Made from the numpy core of commit f8f4cc5, the oracle of every later core:
``tests/test_envs_golden.py`` checks the core reproduces it exactly.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
FIXTURE = REPO / "tests" / "fixtures" / "env-golden.json"
EVERY = 250

#: name -> (mode, n_games, seed, steps, settings); settings: GameConfig's fields beside mode,
#: "depth" (the start), "grow" (the curriculum's eta, applied every "grow_every" steps),
#: "reseed" (a step at which core.reset(seed=seed + 1000) runs).
CASES: dict[str, tuple[str, int, int, int, dict]] = {
    "1v1-d0-n1": ("1v1", 1, 0, 3000, {"depth": 0.0}),
    "1v1-d24-n1": ("1v1", 1, 1, 3000, {"depth": 24.0, "training": False}),
    "1v1-d7.3-n1": ("1v1", 1, 2, 3000, {"depth": 7.3, "max_steps": 700}),
    "1v1-d0-n64": ("1v1", 64, 3, 2000, {"depth": 0.0, "max_steps": 900}),
    "1v1-d24-n64": ("1v1", 64, 4, 2000, {"depth": 24.0}),
    "1v1-d1.25-n64": ("1v1", 64, 5, 2000, {"depth": 1.25, "training": False, "max_steps": 500}),
    "1v1-grow-n64": ("1v1", 64, 6, 3000, {"depth": 0.0, "grow": 1.7, "grow_every": 150, "reseed": 1234}),
    "1v1-grow-n1": ("1v1", 1, 7, 3000, {"depth": 0.0, "grow": 2.5, "grow_every": 200, "max_steps": 600}),
    "2v2-d0-n1": ("2v2", 1, 8, 3000, {"depth": 0.0, "training": False}),
    "2v2-d24-n1": ("2v2", 1, 9, 3000, {"depth": 24.0, "reward": "shaped", "regions": "z"}),
    "2v2-d0-n64-shaped-x": ("2v2", 64, 10, 2000, {"depth": 0.0, "reward": "shaped", "regions": "x", "max_steps": 800}),
    "2v2-d24-n64-z-thesis": ("2v2", 64, 11, 2000, {"depth": 24.0, "reward": "shaped", "regions": "z",
                                                   "region_line": "thesis"}),
    "2v2-d0.6-n64-z-reference": ("2v2", 64, 12, 2000, {"depth": 0.6, "reward": "shaped", "regions": "z",
                                                       "region_line": "reference", "training": False}),
    "2v2-d13.5-n64-z-shared": ("2v2", 64, 13, 2000, {"depth": 13.5, "reward": "shaped", "regions": "z",
                                                     "max_steps": 700}),
    "2v2-grow-n64": ("2v2", 64, 14, 3000, {"depth": 0.0, "grow": 3.3, "grow_every": 250, "reseed": 1700,
                                           "reward": "shaped", "regions": "z"}),
}


def play(name: str) -> list[str]:
    """The running hash's 16-digit prefix every EVERY steps of case ``name``."""
    from slimebot.envs.actions import random_buttons
    from slimebot.envs.core import GameConfig, SlimeVolleyCore
    from slimebot.envs.curriculum import DepthCurriculum

    mode, n, seed, steps, settings = CASES[name]
    settings = dict(settings)
    depth, eta = settings.pop("depth"), settings.pop("grow", 1.0)
    grow_every, reseed = settings.pop("grow_every", 0), settings.pop("reseed", None)
    core = SlimeVolleyCore(n, GameConfig(mode=mode, **settings), DepthCurriculum(init_depth=depth, eta=eta), seed=seed)
    rng = np.random.default_rng(seed)
    running = hashlib.sha256()
    _update(running, core.observations())
    marks = []
    for step in range(1, steps + 1):
        if grow_every and step % grow_every == 0:
            core.curriculum.increment()
        if step == reseed:
            _update(running, core.reset(seed=seed + 1000))
        obs, reward, done, ended = core.step(random_buttons(rng, (n, core.n_players)))
        _update(running, obs, reward, done, ended.index, ended.length, ended.reward, ended.score, ended.contacts,
                ended.region_steps, ended.final_obs, ended.lives, np.float64(ended.depth))
        state = core.get_state()
        _update(running, *(state[key] for key in sorted(state) if key != "curriculum"),
                np.float64(state["curriculum"]["depth"]))
        if step % EVERY == 0:
            marks.append(running.hexdigest()[:16])
    return marks


def _update(running, *arrays: np.ndarray) -> None:
    for a in arrays:
        a = np.ascontiguousarray(a)
        running.update(f"{a.dtype.str}{a.shape}".encode())
        running.update(a.tobytes())


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="compare with the fixture instead of writing it")
    args = parser.parse_args()
    got = {name: play(name) for name in CASES}
    if not args.check:
        FIXTURE.write_text(json.dumps({"every": EVERY, "cases": got}, indent=1) + "\n")
        print(f"wrote {FIXTURE.relative_to(REPO)}: {len(got)} cases")
        return 0
    want = json.loads(FIXTURE.read_text())["cases"]
    bad = [name for name in CASES if got[name] != want[name]]
    for name in bad:
        first = next(i for i, (a, b) in enumerate(zip(got[name], want[name])) if a != b)
        print(f"{name}: differs from step {first * EVERY + 1} to {(first + 1) * EVERY}")
    print("all cases equal" if not bad else f"{len(bad)} of {len(CASES)} cases differ")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
