"""Drawing: any :class:`~slimebot.results.figure_data.FigureData` to PNG and PDF with matplotlib.

No numbers are computed here (that is :mod:`slimebot.results.figures` and :mod:`slimebot.results.table`);
this module only decides how things look: steps in millions on x, bands as light fills,
increments as red diamonds, thresholds as dotted grey lines.
"""

from __future__ import annotations

import math
import textwrap
from pathlib import Path

from typing import TYPE_CHECKING

import numpy as np

from slimebot.results.figure_data import FigureData, Panel
from slimebot.results.parallel import pool_map

if TYPE_CHECKING:
    import matplotlib.pyplot as plt

FORMATS = ("png", "pdf")
PANEL_SIZE = (4.8, 3.3)     # inches per panel
PNG_DPI = 110
# No creation date in a PDF or SVG: a figure redrawn from the same data is the same file, so
# regenerating a committed report changes no figure its data did not change.
UNDATED = {"pdf": {"CreationDate": None}, "svg": {"Date": None}}


def _steps(x, _pos) -> str:
    if x == 0:
        return "0"
    return f"{x / 1e6:g}M" if abs(x) >= 1e5 else f"{x / 1e3:g}k"


# Fixed margins (inches) instead of matplotlib's constrained layout, which costs more than
# the drawing itself: the figure is sized around panels of PANEL_SIZE.
MARGIN_LEFT, MARGIN_RIGHT, MARGIN_BOTTOM, GAP_X, GAP_Y = 0.95, 0.25, 0.55, 1.05, 0.85
TITLE_LINE = 0.28


def pyplot():
    """matplotlib's pyplot on the Agg backend (files only, never a window), imported when
    a figure is drawn: half a second that `slimebot figures --help` need not wait."""
    import matplotlib

    matplotlib.use("Agg")
    matplotlib.rcParams["svg.hashsalt"] = "slimebot"   # an SVG's ids from a fixed salt, not a random one (UNDATED)
    import matplotlib.pyplot

    return matplotlib.pyplot


def _steps_formatter():
    from matplotlib.ticker import FuncFormatter

    return FuncFormatter(_steps)


def draw(data: FigureData) -> plt.Figure:
    columns = max(1, data.columns)
    rows = math.ceil(len(data.panels) / columns)
    heat = any(p.heatmap is not None for p in data.panels)
    panel_w, panel_h = PANEL_SIZE[0], PANEL_SIZE[1]
    gap_x = GAP_X + (1.6 if heat else 0.0)          # room for a colour bar and its label
    width = max(MARGIN_LEFT + MARGIN_RIGHT + (1.6 if heat else 0.0) + columns * panel_w + (columns - 1) * gap_x, 7.0)
    title = textwrap.wrap(data.title, int(10 * width))
    top = 0.35 + TITLE_LINE * len(title)
    height = MARGIN_BOTTOM + top + rows * panel_h + (rows - 1) * GAP_Y
    fig, axes = pyplot().subplots(rows, columns, figsize=(width, height), squeeze=False,
                             sharey=data.sharey and len(data.panels) > 1,
                             gridspec_kw=dict(left=MARGIN_LEFT / width, right=1 - (MARGIN_RIGHT + (1.6 if heat else 0.0)) / width,
                                              bottom=MARGIN_BOTTOM / height, top=1 - top / height,
                                              wspace=gap_x / panel_w, hspace=GAP_Y / panel_h))
    for ax, panel in zip(axes.flat, data.panels):
        if panel.heatmap is not None:
            _draw_heatmap(fig, ax, panel)
        else:
            _draw_curves(ax, panel)
    for ax in list(axes.flat)[len(data.panels):]:
        ax.set_visible(False)
    if data.sharey and len(data.panels) > 1:
        for ax in axes.flat:
            ax.yaxis.set_tick_params(labelleft=True)
    fig.suptitle("\n".join(title), fontsize=12, y=1 - 0.12 / height, va="top")
    return fig


def _draw_curves(ax: plt.Axes, panel: Panel) -> None:
    named = set()
    for series in panel.series:
        line, = ax.plot(series.x, series.y, label=series.label, color=series.color, lw=1.4,
                        ls=series.style or ("--" if series.dashed else "-"))
        if series.band is not None:
            low, high = series.band
            label = series.band_label if series.band_label not in named else None   # each kind once in the legend
            named.add(series.band_label)
            ax.fill_between(series.x, low, high, color=line.get_color(), alpha=0.22, lw=0, label=label)
    for markers in panel.markers:
        ax.plot(markers.x, markers.y, ls="none", marker="D", ms=5, color="red", markeredgecolor="darkred",
                label=markers.label, zorder=5)
    for y, label in panel.hlines:
        ax.axhline(y, color="grey", ls=":", lw=1.0, label=label)
    if not any(len(series.x) for series in panel.series):
        ax.set_xticks([])
        ax.text(0.5, 0.5, "no data yet", transform=ax.transAxes, ha="center", va="center", color="grey")
    if panel.ylim is not None:
        ax.set_ylim(*panel.ylim)
    ax.set_title(panel.title, fontsize=9.5)
    ax.set_xlabel(panel.xlabel, fontsize=9)
    ax.set_ylabel(panel.ylabel, fontsize=9)
    if panel.x_steps:
        ax.xaxis.set_major_formatter(_steps_formatter())
    ax.tick_params(labelsize=8)
    ax.grid(alpha=0.3)
    if panel.legend and (any(s.label for s in panel.series) or panel.markers or panel.hlines):
        ax.legend(fontsize=7, loc="best", framealpha=0.8)


def _draw_heatmap(fig: plt.Figure, ax: plt.Axes, panel: Panel) -> None:
    heat = panel.heatmap
    if heat is None:
        raise ValueError(f"panel {panel.title!r} has no heatmap to draw")
    values = np.ma.masked_invalid(np.asarray(heat.values, dtype=float))
    cmap = pyplot().get_cmap("viridis_r").copy()
    cmap.set_bad("lightgrey")
    image = ax.imshow(values, cmap=cmap, aspect="auto", vmin=heat.vmin, vmax=heat.vmax)
    ax.set_xticks(range(len(heat.cols)), heat.cols)
    ax.set_yticks(range(len(heat.rows)), heat.rows)
    ax.set_xlabel(heat.col_label, fontsize=9)
    ax.set_ylabel(heat.row_label, fontsize=9)
    ax.set_title(panel.title, fontsize=9.5)
    finite = values.compressed()
    low = heat.vmin if heat.vmin is not None else (finite.min() if finite.size else 0.0)
    high = heat.vmax if heat.vmax is not None else (finite.max() if finite.size else 0.0)
    middle = (low + high) / 2
    for r in range(len(heat.rows)):
        for c in range(len(heat.cols)):
            dark = bool(np.ma.getmaskarray(values)[r, c])
            light_text = not dark and values[r, c] > middle
            ax.text(c, r, heat.text[r][c], ha="center", va="center", fontsize=8,
                    color="white" if light_text else "black")
    bar = fig.colorbar(image, ax=ax, shrink=0.9, fraction=0.08, pad=0.04)
    bar.set_label(heat.colorbar, fontsize=8)
    bar.ax.yaxis.set_major_formatter(_steps_formatter())


def save(data: FigureData, out_dir: Path, formats: tuple[str, ...] = FORMATS) -> list[Path]:
    """Draw and write ``<stem>.<format>`` for each format; returns the files written."""
    out_dir.mkdir(parents=True, exist_ok=True)
    fig = draw(data)
    paths = []
    try:
        for fmt in formats:
            path = out_dir / f"{data.stem}.{fmt}"
            fig.savefig(path, dpi=PNG_DPI if fmt == "png" else None, metadata=UNDATED.get(fmt))
            paths.append(path)
    finally:
        pyplot().close(fig)
    return paths


def save_all(figures: list[FigureData], out_dir: Path, formats: tuple[str, ...] = FORMATS,
             workers: int | None = None) -> list[list[Path]]:
    """:func:`save` for each figure, on ``workers`` processes (default: the cores); files per figure."""
    out_dir.mkdir(parents=True, exist_ok=True)
    # the biggest figures first, so that no worker is left with a long one at the end
    order = sorted(range(len(figures)), key=lambda i: -len(figures[i].panels))
    files = pool_map(save, [figures[i] for i in order], [out_dir] * len(order), [formats] * len(order), workers=workers)
    done = dict(zip(order, files))
    return [done[i] for i in range(len(figures))]
