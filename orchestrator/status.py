"""What a sweep's jobs are doing: one status dict per job, the totals, and their text form.

Used by ``slimebot sweep status`` and by the live progress of ``slimebot sweep run``.
Everything comes from the queue (the workers keep each job's progress there); a job that
has not reported yet shows its total steps from its config.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

from slimebot.orchestrator.queue import QUEUE_FILENAME, STATES, JobRow
from slimebot.runlog.config_keys import planned_steps
from slimebot.runlog.duration import clock
from slimebot.runlog.format import holds_queue, sweep_dirs, sweep_name_hint

STALE_RATE_S = 120.0  # a running job's steps/s older than this is not used for ETAs


def find_sweeps(results: Path, sweep: str | None = None) -> list[Path]:
    """The sweep folders (each holding a queue) under ``results``, or ``results`` itself:
    :func:`~slimebot.runlog.format.sweep_dirs`, those holding a queue."""
    results = Path(results)
    found = sweep_dirs(results, sweep, holds=holds_queue)
    if not found:
        what = f"sweep {sweep!r}" if sweep else "sweep"
        hint = sweep_name_hint(results, sweep, holds_queue) if sweep else ""
        raise FileNotFoundError(f"no {what} under {results}{hint} (a sweep folder holds {QUEUE_FILENAME}; "
                                "'slimebot sweep run SWEEP.toml --results DIR' makes one)")
    return found


def job_status(row: JobRow, now: float | None = None) -> dict[str, Any]:
    """One job's status: id, state, steps, depth, last evaluation length, rate, ETA, ...;
    ``tries``: its starts (a restart after a lost worker, an expired lease or a stop is
    one more), ``resumed_from``: the checkpoint step its latest start resumed from;
    ``attempts``: the tries that count against ``--max-attempts``."""
    now = time.time() if now is None else now
    # the steps it runs: whole rollouts (total_steps = 40_000 runs 40,960 at 2,048 a rollout)
    steps_total = planned_steps(row.config) or row.steps_total or int(row.config.get("total_steps", 0))
    steps_done = row.steps_done or 0
    if row.state == "done" and not steps_done:   # done without a progress report: its budget is what it ran
        steps_done = steps_total
    # a done job's steps are those it ran: fewer than its budget when it ended early (stop_at_eval_length)
    rate = row.steps_per_s if row.state == "running" and row.updated and now - row.updated < STALE_RATE_S else None
    eta_s = (steps_total - steps_done) / rate if rate else None
    return {
        "id": row.id,
        "state": row.state,
        "steps_done": steps_done,
        "steps_total": steps_total,
        "depth": row.depth,
        "last_eval_length": row.last_eval_length,
        "champion_generation": row.champion_generation,
        "steps_per_s": rate,
        "eta_s": eta_s,
        "checkpoint_step": row.checkpoint_step,
        "attempts": row.attempts,
        "tries": row.tries,
        "resumed_from": row.resumed_from,
        "worker": (row.runs_on or row.lease_owner) if row.state == "running" else None,  # a Dask worker's address
        "error": row.error if row.state in ("failed", "pending") else None,
    }


def totals(statuses: list[dict[str, Any]]) -> dict[str, Any]:
    """Counts per state, steps done of all, the aggregate rate and the sweep's ETA (the
    steps left over the rate of the jobs running now)."""
    counts = dict.fromkeys(STATES, 0)
    for s in statuses:
        counts[s["state"]] += 1
    live = [s for s in statuses if s["state"] in ("pending", "running")]
    rate = sum(s["steps_per_s"] or 0.0 for s in statuses)
    left = sum(s["steps_total"] - s["steps_done"] for s in live)
    return {
        "jobs": len(statuses),
        **counts,
        "steps_done": sum(s["steps_done"] for s in statuses),
        "steps_total": sum(s["steps_total"] for s in statuses),
        "steps_per_s": rate,
        "eta_s": left / rate if rate > 0 else None,
    }


def _number(value: float | None, spec: str) -> str:
    return "-" if value is None else format(value, spec)


def format_table(statuses: list[dict[str, Any]], title: str | None = None) -> str:
    """A plain text table of jobs, then the totals line (and the last line of each error)."""
    header = ("job", "state", "steps", "%", "depth", "eval len", "steps/s", "ETA", "tries", "resumed from")
    rows = []
    for s in statuses:
        percent = 100.0 * s["steps_done"] / s["steps_total"] if s["steps_total"] else 0.0
        rows.append((
            s["id"], s["state"], f"{s['steps_done']:,}/{s['steps_total']:,}", f"{percent:.0f}",
            _number(s["depth"], "g"), _number(s["last_eval_length"], ".0f"), _number(s["steps_per_s"], ",.0f"),
            clock(s["eta_s"]), str(s["tries"]), _number(s["resumed_from"], ","),
        ))
    widths = [max(len(str(r[i])) for r in [header, *rows]) for i in range(len(header))]
    lines = [title] if title else []
    lines += ["  ".join(str(cell).ljust(w) for cell, w in zip(row, widths)).rstrip() for row in [header, *rows]]
    lines.append(format_totals(totals(statuses)))
    for s in statuses:
        if s["error"]:
            lines.append(f"  {s['id']} ({s['state']}): {s['error'].strip().splitlines()[-1]}")
    return "\n".join(lines)


def format_totals(t: dict[str, Any]) -> str:
    states = ", ".join(f"{t[state]} {state}" for state in STATES if t[state])
    percent = 100.0 * t["steps_done"] / t["steps_total"] if t["steps_total"] else 0.0
    return (f"{t['jobs']} jobs: {states} | steps {t['steps_done']:,}/{t['steps_total']:,} ({percent:.1f}%)"
            f" | {t['steps_per_s']:,.0f} steps/s | ETA {clock(t['eta_s'])}")
