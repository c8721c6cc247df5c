"""``slimebot bench train [--json]``: training steps per second of each PPO preset, on one core.

For each preset, a real job (the trainer of :mod:`agents.job`, logging included) plays at
depth 0 against a champion (a frozen copy of the learner, so the opponent costs its
forward pass as in a real run), with one torch thread:

- ``steps_per_s``: game steps per CPU second of rollouts plus PPO updates, after one
  warm-up rollout. CPU seconds of this process (one torch thread, so one core) rather than
  wall seconds, because the machines this runs on are shared: with the core to itself the
  two agree; ``wall_steps_per_s`` is the wall-clock figure;
- ``steps_per_s_with_eval``: the same with the recipe's evaluation added at its
  frequency (every 100,000 steps, 100 episodes in 1v1, 30 in 2v2): one evaluation is
  timed, and its time is charged per 100,000 steps.

1v1 runs each preset; 2v2 (two PPO teammates updated after every rollout) runs each too,
under the key ``"2v2"``. Evaluation cost depends on how long episodes last; here the
learners are untrained, so this is its cost at the start of training.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path
from typing import Any

from agents.config import PRESETS, JobConfig

MIN_BENCH_STEPS = 16_384  # game steps timed per preset (whole rollouts, at least this many)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--json", action="store_true", help="print the figures as one JSON object")
    parser.add_argument("--presets", nargs="+", default=list(PRESETS), choices=list(PRESETS), help="presets to measure")
    parser.add_argument("--modes", nargs="+", default=["1v1", "2v2"], choices=["1v1", "2v2"], help="modes to measure")


def bench_preset(mode: str, preset: str, min_steps: int = MIN_BENCH_STEPS) -> dict[str, Any]:
    from agents.job import Job
    from agents.learners import frozen_copy
    from runlog.format import RunLog

    config = JobConfig.from_dict({"name": f"bench-{mode}-{preset}", "mode": mode, "total_steps": 10**9,
                                  "ppo": {"preset": preset}})
    with tempfile.TemporaryDirectory() as tmp:
        job = Job(config, Path(tmp), "bench")
        job.log = RunLog(Path(tmp) / "log", "bench", {"config": config.to_dict(), "versions": {}})
        job.opponent.policies = [frozen_copy(l.policy) for l in job.learners]
        job._rollout_and_update()  # warm-up
        rollouts = max(1, -(-min_steps // config.steps_per_rollout))
        start_steps, t0, c0 = job.counters.steps_done, time.perf_counter(), time.process_time()
        for _ in range(rollouts):
            job._rollout_and_update()
        train_wall, train_s = time.perf_counter() - t0, time.process_time() - c0
        steps = job.counters.steps_done - start_steps
        t1, c1 = time.perf_counter(), time.process_time()
        result = job._evaluate()
        eval_wall, eval_s = time.perf_counter() - t1, time.process_time() - c1
        job.log.abandon()
    per_eval = config.curriculum.eval_every
    return {
        "steps_per_s": steps / train_s,
        "steps_per_s_with_eval": per_eval / (per_eval * train_s / steps + eval_s),
        "eval_s": eval_s,
        "wall_steps_per_s": steps / train_wall,
        "wall_steps_per_s_with_eval": per_eval / (per_eval * train_wall / steps + eval_wall),
        "eval_episodes": config.curriculum.eval_episodes,
        "eval_mean_length": result.mean_length,
        "n_games": config.env.n_games,
        "steps_per_rollout": config.steps_per_rollout,
    }


def main(args: argparse.Namespace) -> int:
    import torch

    torch.set_num_threads(1)
    figures: dict[str, Any] = {}
    for mode in args.modes:
        for preset in args.presets:
            result = bench_preset(mode, preset)
            (figures if mode == "1v1" else figures.setdefault("2v2", {}))[preset] = result
            if not args.json:
                print(f"{mode} {preset:<9} {result['n_games']:>3} games: {result['steps_per_s']:>9,.0f} steps/s training, "
                      f"{result['steps_per_s_with_eval']:>9,.0f} with evaluation "
                      f"({result['eval_episodes']} episodes in {result['eval_s']:.2f} s per {100_000:,} steps)", flush=True)
    if args.json:
        print(json.dumps(figures, indent=2))
    return 0
