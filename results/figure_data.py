"""What a figure shows, as data: panels of series, bands, red diamonds and heatmaps.

The figure catalogue (:mod:`slimebot.results.figures`, :mod:`slimebot.results.table`) computes these; the
drawing (:mod:`slimebot.results.plotting`) turns any of them into PNG and PDF. Tests check these
arrays, never pixels.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

STEPS_LABEL = "environment steps"


@dataclass
class Series:
    """One line; with ``band`` (low, high), a band around it that ``band_label`` names
    (``"95% bootstrap interval of the mean over seeds"``, ``"+-1 std over seeds"``)."""

    label: str
    x: np.ndarray
    y: np.ndarray
    band: tuple[np.ndarray, np.ndarray] | None = None
    color: str | None = None
    dashed: bool = False
    band_label: str = ""
    style: str | None = None       # a matplotlib line style, over ``dashed`` (lines that would hide each other)


@dataclass
class Markers:
    """Red diamonds (the thesis marks each depth increment with one)."""

    label: str
    x: np.ndarray
    y: np.ndarray


@dataclass
class Heatmap:
    """A grid of values (NaN: nothing to colour) with a text in every cell."""

    row_label: str
    rows: list[str]
    col_label: str
    cols: list[str]
    values: np.ndarray          # [rows, cols]
    text: list[list[str]]       # [rows][cols]
    colorbar: str
    vmin: float | None = None   # colour scale limits (None: the data's)
    vmax: float | None = None


@dataclass
class Panel:
    title: str
    ylabel: str = ""
    xlabel: str = STEPS_LABEL
    series: list[Series] = field(default_factory=list)
    markers: list[Markers] = field(default_factory=list)
    hlines: list[tuple[float, str]] = field(default_factory=list)   # (y, legend label)
    heatmap: Heatmap | None = None
    legend: bool = True
    ylim: tuple[float, float] | None = None   # a fixed y range (None: the data's)
    x_steps: bool = True                      # x is environment steps (ticks as 100k, 0.5M); else plain numbers


@dataclass
class FigureData:
    """One figure: file stem (``fig-8.08``), thesis number (``8.8``; empty for extra figures)."""

    stem: str
    number: str
    title: str
    caption: str
    panels: list[Panel]
    jobs: list[str]
    columns: int = 1
    sharey: bool = True


@dataclass
class Skipped:
    """A figure of the thesis that these logs cannot support, and why."""

    stem: str
    number: str
    reason: str
