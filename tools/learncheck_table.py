"""The learning-check table: which seeds leave random play, and at which step.

For every job of the learning-check sweeps under ``--results`` (``sweeps/learncheck-*.toml``:
1v1 at a fixed depth, one preset and action space per group of seeds), the first
evaluation whose mean episode length exceeds ``--length`` (default 1,000; random play lasts
about 430 steps) is the step at which the seed *left random play*. A job that ended without
one is censored at its last step; a job still running is counted as undecided.

    python tools/learncheck_table.py --results ~/runs-learncheck            # markdown tables
    python tools/learncheck_table.py --results ~/runs-learncheck --stop-passed

``--stop-passed`` watches the queues instead, every 20 seconds, and cancels each running
job whose last evaluation has passed ``--length`` (it checkpoints and stops: its question is
answered, and its core goes to the next seed). It returns when no job is pending or running.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from slimebot.orchestrator.queue import QUEUE_FILENAME, JobQueue  # noqa: E402
from slimebot.results.jobfacts import first_eval_reaching  # noqa: E402
from slimebot.results.loaders import find_sweeps, load_sweep  # noqa: E402
from slimebot.runlog.format import EVAL  # noqa: E402

GROUP_KEYS = ("ppo.preset", "env.action_space", "curriculum.init_depth")


def job_rows(results: Path, length: float) -> pd.DataFrame:
    """One row per job: its group, seed, steps done, state and the step it passed ``length``."""
    rows = []
    for sweep_dir in find_sweeps(results):
        sweep = load_sweep(sweep_dir, topics=[EVAL])
        with JobQueue(sweep_dir / QUEUE_FILENAME) as queue:
            states = {row.id: row.state for row in queue.jobs()}
        for job in sweep.jobs.to_dict("records"):
            config = sweep.configs[job["job_id"]]
            evals = sweep.job_topic(EVAL, job["job_id"])
            flat = {"ppo.preset": config["ppo"]["preset"], "env.action_space": config["env"]["action_space"],
                    "curriculum.init_depth": config["curriculum"]["init_depth"]}
            rows.append({
                "sweep": sweep.name, **flat, "seed": config["seed"], "job_id": job["job_id"],
                "state": states.get(job["job_id"], "?"), "steps_done": int(job["steps_done"]),
                "budget": int(config["total_steps"]),
                "first_eval": float(evals["mean_length"].iloc[0]) if len(evals) else np.nan,
                "best_eval": float(evals["mean_length"].max()) if len(evals) else np.nan,
                "left_at": first_eval_reaching(evals, length),
            })
    return pd.DataFrame(rows).sort_values([*GROUP_KEYS, "seed"], ignore_index=True)


def summary(rows: pd.DataFrame, length: float) -> str:
    """One line per group: how many seeds left random play, at which steps, and how many are undecided."""
    lines = [f"| preset | action space | depth | seeds | left random play (eval > {length:g}) | at step (median, range) | undecided |",
             "|---|---|---:|---:|---|---|---:|"]
    for (preset, space, depth), group in rows.groupby(list(GROUP_KEYS), sort=True):
        left = group["left_at"].dropna()
        undecided = int((group["left_at"].isna() & group["state"].isin(["pending", "running"])).sum())
        decided = len(group) - undecided
        budget = int(group["budget"].max())
        steps = (f"{left.median() / 1e6:.2f}M ({left.min() / 1e6:.2f}M-{left.max() / 1e6:.2f}M)" if len(left) else "-")
        lines.append(f"| {preset} | {space} | {depth:g} | {len(group)} | {len(left)} of {decided} within "
                     f"{budget / 1e6:g}M | {steps} | {undecided} |")
    return "\n".join(lines)


def per_job(rows: pd.DataFrame) -> str:
    lines = ["| preset | action space | seed | state | steps done | first eval | best eval | left random play at |",
             "|---|---|---:|---|---:|---:|---:|---:|"]
    for r in rows.to_dict("records"):
        left = f"{r['left_at'] / 1e6:.2f}M" if not np.isnan(r["left_at"]) else "-"
        lines.append(f"| {r['ppo.preset']} | {r['env.action_space']} | {r['seed']} | {r['state']} | "
                     f"{r['steps_done'] / 1e6:.2f}M | {r['first_eval']:.0f} | {r['best_eval']:.0f} | {left} |")
    return "\n".join(lines)


def stop_passed(results: Path, length: float, every_s: float = 20.0) -> None:
    """Cancel each running job whose last evaluation passed ``length``, until none is left."""
    while True:
        live = 0
        for sweep_dir in find_sweeps(results):
            with JobQueue(sweep_dir / QUEUE_FILENAME) as queue:
                rows = queue.jobs()
                passed = [r.id for r in rows if r.state == "running" and (r.last_eval_length or 0) > length]
                if passed:
                    queue.cancel(passed)
                    for job_id in passed:
                        print(f"{time.strftime('%H:%M:%S')} {sweep_dir.name}/{job_id}: evaluation passed {length:g}; cancelled", flush=True)
                live += sum(r.state in ("pending", "running") for r in rows) - len(passed)
        if live == 0:
            return
        time.sleep(every_s)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--results", type=Path, required=True, help="folder holding the learning-check sweeps")
    parser.add_argument("--length", type=float, default=1000.0, help="mean evaluation length that counts as leaving random play")
    parser.add_argument("--stop-passed", action="store_true", help="cancel running jobs that passed --length, until none is left")
    args = parser.parse_args()
    if args.stop_passed:
        stop_passed(args.results, args.length)
        return 0
    rows = job_rows(args.results, args.length)
    print(summary(rows, args.length))
    print()
    print(per_job(rows))
    return 0


if __name__ == "__main__":
    sys.exit(main())
