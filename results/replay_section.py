"""The report's optional replays: a short video and 3D scene of each job's final model(s).

``slimebot figures ... --replays`` plays, for every job of the sweep that has final models,
``--replay-steps`` steps against the job's newest champion at the depth the job ended
at, and links the video and the ``.mcap`` scene from the report. Off by default: it
plays every job.

Playing needs torch and the trained models, which ``results/`` never imports; each replay
runs as its own ``slimebot replay`` process (``agents/replay_cli.py``), so a job whose
replay fails is reported in the section and the other jobs and figures go on.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
from pathlib import Path

from slimebot.results.loaders import Sweep, job_dirs
from slimebot.results.report import ReportSection
from slimebot.runlog.errors import UserInputError
from slimebot.runlog.format import FINAL_DIR

FINAL_MODELS = (("learner.zip",), ("teammate-1.zip", "teammate-2.zip"))  # 1v1, 2v2
REPLAY_DIR = "replays"
DEFAULT_STEPS = 300  # 10 seconds of play
TIMEOUT_S = 600


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--replays", action="store_true",
                        help="add a short replay (video and 3D scene) of each job's final model(s) to the report "
                             "(off by default: it plays every job)")
    parser.add_argument("--replay-steps", type=int, default=DEFAULT_STEPS, metavar="S",
                        help=f"steps in each replay (default: {DEFAULT_STEPS}, 10 s of play)")


def has_final_models(job_dir: Path) -> bool:
    return any(all((job_dir / FINAL_DIR / name).is_file() for name in names) for names in FINAL_MODELS)


def sections(args: argparse.Namespace, sweep: Sweep, out_dir: Path) -> list[ReportSection]:
    if not getattr(args, "replays", False):
        return []
    if args.replay_steps < 1:
        raise UserInputError(f"--replay-steps must be at least 1, got {args.replay_steps}")
    replay_dir = Path(out_dir) / REPLAY_DIR
    lines, skipped = [], []
    for job_dir in job_dirs(sweep.path):
        if not has_final_models(job_dir):
            skipped.append(job_dir.name)
            continue
        lines.append(replay_job(job_dir, replay_dir, args.replay_steps))
    if skipped:
        lines.append(f"- no final models yet (unfinished): {', '.join(f'`{name}`' for name in skipped)}")
    intro = (f"The final model(s) of each job (right, warm colours) against the job's newest champion (left, blue), "
             f"{args.replay_steps} steps at the depth the job ended at. Each `.mcap` opens in Foxglove Studio "
             f"(a 3D panel plays it; see docs/replays.md in slimebot's repository).")
    return [ReportSection("Replays", "\n".join([intro, "", *lines]))]


def replay_job(job_dir: Path, replay_dir: Path, steps: int) -> str:
    """Run ``slimebot replay`` for one job; returns the report's line for it."""
    video = replay_dir / f"{job_dir.name}.mp4"
    command = [sys.executable, "-m", "slimebot.orchestrator.cli", "replay", str(job_dir), "--out", str(video),
               "--max-steps", str(steps)]
    try:
        done = subprocess.run(command, capture_output=True, text=True, timeout=TIMEOUT_S)
    except subprocess.TimeoutExpired:
        return f"- `{job_dir.name}`: replay did not finish within {TIMEOUT_S} s"
    if done.returncode != 0:
        why = (done.stderr.strip().splitlines() or ["(no message)"])[-1]
        return f"- `{job_dir.name}`: replay failed: {why}"
    written = video if video.is_file() else video.with_suffix(".gif")  # a GIF where there is no ffmpeg
    scene = video.with_suffix(".mcap")
    rel = f"{REPLAY_DIR}/{written.name}"
    player = (f'<video src="{rel}" controls width="480"></video>' if written.suffix == ".mp4"
              else f"![{job_dir.name}]({rel})")
    summary = next((l for l in done.stdout.splitlines() if " vs " in l), "").strip()
    return f"- `{job_dir.name}`: [video]({rel}) · [3D scene]({REPLAY_DIR}/{scene.name}) — {summary}\n\n  {player}"
