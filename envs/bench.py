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

``--json`` prints one JSON object: ``{"env_steps_per_s": {"1": ..., "64": ..., "256":
..., "1024": ...}, "2v2": {...}, "gymnasium": {"vector_entry_point": {"64": ..., "256":
...}, "sync": {...}}, "cpu": ..., "load_avg_1min": ..., ...}``; ``env_steps_per_s`` is
1v1. The load average is there because other processes on the machine lower the figures.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time

from slimebot.runlog.errors import UserInputError
from slimebot.runlog.game import MODES

SIZES = (1, 64, 256, 1024)
GYMNASIUM_SIZES = (64, 256)
GYMNASIUM_MODES = ("vector_entry_point", "sync")
TARGET = 1_000_000  # game steps/s at N = 256, 1v1
THREAD_VARS = ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS", "NUMEXPR_NUM_THREADS",
               "VECLIB_MAXIMUM_THREADS")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--json", action="store_true", help="print one JSON object instead of a table")
    parser.add_argument("--repeats", type=int, default=5, help="repeats per figure; the median is reported (default 5)")
    parser.add_argument("--seconds", type=float, default=0.3, help="least time stepped per repeat (default 0.3)")


def main(args: argparse.Namespace) -> int:
    if args.repeats < 1:
        raise UserInputError(f"--repeats must be >= 1, got {args.repeats}")
    if args.seconds <= 0:
        raise UserInputError(f"--seconds must be > 0, got {args.seconds}")
    result = _run_child(args.repeats, args.seconds)
    if args.json:
        print(json.dumps(result))
    else:
        print(_table(result))
    return 0


def _run_child(repeats: int, seconds: float) -> dict:
    """Measure in a fresh process with one thread per numpy backend, pinned to one CPU."""
    env = dict(os.environ, **{name: "1" for name in THREAD_VARS})
    command = [sys.executable, "-m", "slimebot.envs.bench", "--child", str(repeats), str(seconds)]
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

    env = gymnasium.make_vec(ENV_ID, num_envs=n_games, vectorization_mode=vectorization)
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    rate = _median_rate(lambda: env.step(random_buttons(rng, (n_games,))), n_games, repeats, seconds)
    env.close()
    return rate


def _child(repeats: int, seconds: float) -> dict:
    cpu = None
    if hasattr(os, "sched_setaffinity"):
        cpu = min(os.sched_getaffinity(0))
        os.sched_setaffinity(0, {cpu})
    load_before = os.getloadavg()[0]
    figures = {mode: {str(n): round(_measure(mode, n, repeats, seconds)) for n in SIZES} for mode in MODES}
    gymnasium = {v: {str(n): round(_measure_gymnasium(v, n, repeats, seconds)) for n in GYMNASIUM_SIZES}
                 for v in GYMNASIUM_MODES}
    # other processes on the machine slow the measurement down: say how busy it was
    load = round(max(load_before, os.getloadavg()[0]), 2)
    return {"env_steps_per_s": figures["1v1"], "2v2": figures["2v2"], "gymnasium": gymnasium, "cpu": cpu,
            "repeats": repeats, "seconds_per_repeat": seconds, "load_avg_1min": load, "cpus": os.cpu_count()}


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
    return "\n".join(lines)


if __name__ == "__main__":
    if len(sys.argv) == 4 and sys.argv[1] == "--child":
        print(json.dumps(_child(int(sys.argv[2]), float(sys.argv[3]))))
    else:
        print("usage: slimebot bench env [--json]", file=sys.stderr)
        raise SystemExit(2)
