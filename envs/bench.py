"""``slimebot bench env [--json]``: game steps per second of the batched core.

A game step is one frame of one game with every player acting; the random buttons of
every player are drawn each step and their drawing is timed too. Figures are for N = 1,
64, 256 and 1024 games stepped together, 1v1 and 2v2, in one process held to one core:
the measurement runs in a child process started with one thread for every numpy
backend (OMP/MKL/OPENBLAS) and pinned to one CPU. Each figure is the median of a few
repeats, each repeat stepping for at least ``--seconds``.

Beside the core, the gymnasium vector env of ``SlimebotVolley-v0`` at N = 64 and 256, the
way a gymnasium user gets it: ``make_vec`` with ``vectorization_mode="vector_entry_point"``
(one batched core, :mod:`slimebot.envs.gym_vector_env`) and with ``"sync"`` (gymnasium's
``SyncVectorEnv`` looping over N one-game envs), the agent's random buttons drawn each
step, the opponent's inside the env.

One game at a time (``--reference DIR``, the folder of the thesis author's
``1_vs_1/environments/volleybot.py``, from the public repository jbakams/slimebot-volleyball):
``gym.make("SlimebotVolley-v0")`` stepping one game with the agent's random actions
(``action_space.sample()``, the opponent's random buttons inside the env), against the
author's pure-Python env stepped the same way (``action_space.sample()``, its built-in
random opponent), its gym and webots imports answered by stub modules; the two are
measured in the same process, repeat by repeat in turn. ``--old DIR`` (a source checkout
of another commit, e.g. ``git archive f8f4cc5 | tar -x -C DIR``) measures that code's
core at N = 1, 64, 256 and its ``gym.make`` game in a second process beside this one.

``--json`` prints one JSON object: ``{"env_steps_per_s": {"1": ..., "64": ..., "256":
..., "1024": ...}, "2v2": {...}, "gymnasium": {"vector_entry_point": {"64": ..., "256":
...}, "sync": {...}}, "cpu": ..., "load_avg_1min": ..., ...}``; ``env_steps_per_s`` is
1v1; with ``--reference``, ``"one_game": {"gym_make": ..., "reference": ...}``; with
``--old``, ``"old": {"source": DIR, "env_steps_per_s": {"1": ..., "64": ..., "256": ...},
"gym_make": ...}``. The load average is there because other processes on the machine lower
the figures.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

if __name__ == "__main__" and sys.path and Path(sys.path[0]).resolve() == Path(__file__).resolve().parent:
    del sys.path[0]  # run as a script (the measuring process): envs/ is not where packages are found

from slimebot.runlog.errors import UserInputError
from slimebot.runlog.game import MODES

SIZES = (1, 64, 256, 1024)
OLD_SIZES = (1, 64, 256)
GYMNASIUM_SIZES = (64, 256)
GYMNASIUM_MODES = ("vector_entry_point", "sync")
TARGET = 1_000_000  # game steps/s at N = 256, 1v1
THREAD_VARS = ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS", "NUMEXPR_NUM_THREADS",
               "VECLIB_MAXIMUM_THREADS")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--json", action="store_true", help="print one JSON object instead of a table")
    parser.add_argument("--repeats", type=int, default=5, help="repeats per figure; the median is reported (default 5)")
    parser.add_argument("--seconds", type=float, default=0.3, help="least time stepped per repeat (default 0.3)")
    parser.add_argument("--reference", metavar="DIR", help="the folder of the thesis author's volleybot.py "
                        "(jbakams/slimebot-volleyball's 1_vs_1/environments or 1_vs_1): one game of it beside gym.make's")
    parser.add_argument("--old", metavar="DIR", help="a source checkout of another commit: its core and gym.make game "
                        "measured beside this code's")


def main(args: argparse.Namespace) -> int:
    if args.repeats < 1:
        raise UserInputError(f"--repeats must be >= 1, got {args.repeats}")
    if args.seconds <= 0:
        raise UserInputError(f"--seconds must be > 0, got {args.seconds}")
    reference = _reference_file(args.reference) if args.reference else None
    old = Path(args.old).resolve() if args.old else None
    if old is not None and not (old / "envs" / "core.py").is_file():
        raise UserInputError(f"--old {args.old}: no envs/core.py there (a source checkout of slimebot)")
    result = _run_child(args.repeats, args.seconds, reference)
    if old is not None:
        result["old"] = {"source": str(old), **_run_child(args.repeats, args.seconds, None, old=old)}
    if args.json:
        print(json.dumps(result))
    else:
        print(_table(result))
    return 0


def _reference_file(folder: str) -> Path:
    """The author's volleybot.py in ``folder`` (or its environments/ subfolder)."""
    for candidate in (Path(folder) / "volleybot.py", Path(folder) / "environments" / "volleybot.py"):
        if candidate.is_file():
            return candidate.resolve()
    raise UserInputError(f"--reference {folder}: no volleybot.py there or in its environments/ folder")


def _run_child(repeats: int, seconds: float, reference: Path | None, old: Path | None = None) -> dict:
    """Measure in a fresh process with one thread per numpy backend, pinned to one CPU.

    ``old``: the process imports slimebot from that source checkout (first on its path) and
    measures only the core at :data:`OLD_SIZES` and the gym.make game.
    """
    env = dict(os.environ, **{name: "1" for name in THREAD_VARS})
    what = "old" if old is not None else str(reference or "")
    command = [sys.executable, str(Path(__file__).resolve()), "--child", str(repeats), str(seconds), what]
    if old is not None:
        env["PYTHONPATH"] = os.pathsep.join([str(old), *filter(None, [env.get("PYTHONPATH")])])
    done = subprocess.run(command, env=env, capture_output=True, text=True, check=False)
    if done.returncode != 0:
        raise RuntimeError(f"the benchmark process failed (exit {done.returncode}):\n{done.stderr}")
    return json.loads(done.stdout)


def _median_rate(step, n_games: int, repeats: int, seconds: float) -> float:
    """Median game steps per second of ``step()``, which steps ``n_games`` games once."""
    for _ in range(20):  # warm-up: caches, first allocations
        step()
    rates = []
    for _ in range(repeats):
        steps, start = 0, time.perf_counter()
        while True:
            for _ in range(10):
                step()
            steps += 10
            elapsed = time.perf_counter() - start
            if elapsed >= seconds:
                break
        rates.append(n_games * steps / elapsed)
    return statistics.median(rates)


def _measure(mode: str, n_games: int, repeats: int, seconds: float) -> float:
    """Median game steps per second of ``n_games`` games, random buttons drawn each step."""
    import numpy as np

    from slimebot.envs.actions import random_buttons
    from slimebot.envs.core import GameConfig, SlimeVolleyCore

    core = SlimeVolleyCore(n_games, GameConfig(mode=mode), seed=0)
    rng = np.random.default_rng(0)
    shape = (n_games, core.n_players)
    return _median_rate(lambda: core.step(random_buttons(rng, shape)), n_games, repeats, seconds)


def _measure_gymnasium(vectorization: str, n_games: int, repeats: int, seconds: float) -> float:
    """Median game steps per second of ``make_vec("SlimebotVolley-v0")`` in a vectorization mode."""
    import gymnasium
    import numpy as np

    from slimebot.envs import ENV_ID
    from slimebot.envs.actions import random_buttons

    # the agent presses random buttons each step (measured so since the first figures)
    env = gymnasium.make_vec(ENV_ID, num_envs=n_games, vectorization_mode=vectorization, action_space="multibinary")
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    rate = _median_rate(lambda: env.step(random_buttons(rng, (n_games,))), n_games, repeats, seconds)
    env.close()
    return rate


def _one_game_stepper(env, reset):
    """One step of one game with a random action; ``reset`` starts the next episode when one ends."""
    def step() -> None:
        done = env.step(env.action_space.sample())[2:-1]
        if any(done):
            reset()
    return step


def _gym_make_stepper():
    """``gym.make("SlimebotVolley-v0")``, one game, the agent's random actions (``action_space.sample()``)."""
    import gymnasium

    from slimebot.envs import ENV_ID

    env = gymnasium.make(ENV_ID)
    env.reset(seed=0)
    env.action_space.seed(0)
    return _one_game_stepper(env, env.reset)


def _reference_stepper(path: Path):
    """The author's ``VolleyBotEnv`` (full depth), stepped with ``action_space.sample()`` as the
    agent's action; its own random opponent (the same call) plays the left side."""
    import importlib.util
    import types

    import numpy as np

    class Space:
        def __init__(self, *args, **kwargs):
            self.rng = np.random.default_rng(0)

    class MultiBinary(Space):  # what gym's MultiBinary.sample does
        def __init__(self, n):
            super().__init__()
            self.n = n

        def sample(self):
            return self.rng.integers(0, 2, size=self.n, dtype=np.int8)

    gym: Any = types.ModuleType("gym")  # a stand-in the reference imports, with what it reads of gym
    gym.Env = type("Env", (), {})
    gym.spaces = types.ModuleType("gym.spaces")
    gym.spaces.MultiBinary, gym.spaces.Discrete, gym.spaces.Box = MultiBinary, Space, Space
    gym.utils = types.ModuleType("gym.utils")
    gym.utils.seeding = types.ModuleType("gym.utils.seeding")
    gym.utils.seeding.np_random = lambda seed=None: (np.random.default_rng(seed), seed)
    gym.envs = types.ModuleType("gym.envs")
    gym.envs.registration = types.ModuleType("gym.envs.registration")
    gym.envs.registration.register = lambda *args, **kwargs: None
    stubs = {"gym": gym, "gym.spaces": gym.spaces, "gym.utils": gym.utils, "gym.utils.seeding": gym.utils.seeding,
             "gym.envs": gym.envs, "gym.envs.registration": gym.envs.registration, "cv2": types.ModuleType("cv2")}
    saved = {name: sys.modules.get(name) for name in stubs}
    sys.modules.update(stubs)
    try:
        spec = importlib.util.spec_from_file_location("reference_volleybot", path)
        if spec is None or spec.loader is None:
            raise UserInputError(f"--reference: {path} cannot be loaded as a Python module")
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
    finally:
        for name, value in saved.items():
            if value is None:
                sys.modules.pop(name, None)
            else:
                sys.modules[name] = value
    np.random.seed(0)  # its serves draw from numpy's global generator
    env = module.VolleyBotEnv(training=True)
    env.reset()
    return _one_game_stepper(env, env.reset)


def _alternating_rates(steppers: dict, repeats: int, seconds: float) -> dict:
    """Median steps per second of each one-game stepper, their repeats taken in turn."""
    rates: dict = {name: [] for name in steppers}
    for _ in range(repeats):
        for name, step in steppers.items():
            rates[name].append(_median_rate(step, 1, 1, seconds))
    return {name: round(statistics.median(r)) for name, r in rates.items()}


def _child(repeats: int, seconds: float, what: str) -> dict:
    cpu = None
    if hasattr(os, "sched_setaffinity"):
        cpu = min(os.sched_getaffinity(0))
        os.sched_setaffinity(0, {cpu})
    load_before = os.getloadavg()[0]
    if what == "old":
        result = {"env_steps_per_s": {str(n): round(_measure("1v1", n, repeats, seconds)) for n in OLD_SIZES},
                  **_alternating_rates({"gym_make": _gym_make_stepper()}, repeats, seconds)}
    else:
        figures = {mode: {str(n): round(_measure(mode, n, repeats, seconds)) for n in SIZES} for mode in MODES}
        gymnasium = {v: {str(n): round(_measure_gymnasium(v, n, repeats, seconds)) for n in GYMNASIUM_SIZES}
                     for v in GYMNASIUM_MODES}
        result = {"env_steps_per_s": figures["1v1"], "2v2": figures["2v2"], "gymnasium": gymnasium}
        if what:
            steppers = {"gym_make": _gym_make_stepper(), "reference": _reference_stepper(Path(what))}
            result["one_game"] = _alternating_rates(steppers, repeats, seconds)
    # other processes on the machine slow the measurement down: say how busy it was
    load = round(max(load_before, os.getloadavg()[0]), 2)
    return {**result, "cpu": cpu, "repeats": repeats, "seconds_per_repeat": seconds, "load_avg_1min": load,
            "cpus": os.cpu_count()}


def _table(result: dict) -> str:
    lines = [
        "slimebot bench env: game steps per second (every player acting, random buttons drawn each step)",
        f"one process, one thread, pinned to CPU {result['cpu']}; median of {result['repeats']} repeats "
        f"of >= {result['seconds_per_repeat']:g} s; load average {result['load_avg_1min']:g} on {result['cpus']} CPUs"
        + (" (busy: figures are low)" if result["load_avg_1min"] > result["cpus"] else ""),
        "",
        f"{'games':>6} {'1v1':>12} {'2v2':>12}",
    ]
    for n in SIZES:
        lines.append(f"{n:>6} {result['env_steps_per_s'][str(n)]:>12,} {result['2v2'][str(n)]:>12,}")
    at_256 = result["env_steps_per_s"]["256"]
    verdict = "met" if at_256 >= TARGET else f"not met ({at_256 / TARGET:.0%} of it)"
    lines += ["", f"target: {TARGET:,} game steps/s at N = 256 (1v1): {verdict}", "",
              'gymnasium: make_vec("SlimebotVolley-v0", num_envs=N), 1v1, the agent\'s random buttons drawn each step',
              f"{'games':>6} {'vector_entry_point':>20} {'sync':>12}"]
    gym_figures = result["gymnasium"]
    for n in GYMNASIUM_SIZES:
        lines.append(f"{n:>6} {gym_figures['vector_entry_point'][str(n)]:>20,} {gym_figures['sync'][str(n)]:>12,}")
    old = result.get("old")
    if "one_game" in result or old:
        lines += ["", "one game at a time, random actions (steps/s; the reference's and ours taken in turn):"]
        if "one_game" in result:
            ours, reference = result["one_game"]["gym_make"], result["one_game"]["reference"]
            lines += [f"  gym.make(\"SlimebotVolley-v0\") {ours:>12,}",
                      f"  the author's volleybot.py      {reference:>12,}   (ours / reference: {ours / reference:.2f})"]
        if old:
            lines.append(f"  gym.make, old code             {old['gym_make']:>12,}")
    if old:
        lines += ["", f"the core, 1v1, this code against {old['source']} (load average {old['load_avg_1min']:g} there):",
                  f"{'games':>6} {'this':>12} {'old':>12} {'ratio':>7}"]
        for n in OLD_SIZES:
            new_rate, old_rate = result["env_steps_per_s"][str(n)], old["env_steps_per_s"][str(n)]
            lines.append(f"{n:>6} {new_rate:>12,} {old_rate:>12,} {new_rate / old_rate:>7.2f}")
    return "\n".join(lines)


if __name__ == "__main__":
    if len(sys.argv) == 5 and sys.argv[1] == "--child":
        print(json.dumps(_child(int(sys.argv[2]), float(sys.argv[3]), sys.argv[4])))
    else:
        print("usage: slimebot bench env [--json]", file=sys.stderr)
        raise SystemExit(2)
