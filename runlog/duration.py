"""Durations as the project prints them, defined once for every floor.

- :func:`clock`: ``"H:MM:SS"``, for an ETA or an elapsed time that a reader compares from
  one line to the next (``slimebot train``'s progress line, ``slimebot sweep status``);
- :func:`readable`: ``"42 s"``, ``"7.5 min"``, ``"31.2 h"``, ``"9.1 days"``, for a figure
  that may be seconds or weeks (the benches' cluster projections).

Plain Python, with no import: the analysis (``results/``) prints durations by it too.
"""

MINUTE_S = 60.0
HOUR_S = 3600.0
DAY_S = 24 * HOUR_S


def clock(seconds: float | None) -> str:
    """``seconds`` rounded to whole seconds as ``"H:MM:SS"`` (hours unbounded); ``"-"`` for ``None``."""
    if seconds is None:
        return "-"
    whole = int(round(seconds))
    hours, rest = divmod(whole, 3600)
    return f"{hours}:{rest // 60:02d}:{rest % 60:02d}"


def readable(seconds: float) -> str:
    """``seconds`` in the largest unit that keeps it legible: seconds, minutes, hours up to
    three days, then days."""
    if seconds < MINUTE_S:
        return f"{seconds:.2g} s" if seconds < 1 else f"{seconds:.0f} s"
    if seconds < HOUR_S:
        return f"{seconds / MINUTE_S:.1f} min"
    if seconds < 72 * HOUR_S:
        return f"{seconds / HOUR_S:.1f} h"
    return f"{seconds / DAY_S:.1f} days"
