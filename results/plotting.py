"""Drawing: any :class:`~results.figure_data.FigureData` to PNG and PDF with matplotlib.

No numbers are computed here (that is :mod:`results.figures` and :mod:`results.table`);
this module only decides how things look: steps in millions on x, bands as light fills,
increments as red diamonds, thresholds as dotted grey lines.
"""

from __future__ import annotations

import math
import textwrap
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # files only, never a window
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.ticker import FuncFormatter  # noqa: E402

from results.figure_data import FigureData, Panel  # noqa: E402

FORMATS = ("png", "pdf")
PANEL_SIZE = (5.2, 3.4)     # inches per panel
PNG_DPI = 110


def _steps(x, _pos) -> str:
    if x == 0:
        return "0"
    return f"{x / 1e6:g}M" if abs(x) >= 1e5 else f"{x / 1e3:g}k"


def draw(data: FigureData) -> plt.Figure:
    columns = max(1, data.columns)
    rows = math.ceil(len(data.panels) / columns)
    width = max(PANEL_SIZE[0] * columns, 7.0)   # one-panel figures get room for their titles
    fig, axes = plt.subplots(rows, columns, figsize=(width, PANEL_SIZE[1] * rows + 0.9),
                             squeeze=False, sharey=data.sharey and len(data.panels) > 1, layout="constrained")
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
    fig.suptitle("\n".join(textwrap.wrap(data.title, int(11 * width))), fontsize=12)
    return fig


def _draw_curves(ax: plt.Axes, panel: Panel) -> None:
    for series in panel.series:
        line, = ax.plot(series.x, series.y, label=series.label, color=series.color, lw=1.4,
                        ls="--" if series.dashed else "-")
        if series.std is not None:
            ax.fill_between(series.x, series.y - series.std, series.y + series.std, color=line.get_color(),
                            alpha=0.22, lw=0, label="+-1 std over seeds" if len(panel.series) == 1 else None)
    for markers in panel.markers:
        ax.plot(markers.x, markers.y, ls="none", marker="D", ms=5, color="red", markeredgecolor="darkred",
                label=markers.label, zorder=5)
    for y, label in panel.hlines:
        ax.axhline(y, color="grey", ls=":", lw=1.0, label=label)
    ax.set_title(panel.title, fontsize=9.5)
    ax.set_xlabel(panel.xlabel, fontsize=9)
    ax.set_ylabel(panel.ylabel, fontsize=9)
    ax.xaxis.set_major_formatter(FuncFormatter(_steps))
    ax.tick_params(labelsize=8)
    ax.grid(alpha=0.3)
    if any(s.label for s in panel.series) or panel.markers or panel.hlines:
        ax.legend(fontsize=7, loc="best", framealpha=0.8)


def _draw_heatmap(fig: plt.Figure, ax: plt.Axes, panel: Panel) -> None:
    heat = panel.heatmap
    values = np.ma.masked_invalid(np.asarray(heat.values, dtype=float))
    cmap = plt.get_cmap("viridis_r").copy()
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
            dark = values.mask[r, c] if np.ndim(values.mask) else False
            light_text = not dark and values[r, c] > middle
            ax.text(c, r, heat.text[r][c], ha="center", va="center", fontsize=8,
                    color="white" if light_text else "black")
    bar = fig.colorbar(image, ax=ax, shrink=0.9)
    bar.set_label(heat.colorbar, fontsize=8)
    bar.ax.yaxis.set_major_formatter(FuncFormatter(_steps))


def save(data: FigureData, out_dir: Path, formats: tuple[str, ...] = FORMATS) -> list[Path]:
    """Draw and write ``<stem>.<format>`` for each format; returns the files written."""
    out_dir.mkdir(parents=True, exist_ok=True)
    fig = draw(data)
    paths = []
    try:
        for fmt in formats:
            path = out_dir / f"{data.stem}.{fmt}"
            fig.savefig(path, dpi=PNG_DPI if fmt == "png" else None)
            paths.append(path)
    finally:
        plt.close(fig)
    return paths
