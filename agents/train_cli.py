"""``slimebot train JOB.toml [KEY=VALUE ...] --out DIR``: run (or resume) one training job in the foreground.

``KEY=VALUE`` sets any job key as the file would (``ppo.learning_rate=3e-4 seed=4``; the
value read as TOML, a bare word as a string), validated with the file.

Running the same command again on the same ``--out`` resumes from the newest checkpoint;
on a finished job it only prints the result. Ctrl-C (or SIGTERM) writes a checkpoint
first, then exits with 130 (143 for SIGTERM).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from slimebot.agents.config import JobConfig
from slimebot.agents.portable_floats import pin_this_process
from slimebot.agents.progress import ProgressLine
from slimebot.runlog.config_keys import parse_overrides

EXIT_CODES = {"SIGINT": 130, "SIGTERM": 143}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("job", type=Path, help="the job's TOML file")
    parser.add_argument("overrides", nargs="*", metavar="KEY=VALUE",
                        help="set a job key as the file would, e.g. ppo.learning_rate=3e-4 seed=4 "
                             "(dotted keys; values as TOML, a bare word a string)")
    parser.add_argument("--out", type=Path, required=True, help="the job's folder (created; resumed if it holds checkpoints)")
    parser.add_argument("--job-id", default=None, help="the id recorded in the logs (default: the --out folder's name)")
    parser.add_argument("--quiet", action="store_true", help="no progress line")


def main(args: argparse.Namespace) -> int:
    config = JobConfig.load(args.job, parse_overrides(args.overrides))  # bad input fails here, before any work
    if config.portable_floats:
        pin_this_process()  # read when torch loads, so before the import below
    from slimebot.agents.job import JobInterrupted, run_job  # torch is imported only once the config is good

    progress = None if args.quiet else ProgressLine(sys.stderr, steps_total=config.planned_steps)
    try:
        result = run_job(config, args.out, job_id=args.job_id, on_progress=progress)
    except JobInterrupted as stop:
        if progress:
            progress.close()
        print(f"slimebot train: {stop}; run the same command again to resume", file=sys.stderr)
        return EXIT_CODES.get(stop.signal_name, 1)
    if progress:
        progress.close()
    resumed = "" if result.resumed_from_step is None else f" (resumed from step {result.resumed_from_step:,})"
    eval_length = "-" if result.last_eval_length is None else f"{result.last_eval_length:.0f}"
    print(f"{config.name}: {result.steps_done:,} steps{resumed}, depth {result.depth:g}, "
          f"champion generation {result.champion_generation}, last eval length {eval_length}")
    for name, path in result.final_models.items():
        print(f"  {name}: {path}")
    return 0
