"""The one-line progress display of a running job (``slimebot train``).

:class:`ProgressLine` takes the dicts that :func:`slimebot.agents.job.run_job` passes to its
``on_progress`` callback. On a terminal it rewrites one line in place; into a file or a
pipe it writes a line at most every ``every_s`` seconds, so logs stay short.
"""

from __future__ import annotations

import sys
import time
from typing import Any, TextIO

from slimebot.runlog.duration import clock


def format_progress(info: dict[str, Any]) -> str:
    done, total = int(info["steps_done"]), int(info["steps_total"])
    rate = float(info.get("steps_per_s") or 0.0)
    eta = clock((total - done) / rate) if rate > 0 and done < total else "-"
    length = info.get("last_eval_length")
    return (
        f"steps {done:,}/{total:,} ({100.0 * done / total:.1f}%) | depth {float(info['depth']):g}"
        f" | champion gen {int(info['champion_generation'])}"
        f" | eval length {'-' if length is None else f'{float(length):.0f}'}"
        f" | {rate:,.0f} steps/s | ETA {eta}"
    )


class ProgressLine:
    """``steps_total``: the steps the job runs (``JobConfig.planned_steps``, whole rollouts),
    shown in place of its budget, so the line ends at 100%."""

    def __init__(self, stream: TextIO | None = None, every_s: float = 30.0, steps_total: int | None = None):
        self.stream = stream or sys.stderr
        self.steps_total = steps_total
        self.tty = self.stream.isatty()
        self.every_s = every_s
        self._last = float("-inf")
        self._width = 0
        self._last_line = ""

    def __call__(self, info: dict[str, Any]) -> None:
        if self.steps_total is not None:
            info = {**info, "steps_total": self.steps_total}
        line = format_progress(info)
        if self.tty:
            self.stream.write("\r" + line.ljust(self._width))
            self._width = len(line)
            self.stream.flush()
        elif line != self._last_line and (time.monotonic() - self._last >= self.every_s
                                           or info["steps_done"] >= info["steps_total"]):
            self._last, self._last_line = time.monotonic(), line
            self.stream.write(line + "\n")
            self.stream.flush()

    def close(self) -> None:
        if self.tty and self._width:
            self.stream.write("\n")
            self.stream.flush()
