"""A small real job function for testing the queue's mechanics without the trainer.

It does what the trainer does, in miniature: it advances a deterministic computation one
step at a time, logs every step to an open log segment, and at each checkpoint closes the
segment (rename) and saves its state (atomic replace), so that a crash loses only the
open segment and a resume continues from the checkpoint. SIGTERM/SIGINT: checkpoint,
return "interrupted". ``fail_on_attempt``: raise on the given attempts (an error path).
``pause_on_first_start``: on its first start, stop the process (SIGSTOP) before its own
signal handlers are in place, as a job is while it is being built.

The tests in this file check the job function itself; the queue tests use it.
"""

from __future__ import annotations

import hashlib
import json
import os
import signal
import time
from pathlib import Path


def _checkpoint(out_dir: Path, state: dict, open_lines: list[str]) -> None:
    log_dir = out_dir / "log"
    segment = log_dir / f"segment-{state['segments'] + 1:05d}.txt"
    part = Path(str(segment) + ".part")
    part.write_text("".join(open_lines))
    os.replace(part, segment)
    state["segments"] += 1
    tmp = out_dir / "checkpoint.json.tmp"
    tmp.write_text(json.dumps(state))
    os.replace(tmp, out_dir / "checkpoint.json")


def step_job(config: dict, out_dir: Path, job_id: str, on_progress) -> str:
    out_dir = Path(out_dir)
    (out_dir / "log").mkdir(parents=True, exist_ok=True)
    attempts_file = out_dir / "attempts.txt"
    attempt = int(attempts_file.read_text()) + 1 if attempts_file.exists() else 1
    attempts_file.write_text(str(attempt))
    if attempt in config.get("fail_on_attempt", []):
        raise RuntimeError(f"planned failure of {job_id} on attempt {attempt}")
    checkpoint = out_dir / "checkpoint.json"
    state = json.loads(checkpoint.read_text()) if checkpoint.exists() else {"step": 0, "value": config["seed"], "segments": 0}
    for stale in (out_dir / "log").glob("*.part"):
        stale.unlink()
    if attempt == 1 and config.get("pause_on_first_start"):
        os.kill(os.getpid(), signal.SIGSTOP)
    stop = []
    previous = {s: signal.signal(s, lambda signum, frame: stop.append(signum)) for s in (signal.SIGTERM, signal.SIGINT)}
    try:
        open_lines: list[str] = []
        total = config["total_steps"]
        while state["step"] < total:
            state["value"] = int(hashlib.sha256(str(state["value"]).encode()).hexdigest()[:12], 16)
            state["step"] += 1
            open_lines.append(f"{state['step']} {state['value']}\n")
            time.sleep(config.get("step_seconds", 0.0))
            at_checkpoint = state["step"] % config["checkpoint_every"] == 0 or state["step"] == total
            if at_checkpoint:
                _checkpoint(out_dir, state, open_lines)
                open_lines = []
            on_progress({"steps_done": state["step"], "steps_total": total, "depth": state["step"] / total,
                         "checkpoint_step": state["step"] if at_checkpoint else None,
                         "steps_per_s": None, "last_eval_length": None, "champion_generation": None})
            if stop:
                if open_lines:
                    _checkpoint(out_dir, state, open_lines)
                return "interrupted"
        (out_dir / "final.txt").write_text(str(state["value"]))
        return "done"
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)


def logged_steps(out_dir: Path) -> list[int]:
    """Every step in the closed log segments, in order."""
    steps = []
    for segment in sorted((Path(out_dir) / "log").glob("segment-*.txt")):
        steps += [int(line.split()[0]) for line in segment.read_text().splitlines()]
    return steps


def test_step_job_resumes_from_its_checkpoint(tmp_path):
    config = {"seed": 1, "total_steps": 25, "checkpoint_every": 10}
    reports = []
    assert step_job(config, tmp_path / "a", "a", reports.append) == "done"
    assert logged_steps(tmp_path / "a") == list(range(1, 26))
    assert reports[-1]["steps_done"] == 25

    # Interrupt the same job after its first checkpoint, then resume it.
    def interrupt_at_12(progress):
        if progress["steps_done"] == 12:
            os.kill(os.getpid(), signal.SIGTERM)

    assert step_job(config, tmp_path / "b", "b", interrupt_at_12) == "interrupted"
    assert logged_steps(tmp_path / "b") == list(range(1, 13))
    assert step_job(config, tmp_path / "b", "b", lambda p: None) == "done"
    assert logged_steps(tmp_path / "b") == list(range(1, 26))
    assert (tmp_path / "b" / "final.txt").read_text() == (tmp_path / "a" / "final.txt").read_text()
