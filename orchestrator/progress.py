"""Live progress of ``slimebot sweep run``: what each running job is doing, and the ETA.

Called by the backend every tick with the queue. Each change of a job's state is printed
as a line (``done``, ``failed`` with the end of its error, ...); a start that began and
ended between two ticks is told too, from the job's count of tries. On a terminal a block
below them, redrawn in place every ``every_s`` seconds, shows the running jobs' depth and
steps and the sweep's totals (counts per state, steps, rate, ETA); into a file or pipe
the totals line is printed every ``pipe_every_s`` seconds instead.

The block stays within the terminal however large the sweep: at most half its lines
(the change lines above stay in view), each cut to its width (a wrapped line would
throw off the redraw, which moves the cursor up by lines). When more jobs run than fit,
it shows the slowest (the longest ETA: they decide when the sweep ends) and how many
more run.
"""

from __future__ import annotations

import shutil
import sys
import time
from typing import Any, Iterable, TextIO

from slimebot.orchestrator.queue import JobQueue
from slimebot.orchestrator.status import format_totals, job_status, totals
from slimebot.runlog.duration import clock


BLOCK_SHARE = 0.5  # of the terminal's lines, for the live block at most


class LiveProgress:
    def __init__(self, stream: TextIO | None = None, every_s: float = 1.0, pipe_every_s: float = 30.0,
                 max_lines: int | None = None, continued: Iterable[str] = ()):
        self.stream = stream or sys.stdout
        # done jobs this launch continues to a raised total_steps: their next start is no restart
        self._continuing = set(continued)
        self.tty = self.stream.isatty()
        self.max_lines = max_lines  # of the live block; default: BLOCK_SHARE of the terminal's, read at each draw
        self.every_s = every_s if self.tty else pipe_every_s
        self._last_draw = float("-inf")
        self._drawn_lines = 0
        self._states: dict[str, tuple[str, int]] = {}  # job id -> (state, tries)

    def __call__(self, queue: JobQueue) -> None:
        now = time.monotonic()
        statuses = [job_status(row) for row in queue.jobs()]
        # a change: a new state, or a new try in the same state (Dask reran a lost task)
        changes = [s for s in statuses if self._states.get(s["id"]) != (s["state"], s["tries"])]
        if not changes and now - self._last_draw < self.every_s:
            return
        self._clear()
        for s in changes:
            seen = self._states.get(s["id"])
            if seen is not None and s["tries"] > seen[1] and s["state"] != "running":
                # started and ended between two ticks (a short job on a warm worker): its
                # start is told first, or a restart would go unseen in the log
                self.stream.write(self._change_line({**s, "state": "running"}) + "\n")
            if seen is not None or s["state"] != "pending":
                self.stream.write(self._change_line(s) + "\n")
            self._states[s["id"]] = (s["state"], s["tries"])
        if now - self._last_draw >= self.every_s or self.tty:
            self._draw(statuses)
            self._last_draw = now
        self.stream.flush()

    def close(self, queue: JobQueue) -> None:
        """The last changes; the live block is erased (a final table follows)."""
        self._last_draw = time.monotonic()
        self(queue)
        self._clear()
        self.stream.flush()

    def _change_line(self, s: dict) -> str:
        line = f"[{time.strftime('%H:%M:%S')}] {s['id']}: {s['state']}"
        resumed = "the start" if not s["resumed_from"] else f"step {s['resumed_from']:,}"
        on = f" on {s['worker']}" if s["worker"] else ""  # unknown for a start told after its end
        if s["state"] == "running" and s["id"] in self._continuing:
            self._continuing.discard(s["id"])  # a later start of it is a restart again
            line += f" again (continued to total_steps = {s['steps_total']:,}: try {s['tries']}, from {resumed}){on}"
        elif s["state"] == "running" and s["tries"] > 1:
            line += f" again (restart: try {s['tries']}, resumed from {resumed}){on}"
        elif s["state"] == "running":
            # its first start: from step 0 (the progress it has reported since is in the block below)
            line += f" (try {s['tries']}, from the start){on}"
        elif s["state"] == "done":
            line += f" ({s['steps_done']:,} steps, depth {s['depth']:g})" if s["depth"] is not None else ""
        elif s["error"]:
            line += f": {s['error'].strip().splitlines()[-1]}"
        return line

    def _draw(self, statuses: list[dict]) -> None:
        summary = format_totals(totals(statuses))
        if not self.tty:
            self.stream.write(summary + "\n")
            return
        columns, rows = shutil.get_terminal_size()
        max_lines = self.max_lines or max(1, int(rows * BLOCK_SHARE))
        lines = [*running_lines([s for s in statuses if s["state"] == "running"], max_lines - 1), summary]
        self.stream.write("".join(line[:max(columns - 1, 1)] + "\n" for line in lines))
        self._drawn_lines = len(lines)

    def _clear(self) -> None:
        if self.tty and self._drawn_lines:
            self.stream.write(f"\x1b[{self._drawn_lines}F\x1b[J")  # up N lines, erase below
            self._drawn_lines = 0


def running_lines(running: list[dict[str, Any]], max_lines: int) -> list[str]:
    """A line per running job, the slowest first (those with no ETA yet last), in at most
    ``max_lines`` lines: the last one says how many more run, when not all fit."""
    running = sorted(running, key=lambda s: (s["eta_s"] is None, -(s["eta_s"] or 0.0)))
    shown = running if len(running) <= max_lines else running[:max(max_lines - 1, 0)]
    lines = []
    for s in shown:
        depth = "-" if s["depth"] is None else f"{s['depth']:g}"
        rate = "-" if s["steps_per_s"] is None else f"{s['steps_per_s']:,.0f}"
        lines.append(f"  {s['id']}: depth {depth}, steps {s['steps_done']:,}/{s['steps_total']:,}, "
                     f"{rate} steps/s, ETA {clock(s['eta_s'])}")
    if len(shown) < len(running) and max_lines > 0:
        lines.append(f"  ... and {len(running) - len(shown):,} more running (the {len(shown)} slowest shown)")
    return lines
