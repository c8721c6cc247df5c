"""Where a job's wall time went, from its log: ``python tools/phase_times.py JOB_DIR [JOB_DIR ...]``.

For each job folder, the wall seconds of its rollouts, of each learner's updates and of its
evaluations, as the job logged them (``/ppo/update``'s ``wall.collect_s`` and ``wall.train_s``,
``/eval``'s ``wall.seconds``; docs/log-format.md), against the job's own span (from its first
record's log time to its last). A rollout is counted once although each learner's record
repeats its time. What the phases leave of the span is the rest: logging, checkpoints,
champions. Records are stamped as the log writes them, not when their phase began, so over a
job of a few seconds the rest means nothing (it can be negative); over a real job it is small.
"""

from __future__ import annotations

import sys
from collections import defaultdict
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))   # this checkout's slimebot

from slimebot.runlog.format import EVAL, LOG_DIR, UPDATE, read_log_dir  # noqa: E402


def phase_times(job_dir: Path) -> dict[str, float]:
    """``span``, ``rollouts``, ``update:<learner>`` for each learner, ``evaluations`` (wall seconds)."""
    first = last = None
    rollouts, evaluations = 0.0, 0.0
    updates: dict[str, float] = defaultdict(float)
    seen_steps: set[int] = set()
    for record in read_log_dir(job_dir / LOG_DIR):
        first = record.log_time_ns if first is None else first
        last = record.log_time_ns
        wall = record.payload.get("wall", {})
        if record.topic == UPDATE:
            updates[record.payload["agent"]] += wall["train_s"]
            if record.payload["step"] not in seen_steps:
                seen_steps.add(record.payload["step"])
                rollouts += wall["collect_s"]
        elif record.topic == EVAL:
            evaluations += wall["seconds"]
    if first is None:
        raise SystemExit(f"{job_dir}: no log records")
    return {"span": (last - first) / 1e9, "rollouts": rollouts,
            **{f"update:{name}": s for name, s in sorted(updates.items())}, "evaluations": evaluations}


def main(argv: list[str]) -> int:
    if not argv:
        print(__doc__.strip().splitlines()[0], file=sys.stderr)
        return 2
    for job_dir in map(Path, argv):
        times = phase_times(job_dir)
        span = times.pop("span")
        shown = ", ".join(f"{name} {s:,.0f} s ({s / span:.0%})" for name, s in times.items())
        print(f"{job_dir.name}: span {span:,.0f} s; {shown}; rest {span - sum(times.values()):,.0f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
