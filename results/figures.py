"""The thesis's figures (chapter 8, appendix B), each computed as data from a sweep's logs.

:func:`build_figures` returns, for every figure of ``docs/experiments.md``, either
its :class:`~slimebot.results.figure_data.FigureData` or a :class:`~slimebot.results.figure_data.Skipped`
with the reason the logs cannot support it. Jobs are grouped by thesis experiment (from
their configs, :mod:`slimebot.results.experiments`); grid values outside the thesis's (a demo
sweep's delta of 300, say) get figures of the same form named ``fig-extra-...``.

Curves are drawn as the thesis does: x = environment steps; y = the mean episode length,
either the rolling mean of the last ``window`` training episodes (the thesis's curves) or
the mean of each evaluation against the champion (``length = "eval"``, or ``"both"``);
over several seeds, their mean with a band: the 95% bootstrap interval of the mean over seeds
(``FigureOptions.band = "bootstrap"``, the default) or one standard deviation (``"std"``); the
legend names which. The stationary figures share one fixed y range with random play's level
drawn, and the team behaviour figures align each seed by its dominant teammate.

A sweep that varies a key no thesis figure compares (``ppo.learning_rate``, say) asks its
own question, which :mod:`slimebot.results.axes` answers; the thesis's figures of each of
its values are drawn only when asked (``FigureOptions.per_value``, :func:`per_value_figures`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable

import numpy as np

from slimebot.results.curves import (DEFAULT_WINDOW, GRID_POINTS, Curve, episode_curve, eval_curve, held_until, seed_band,
                                     step_grid, thin, values_at)
from slimebot.results.experiments import (COVERED_KEYS, DELTA, ETA, EXPERIMENTS, INCREMENTAL, INIT_DEPTH, REWARD, SEED,
                                          STATIONARY, TEAM_2D, TEAM_3D, facet_keys, flatten_config)
from slimebot.results.figure_data import FigureData, Markers, Panel, Series, Skipped
from slimebot.results.jobfacts import dominant_teammate, final_depth, final_recall, step_reaching_depth
from slimebot.results.loaders import Sweep
from slimebot.runlog.errors import UserInputError
from slimebot.runlog.format import AGENT_NAMES, EPISODE, EVAL, INCREMENT, RECALL
from slimebot.runlog.game import MAX_DEPTH

LENGTH_SOURCES = ("train", "eval", "both")
BAND_KINDS = {"bootstrap": "95% bootstrap interval of the mean over seeds", "std": "\u00b11 std over seeds"}
RANDOM_PLAY = 450.0          # 8.1.2: "At the beginning of the training the average episode length fluctuates around 450"
LENGTH_RANGE = (0.0, 3100.0)  # the stationary figures' fixed y range: random play to the 3,000-step limit
RANDOM_PLAY_LINE = [(RANDOM_PLAY, "random play (about 450 steps)")]
LINE_STYLES = ("-", "--", "-.", ":")


def _same(a, b) -> bool:
    """Equal config values, 500 and 500.0 alike (TOML and JSON keep either)."""
    if isinstance(a, (int, float)) and isinstance(b, (int, float)) and not isinstance(a, bool):
        return float(a) == float(b)
    return a == b


# ----------------------------------------------------------------------------- the thesis's figures

@dataclass(frozen=True)
class ThesisFigure:
    """One figure of the thesis: what it shows, which function draws it, and its file name.

    ``form`` is its layout (``"eta-panels"``: one panel per eta); a sweep's grid values
    that the thesis did not use get figures of the same form, named ``fig-extra-...``.
    ``grid`` holds the values of the jobs it shows: ``depth`` (``curriculum.init_depth``; ``depths``
    for several), ``delta`` (``curriculum.delta``), ``eta`` (``curriculum.eta``), ``reward`` (``env.reward``).
    """

    number: str
    experiment: str
    form: str
    grid: dict[str, Any]
    shows: str

    @property
    def stem(self) -> str:
        """The file name without its suffix: ``8.8`` -> ``fig-8.08``, ``B.4`` -> ``fig-B.04`` (they sort
        in the thesis's order); a facet of a sweep appends its own (``fig-8.08_ppo.preset-fast``)."""
        chapter, index = self.number.split(".")
        return f"fig-{chapter}.{int(index):02d}"

    @property
    def drawn_by(self) -> Callable[[Runs], list[FigureData | Skipped]]:
        """The function that draws this figure (and the rest of its experiment's)."""
        return EXPERIMENT_FIGURES[self.experiment]


def _row(number: str, experiment: str, form: str, shows: str, **grid: Any) -> ThesisFigure:
    return ThesisFigure(number, experiment, form, grid, shows)   # one row per line


def _delta(delta: int, panels: str, means: str) -> tuple[ThesisFigure, ThesisFigure]:
    """The two figures of one delta: one panel per eta, then the etas' means on one plot."""
    return (_row(panels, INCREMENTAL, "eta-panels", f"Incremental training, delta {delta}: one panel per eta "
                                                   "(mean over seeds)", delta=delta),
            _row(means, INCREMENTAL, "eta-means", f"Incremental training, delta {delta}: the means of each eta "
                                                 "on one plot", delta=delta))


def _seeds(delta: int, numbers: dict[int, str]) -> tuple[ThesisFigure, ...]:
    """Appendix B's figures of one delta: eta -> the figure of every seed."""
    return tuple(_row(number, INCREMENTAL, "seeds", f"Incremental training, delta {delta}, eta {eta}: every seed",
                      delta=delta, eta=eta) for eta, number in numbers.items())


#: Every figure of chapter 8 and appendix B that ``build_figures`` draws, in the thesis's order.
THESIS_FIGURES: tuple[ThesisFigure, ...] = (
    _row("8.2", STATIONARY, "fixed-depth", "Stationary training at full depth 24 from scratch", depth=24),
    _row("8.4", STATIONARY, "fixed-depth", "Stationary training at depth 0 (the 2D game in 3D coordinates)", depth=0),
    _row("8.6", STATIONARY, "depths", "Stationary training at depths 0, 4, 6 and 8", depths=(0, 4, 6, 8)),
    _row("8.7", INCREMENTAL, "single-runs", "Single incremental runs, delta 500, eta 1: the fastest and the slowest "
                                            "seed", delta=500, eta=1),
    *_delta(500, panels="8.8", means="8.9"),
    *_delta(800, panels="8.10", means="8.11"),
    *_delta(1500, panels="8.12", means="8.13"),
    *_delta(2500, panels="8.14", means="8.15"),
    _row("8.16", TEAM_2D, "team-length", "2v2 in 2D, common reward: episode length, reward per teammate", reward="common"),
    _row("8.17", TEAM_2D, "team-behaviour", "2v2 in 2D, common reward: contacts, region visits per teammate", reward="common"),
    _row("8.19", TEAM_2D, "team-length", "2v2 in 2D, shaped reward: episode length, reward per teammate", reward="shaped"),
    _row("8.20", TEAM_2D, "team-behaviour", "2v2 in 2D, shaped reward: contacts, region visits per teammate", reward="shaped"),
    _row("8.21", TEAM_3D, "team-length", "2v2 in 3D, common reward: episode length, reward per teammate", reward="common"),
    _row("8.22", TEAM_3D, "team-behaviour", "2v2 in 3D, common reward: ball contacts per teammate", reward="common"),
    _row("8.24", TEAM_3D, "team-length", "2v2 in 3D, shaped reward: episode length, reward per teammate", reward="shaped"),
    _row("8.25", TEAM_3D, "team-behaviour", "2v2 in 3D, shaped reward: contacts, region visits per teammate", reward="shaped"),
    *_seeds(500, {1: "B.1", 4: "B.2", 12: "B.3"}),
    *_seeds(800, {1: "B.4", 4: "B.5", 12: "B.6"}),
    *_seeds(1500, {1: "B.7", 4: "B.8", 12: "B.9"}),
    *_seeds(2500, {1: "B.10", 4: "B.11", 12: "B.12"}),
)
FIGURE_BY_NUMBER = {figure.number: figure for figure in THESIS_FIGURES}
_ORDER = {figure.stem: i for i, figure in enumerate(THESIS_FIGURES)}


def thesis_figures(experiment: str, form: str | None = None, **grid: Any) -> list[ThesisFigure]:
    """The thesis's figures of an experiment (of one form; showing these grid values), in order."""
    return [f for f in THESIS_FIGURES if f.experiment == experiment and form in (None, f.form)
            and all(k in f.grid and _same(f.grid[k], v) for k, v in grid.items())]


def thesis_figure(experiment: str, form: str, **grid: Any) -> ThesisFigure | None:
    """The thesis's figure of this form for exactly these grid values, or None (an extra figure)."""
    found = [f for f in thesis_figures(experiment, form, **grid) if len(f.grid) == len(grid)]
    return found[0] if found else None


def figure_order(stem: str) -> tuple[int, str]:
    """Sort key of a figure's stem: the thesis's figures in the table's order (each with its facets), then the rest."""
    index = _ORDER.get(stem.split("_", 1)[0])   # a facet's suffix starts with "_"
    return (index, stem) if index is not None else (len(_ORDER), stem)


def _grid_values(experiment: str, form: str, key: str) -> tuple:
    return tuple(dict.fromkeys(f.grid[key] for f in thesis_figures(experiment, form)))


THESIS_DELTAS = _grid_values(INCREMENTAL, "eta-panels", "delta")   # (500, 800, 1500, 2500)
THESIS_ETAS = _grid_values(INCREMENTAL, "seeds", "eta")            # (1, 4, 12): panels (a), (b), (c)

WHAT_EXPERIMENT = {
    STATIONARY: "stationary 1v1 jobs (curriculum.stuck = true)",
    INCREMENTAL: "incremental 1v1 jobs (depth grows by curriculum.eta)",
    TEAM_2D: "2v2 jobs at a fixed depth",
    TEAM_3D: "2v2 jobs with the depth curriculum",
}
TEAMMATE_COLORS = ("tab:blue", "tab:orange")     # the thesis's blue and orange agents
TEAMMATE_PLACES = ("front", "back")
TEAMMATES_NOTE = "teammate-1 starts at the front (|x| = 9), teammate-2 at the back (|x| = 15)."


@dataclass(frozen=True)
class FigureOptions:
    length: str = "train"               # train | eval | both
    window: int = DEFAULT_WINDOW        # episodes in the rolling mean
    grid_points: int = GRID_POINTS      # steps at which seeds are averaged
    band: str = "bootstrap"             # bootstrap | std: the band around a mean over seeds
    per_value: bool = False             # build_figures: also per value of a key no thesis figure compares

    def __post_init__(self):
        if self.length not in LENGTH_SOURCES:
            raise UserInputError(f"length source {self.length!r} unknown; choose one of {', '.join(LENGTH_SOURCES)}")
        if self.band not in BAND_KINDS:
            raise UserInputError(f"band {self.band!r} unknown; choose one of {', '.join(BAND_KINDS)}")
        if self.window < 1:
            raise UserInputError(f"rolling window must be at least 1 episode, not {self.window}")


class Runs:
    """The jobs of one experiment (one facet of it), and the curves the figures draw of them."""

    def __init__(self, sweep: Sweep, job_ids: list[str], options: FigureOptions, suffix: str = "", facet: str = "",
                 facet_keys: tuple[str, ...] = ()):
        self.sweep, self.job_ids, self.options = sweep, list(job_ids), options
        self.suffix, self.facet = suffix, facet        # file-name suffix and caption text of the facet
        self.facet_keys = facet_keys                   # the keys that split these jobs from the experiment's others
        self.flat = {j: flatten_config(sweep.configs[j]) for j in self.job_ids}
        budgets = [int(sweep.configs[j].get("total_steps", 0)) for j in self.job_ids]
        jobs = sweep.jobs.set_index("job_id")
        done = jobs["steps_done"]
        self.last_step = max([*budgets, *(int(done[j]) for j in self.job_ids)], default=1) or 1
        # where each ended job's curves hold their last value to (a running job's stop where its logs do)
        self.ended_at = {j: float(done[j]) for j in self.job_ids if bool(jobs.loc[j, "finished"])}
        self.grid = step_grid(self.last_step, options.grid_points)

    def value(self, job_id: str, key: str):
        return self.flat[job_id].get(key)

    def values(self, key: str) -> list:
        return sorted({self.value(j, key) for j in self.job_ids if self.value(j, key) is not None})

    def where(self, **equal) -> list[str]:
        """Jobs whose config has these values (keys given with ``__`` for dots: ``curriculum__eta=4``)."""
        wanted = {k.replace("__", "."): v for k, v in equal.items()}
        return sorted((j for j in self.job_ids if all(_same(self.value(j, k), v) for k, v in wanted.items())),
                      key=lambda j: (self.value(j, SEED) if self.value(j, SEED) is not None else 0, j))

    # curves of one job
    def length_curves(self, job_id: str) -> list[tuple[str, Curve]]:
        """(source, curve) for each length source asked for: training rolling mean and/or evaluation mean."""
        sources = ["train", "eval"] if self.options.length == "both" else [self.options.length]
        curves = []
        for source in sources:
            if source == "train":
                curve = episode_curve(self.sweep.job_topic(EPISODE, job_id), "length", self.options.window)
            else:
                curve = eval_curve(self.sweep.job_topic(EVAL, job_id))
            curves.append((source, self._to_the_end(job_id, curve)))
        return curves

    def episode_field_curve(self, job_id: str, column: str) -> Curve:
        return self._to_the_end(job_id, episode_curve(self.sweep.job_topic(EPISODE, job_id), column, self.options.window))

    def _to_the_end(self, job_id: str, curve: Curve) -> Curve:
        return held_until(curve, self.ended_at[job_id]) if job_id in self.ended_at else curve

    def increments(self, job_id: str) -> np.ndarray:
        rows = self.sweep.job_topic(INCREMENT, job_id)
        return rows["step"].to_numpy() if len(rows) else np.array([], dtype=np.int64)

    def depth_summary(self, job_id: str) -> str:
        """``"depth 24 at 7.3M steps (24 increments)"`` or ``"final depth 10 (10 increments)"``."""
        rows = self.sweep.job_topic(INCREMENT, job_id)
        start = float(self.value(job_id, INIT_DEPTH) or 0.0)
        if not len(self.sweep.job_topic(EPISODE, job_id)) and not len(rows):
            return "nothing logged yet (no closed segment)"
        if start >= MAX_DEPTH:
            return f"depth {MAX_DEPTH:g} from the start"
        at = self.reached_full_at(job_id)
        if np.isfinite(at):
            return f"depth {MAX_DEPTH:g} at {millions(at)} steps ({len(rows)} increments)"
        return f"final depth {self.final_depth(job_id):g} ({len(rows)} increments)"

    def reached_full_at(self, job_id: str) -> float:
        """The step it reached depth 24 (:func:`slimebot.results.jobfacts.step_reaching_depth`); inf if never (it sorts last)."""
        at = step_reaching_depth(self.sweep.job_topic(INCREMENT, job_id), float(self.value(job_id, INIT_DEPTH) or 0.0))
        return np.inf if np.isnan(at) else at

    def final_depth(self, job_id: str) -> float:
        return final_depth(self.sweep.job_topic(INCREMENT, job_id), float(self.value(job_id, INIT_DEPTH) or 0.0))


def millions(step: float) -> str:
    return f"{step / 1e6:.3g}M" if step >= 1e5 else f"{step:,.0f}"


def fmt(value) -> str:
    return f"{value:g}" if isinstance(value, (int, float)) and not isinstance(value, bool) else str(value)


# ----------------------------------------------------------------------------- series makers

def length_label(options: FigureOptions) -> str:
    if options.length == "train":
        return f"episode length\n(rolling mean of {options.window} training episodes)"
    if options.length == "eval":
        return "mean evaluation episode length\n(episodes against the champion)"
    return "mean episode length"


SOURCE_NAMES = {"train": "training (rolling mean)", "eval": "evaluation mean"}
SEED_LINE_COLOR = "0.78"   # light grey: each seed under the mean
SINGLE_CURVE_COLORS = ("tab:blue", "tab:green")
EVAL_COLOR = "tab:purple"


def length_series(runs: Runs, jobs: list[str], label: str, color: str | None = None, band: bool = True) -> list[Series]:
    """The episode length of ``jobs``: one job's curve, or the mean over seeds (with the options' band if ``band``)."""
    per_source: dict[str, list[Curve]] = {}
    for job in jobs:
        for source, curve in runs.length_curves(job):
            per_source.setdefault(source, []).append(curve)
    out = []
    both = runs.options.length == "both"
    for source, curves in per_source.items():
        name = f"{label}, {SOURCE_NAMES[source]}" if both else label
        second = both and source == "eval"
        # a panel's one curve pair: the evaluation in purple; among several curves, the same colour dashed
        shade = EVAL_COLOR if second and color in SINGLE_CURVE_COLORS else color
        out.append(_combine(curves, runs, name, shade, band, dashed=second))
    return out


def seed_lines(runs: Runs, jobs: list[str]) -> list[Series]:
    """Each job's own length curve in light grey, under the mean (one legend entry for all):
    where seeds differ as much as at depth 0, the mean alone hides who learned."""
    if len(jobs) < 2:
        return []
    return grey_lines([thin(runs.length_curves(job)[0][1]) for job in jobs])


def grey_lines(curves: list[Curve]) -> list[Series]:
    """Each curve in light grey, one legend entry ("each seed") for all."""
    return [Series("each seed" if i == 0 else "", c.x, c.y, color=SEED_LINE_COLOR) for i, c in enumerate(curves)]


def field_series(runs: Runs, jobs: list[str], column: str, label: str, color: str | None = None) -> Series:
    """Rolling mean of an episode column (a teammate's reward, contacts, ...) over ``jobs``."""
    curves = [runs.episode_field_curve(job, column) for job in jobs]
    return _combine(curves, runs, label, color, band=True)


def _combine(curves: list[Curve], runs: Runs, label: str, color, band: bool, dashed: bool = False,
             grid: np.ndarray | None = None) -> Series:
    """One curve as it is, or the mean over seeds with the band ``runs.options.band`` asks for,
    at the points of ``grid`` (default: the runs' step grid)."""
    if len(curves) == 1:
        curve = thin(curves[0])
        return Series(label, curve.x, curve.y, None, color, dashed)
    kind = runs.options.band
    stats = seed_band(curves, runs.grid if grid is None else grid, bootstrap=band and kind == "bootstrap")
    # a mean over seeds only where every seed has a value: where some have stopped (a job that
    # ended at stop_at_eval_length) or are still running, the rest's mean is another quantity
    keep = stats.n == len(curves)
    suffix = f" (mean of {len(curves)} seeds)"
    low, high = (stats.low, stats.high) if kind == "bootstrap" else (stats.mean - stats.std, stats.mean + stats.std)
    return Series(label + suffix, stats.x[keep], stats.mean[keep], (low[keep], high[keep]) if band else None, color,
                  dashed, BAND_KINDS[kind])


def increment_markers(runs: Runs, job: str) -> list[Markers]:
    """A red diamond at each increment of ``job``, on its (first) length curve."""
    steps = runs.increments(job)
    if not len(steps):
        return []
    _, curve = runs.length_curves(job)[0]
    return [Markers("depth increment", steps.astype(float), values_at(thin(curve), steps))]   # on the drawn line


def delta_line(delta) -> list[tuple[float, str]]:
    return [(float(delta), f"delta = {fmt(delta)} (evaluation length that triggers an increment)")]


# ----------------------------------------------------------------------------- experiments

def stationary_figures(runs: Runs) -> list[FigureData | Skipped]:
    out: list[FigureData | Skipped] = []
    depths = runs.values(INIT_DEPTH)
    have = ", ".join(fmt(d) for d in depths) or "none"
    for figure in thesis_figures(STATIONARY, "fixed-depth"):
        number, depth, stem = figure.number, figure.grid["depth"], figure.stem + runs.suffix
        jobs = runs.where(curriculum__init_depth=depth)
        if not jobs:
            out.append(Skipped(stem, number, f"no stationary job with curriculum.init_depth = {depth} (depths here: {have})"))
            continue
        panel = Panel(figure.shows, length_label(runs.options),
                      series=seed_lines(runs, jobs) + length_series(runs, jobs, f"depth {depth}", "tab:blue"),
                      hlines=RANDOM_PLAY_LINE, ylim=LENGTH_RANGE)
        each = (" Each seed's curve in grey; the mean over seeds (blue) where every seed has a value."
                if len(jobs) > 1 else "")
        out.append(FigureData(stem, number, f"Fig. {number}: 1v1 self-play PPO, depth fixed at {depth}{runs.facet}",
                              f"Episode length of {len(jobs)} stationary run(s) at depth {depth} over environment steps.{each}",
                              [panel], jobs))
    (figure,) = thesis_figures(STATIONARY, "depths")
    number, stem, thesis_depths = figure.number, figure.stem + runs.suffix, figure.grid["depths"]
    shallow = [d for d in depths if d < 24]
    if len(shallow) < 2:
        out.append(Skipped(stem, number, "needs stationary jobs at two or more depths below 24 "
                                         f"(thesis: {', '.join(map(fmt, thesis_depths))}); here: {have}"))
    else:
        jobs = [j for d in shallow for j in runs.where(curriculum__init_depth=d)]
        series = [s for i, d in enumerate(shallow)
                  for s in length_series(runs, runs.where(curriculum__init_depth=d), f"depth {fmt(d)}", f"C{i}", band=False)]
        for i, line in enumerate(series):   # lines that lie on each other stay visible: one style each
            line.style = LINE_STYLES[i % len(LINE_STYLES)]
        missing = [d for d in thesis_depths if d not in shallow]
        note = f" The thesis also shows depth(s) {', '.join(map(str, missing))}, not in this sweep." if missing else ""
        out.append(FigureData(stem, number, f"Fig. {number}: stationary training at different fixed depths{runs.facet}",
                              "Episode length per fixed depth: the wider the court, the slower the learning." + note,
                              [Panel("One curve per fixed depth", length_label(runs.options), series=series,
                                     hlines=RANDOM_PLAY_LINE, ylim=LENGTH_RANGE)], jobs))
    return out


def incremental_figures(runs: Runs) -> list[FigureData | Skipped]:
    out: list[FigureData | Skipped] = []
    deltas, etas = runs.values(DELTA), runs.values(ETA)
    out += _single_runs_figure(runs)
    for delta in sorted(set(deltas) | set(THESIS_DELTAS)):
        out += _delta_figures(runs, delta, etas)
    out.append(recall_figure(runs))
    return out


def recall_figure(runs: Runs) -> FigureData | Skipped:
    """No forgetting, drawn: each job's final policy evaluated at every depth by ``slimebot eval``
    (:func:`slimebot.results.jobfacts.final_recall`), mean length against the depth played, one
    panel per (delta, eta) cell. A line that stays at its depth-24 level: nothing forgotten."""
    stem = "fig-recall" + runs.suffix
    recalls = {j: final_recall(runs.sweep.job_topic(RECALL, j)) for j in runs.job_ids} if RECALL in runs.sweep.loaded else {}
    evaluated = [j for j, r in recalls.items() if len(r)]
    if not evaluated:
        return Skipped(stem, "", "needs the final policies evaluated at several depths: `slimebot eval JOB_DIR --depths 0 4 8 12 16 20 24`")
    panels = []
    for delta in runs.values(DELTA):
        for eta in runs.values(ETA):
            cell = [j for j in runs.where(curriculum__delta=delta, curriculum__eta=eta) if j in evaluated]
            if not cell:
                continue
            curves = [Curve(recalls[j]["depth"].to_numpy(dtype=float), recalls[j]["mean_length"].to_numpy(dtype=float))
                      for j in cell]
            depths = np.unique(np.concatenate([c.x for c in curves]))
            lines = grey_lines(curves) if len(curves) > 1 else []
            panels.append(Panel(f"delta {fmt(delta)}, eta {fmt(eta)}: {len(cell)} final polic{'y' if len(cell) == 1 else 'ies'}",
                                "mean evaluation length", "depth the final policy plays at",
                                series=lines + [_combine(curves, runs, "final policy", "tab:blue", True, grid=depths)],
                                hlines=RANDOM_PLAY_LINE, ylim=LENGTH_RANGE, x_steps=False))
    return FigureData(stem, "", f"No forgetting: each final policy evaluated at every depth{runs.facet}",
                      "Mean episode length of 100 games against the job's last champion at each depth, by the "
                      "final policy of each incremental job (`slimebot eval`); each seed in grey, the mean over "
                      "seeds in blue where every seed was evaluated at that depth. The thesis (6.3) expects "
                      "a policy trained to depth 24 to keep playing the earlier depths.", panels, evaluated, columns=1)


def _name(runs: Runs, figure: ThesisFigure | None, experiment: str, form: str, extra_stem: str) -> tuple[str, str, str]:
    """Number, file stem and title prefix of a thesis figure; for None, of an extra figure of that form."""
    if figure is not None:
        return figure.number, figure.stem + runs.suffix, f"Fig. {figure.number}: "
    return "", extra_stem + runs.suffix, f"In the form of Fig. {thesis_figures(experiment, form)[0].number}: "


def _single_runs_figure(runs: Runs) -> list[FigureData | Skipped]:
    (figure,) = thesis_figures(INCREMENTAL, "single-runs")
    number, stem, delta, eta = figure.number, figure.stem + runs.suffix, figure.grid["delta"], figure.grid["eta"]
    jobs = runs.where(curriculum__delta=delta, curriculum__eta=eta)
    if not jobs:
        return [Skipped(stem, number, f"no incremental job with curriculum.delta = {fmt(delta)} and curriculum.eta = {fmt(eta)}")]
    ranked = sorted(jobs, key=lambda j: (runs.reached_full_at(j), -runs.final_depth(j)))
    chosen = [("(a) fastest seed", ranked[0])] + ([("(b) slowest seed", ranked[-1])] if len(ranked) > 1 else [])
    panels = [Panel(f"{tag}: seed {fmt(runs.value(job, SEED))}, {runs.depth_summary(job)}", length_label(runs.options),
                    series=length_series(runs, [job], "episode length", "tab:blue"),
                    markers=increment_markers(runs, job), hlines=delta_line(delta))
              for tag, job in chosen]
    return [FigureData(stem, number, f"Fig. {number}: incremental training of single runs, delta = {fmt(delta)}, "
                                     f"eta = {fmt(eta)}{runs.facet}",
                       f"The fastest and the slowest of {len(jobs)} seed(s) to reach full depth; a red diamond marks "
                       "each depth increment.", panels, [job for _, job in chosen], columns=1)]


def _delta_figures(runs: Runs, delta, etas: list) -> list[FigureData | Skipped]:
    out: list[FigureData | Skipped] = []
    panels_number, panels_stem, panels_label = _name(runs, thesis_figure(INCREMENTAL, "eta-panels", delta=delta),
                                                     INCREMENTAL, "eta-panels", f"fig-extra-delta{fmt(delta)}-etas")
    compare_number, compare_stem, compare_label = _name(runs, thesis_figure(INCREMENTAL, "eta-means", delta=delta),
                                                        INCREMENTAL, "eta-means", f"fig-extra-delta{fmt(delta)}-compare")
    seed_figures = thesis_figures(INCREMENTAL, "seeds", delta=delta)   # the thesis's, one per eta
    by_eta = {eta: runs.where(curriculum__delta=delta, curriculum__eta=eta) for eta in etas}
    by_eta = {eta: jobs for eta, jobs in by_eta.items() if jobs}
    if not by_eta:
        reason = f"no incremental job with curriculum.delta = {fmt(delta)} (deltas here: {', '.join(map(fmt, runs.values(DELTA)))})"
        out += [Skipped(panels_stem, panels_number, reason), Skipped(compare_stem, compare_number, reason)]
        out += [Skipped(figure.stem + runs.suffix, figure.number, reason) for figure in seed_figures]
        return out
    panels = [Panel(f"({chr(97 + i)}) eta = {fmt(eta)} ({len(jobs)} seed{'s' if len(jobs) > 1 else ''})",
                    length_label(runs.options), series=length_series(runs, jobs, "episode length", "tab:blue"),
                    hlines=delta_line(delta))
              for i, (eta, jobs) in enumerate(by_eta.items())]
    all_jobs = [j for jobs in by_eta.values() for j in jobs]
    out.append(FigureData(panels_stem, panels_number,
                          f"{panels_label}incremental training, delta = {fmt(delta)}, one panel per eta{runs.facet}",
                          f"Mean episode length over the seeds of each eta, with a band: the "
                          f"{BAND_KINDS[runs.options.band]}.",
                          panels, all_jobs, columns=min(3, len(panels))))
    series = [s for i, (eta, jobs) in enumerate(by_eta.items())
              for s in length_series(runs, jobs, f"eta = {fmt(eta)}", f"C{i}", band=False)]
    out.append(FigureData(compare_stem, compare_number,
                          f"{compare_label}the means of each eta compared, delta = {fmt(delta)}{runs.facet}",
                          "The mean curves of the previous figure on one plot.",
                          [Panel("Mean over seeds, one curve per incremental step eta", length_label(runs.options),
                                 series=series, hlines=delta_line(delta))], all_jobs))
    for eta in sorted(set(by_eta) | {figure.grid["eta"] for figure in seed_figures}):
        number, stem, label = _name(runs, thesis_figure(INCREMENTAL, "seeds", delta=delta, eta=eta), INCREMENTAL, "seeds",
                                    f"fig-extra-delta{fmt(delta)}-eta{fmt(eta)}-seeds")
        jobs = by_eta.get(eta, [])
        if not jobs:
            out.append(Skipped(stem, number, f"no incremental job with curriculum.delta = {fmt(delta)} and curriculum.eta = {fmt(eta)}"))
            continue
        panels = [Panel(f"seed {fmt(runs.value(j, SEED))}: {runs.depth_summary(j)}", length_label(runs.options),
                        series=length_series(runs, [j], "episode length", "tab:blue"),
                        markers=increment_markers(runs, j), hlines=delta_line(delta), legend=i == 0)
                  for i, j in enumerate(jobs)]
        out.append(FigureData(stem, number, f"{label}every seed, delta = {fmt(delta)}, eta = {fmt(eta)}{runs.facet}",
                              "One panel per seed; a red diamond marks each depth increment.",
                              panels, jobs, columns=min(5, len(panels))))
    return out


def team_figures(runs: Runs, experiment: str) -> list[FigureData | Skipped]:
    out: list[FigureData | Skipped] = []
    rewards = runs.values(REWARD)
    teammates = AGENT_NAMES["2v2"]
    where = "in 2D (depth fixed)" if experiment == TEAM_2D else "in 3D with the depth curriculum"
    for reward in sorted(set(rewards) | {figure.grid["reward"] for figure in thesis_figures(experiment)}):
        named = [_name(runs, thesis_figure(experiment, form, reward=reward), experiment, form,
                       f"fig-extra-{experiment}-{reward}-{part}")
                 for form, part in (("team-length", "length"), ("team-behaviour", "behaviour"))]
        numbers, stems, labels = zip(*named)
        jobs = runs.where(env__reward=reward)
        if not jobs:
            reason = f"no {experiment} job with env.reward = {reward!r} (rewards here: {', '.join(map(str, rewards)) or 'none'})"
            out += [Skipped(stem, number, reason) for stem, number in zip(stems, numbers)]
            continue
        seeds = f"{len(jobs)} seed{'s' if len(jobs) > 1 else ''}"

        def per_teammate(field: str) -> list[Series]:
            return [field_series(runs, jobs, f"{field}.{t}", f"{t} ({TEAMMATE_PLACES[i]})", TEAMMATE_COLORS[i])
                    for i, t in enumerate(teammates)]

        window = runs.options.window
        reward_label = f"{'shaped ' if reward == 'shaped' else ''}training reward per episode\n(rolling mean of {window})"
        contacts_label = f"ball contacts per episode\n(rolling mean of {window})"
        region_label = f"steps in the teammate's region\nper episode (rolling mean of {window})"
        single_3d = experiment == TEAM_3D and len(jobs) == 1
        deltas = {runs.value(j, DELTA) for j in jobs}
        length_panel = Panel("(a) episode length" + (" (red diamonds: depth increments)" if single_3d else ""),
                             length_label(runs.options), series=length_series(runs, jobs, "team", "tab:green"),
                             markers=increment_markers(runs, jobs[0]) if single_3d else [],
                             hlines=delta_line(deltas.pop()) if experiment == TEAM_3D and len(deltas) == 1 else [])
        first = FigureData(stems[0], numbers[0],
                           f"{labels[0]}2v2 team {where}, {reward} reward ({seeds}){runs.facet}",
                           "(a) The team's episode length; (b) each teammate's training reward. " + TEAMMATES_NOTE,
                           [length_panel, Panel("(b) reward per teammate", reward_label, series=per_teammate("reward"))],
                           jobs, columns=2, sharey=False)
        # Over seeds the seats average out (one seed's lazy teammate is another's busy one), so
        # each seed's curves are aligned by its dominant teammate (more contacts, last quarter).
        dominant = {j: dominant_teammate(runs.sweep.job_topic(EPISODE, j)) for j in jobs}

        def aligned(field: str) -> list[Series]:
            if len(jobs) == 1:
                return per_teammate(field)
            return [_combine([runs.episode_field_curve(j, f"{field}.{teammates[abs(dominant[j] - k)]}") for j in jobs],
                             runs, name, TEAMMATE_COLORS[k], band=True)
                    for k, name in enumerate(("the teammate with more contacts, per seed", "the other teammate"))]

        contacts = Panel("(a) ball contacts per teammate", contacts_label, series=aligned("contacts"))
        region = Panel("(b) time in the teammate's region", region_label, series=aligned("region_steps"))
        which = ("" if len(jobs) == 1 else " Curves aligned by each seed's dominant teammate: " + ", ".join(
            f"seed {fmt(runs.value(j, SEED))} {TEAMMATE_PLACES[dominant[j]]}" for j in jobs) + ".")
        panels = [contacts] if (experiment, reward) == (TEAM_3D, "common") else [contacts, region]
        if len(panels) == 1:
            contacts.title = "ball contacts per teammate"
        second = FigureData(stems[1], numbers[1],
                            f"{labels[1]}2v2 team {where}, {reward} reward: who plays the ball ({seeds}){runs.facet}",
                            "Ball contacts per episode of each teammate" + ("; time spent in the teammate's region." if len(panels) > 1 else ".")
                            + " " + TEAMMATES_NOTE + which,
                            panels, jobs, columns=len(panels), sharey=False)
        out += [first, second]
    return out


#: experiment -> the function drawing its figures (the thesis's, as THESIS_FIGURES lists them, and extras)
EXPERIMENT_FIGURES: dict[str, Callable[[Runs], list[FigureData | Skipped]]] = {
    STATIONARY: stationary_figures,
    INCREMENTAL: incremental_figures,
    TEAM_2D: lambda runs: team_figures(runs, TEAM_2D),
    TEAM_3D: lambda runs: team_figures(runs, TEAM_3D),
}
SERIES_KEYS = {STATIONARY: [INIT_DEPTH], INCREMENTAL: [DELTA, ETA], TEAM_2D: [REWARD], TEAM_3D: [REWARD]}


def experiment_runs(sweep: Sweep, experiment: str, options: FigureOptions) -> list[Runs]:
    """The jobs of one experiment, split into facets by any other key that varies among them."""
    jobs = sweep.jobs.loc[sweep.jobs["experiment"] == experiment, "job_id"].tolist()
    if not jobs:
        return []
    flat = {j: flatten_config(sweep.configs[j]) for j in jobs}
    keys = facet_keys(list(flat.values()), SERIES_KEYS[experiment])
    if not keys:
        return [Runs(sweep, jobs, options)]
    groups: dict[tuple, list[str]] = {}
    for j in jobs:
        groups.setdefault(tuple(flat[j].get(k) for k in keys), []).append(j)
    out = []
    for values, members in sorted(groups.items(), key=lambda kv: str(kv[0])):
        suffix = "_" + "_".join(f"{k}-{fmt(v)}" for k, v in zip(keys, values))
        facet = " [" + ", ".join(f"{k} = {fmt(v)}" for k, v in zip(keys, values)) + "]"
        out.append(Runs(sweep, members, options, suffix.replace("/", "-").replace(" ", ""), facet, tuple(keys)))
    return out


def swept_keys(runs: Runs) -> list[str]:
    """The keys splitting these jobs off that no thesis figure compares: a sweep's own question."""
    return [key for key in runs.facet_keys if key not in COVERED_KEYS]


def build_figures(sweep: Sweep, options: FigureOptions = FigureOptions()) -> list[FigureData | Skipped]:
    """Every figure of the thesis these logs support, and a reason for each one they do not.

    Jobs split off by a key no thesis figure compares get their thesis figures only with
    ``options.per_value`` (else one :class:`Skipped` per experiment says so): the comparison
    of that key's values (:mod:`slimebot.results.axes`) is what such a sweep asks.
    """
    out: list[FigureData | Skipped] = []
    for experiment in EXPERIMENTS:
        groups = experiment_runs(sweep, experiment, options)
        if not groups:
            out += [Skipped(figure.stem, figure.number, f"needs {WHAT_EXPERIMENT[experiment]}; this sweep has none")
                    for figure in thesis_figures(experiment)]
        swept = sorted({key for runs in groups for key in swept_keys(runs)})
        if swept and not options.per_value:
            groups = [runs for runs in groups if not swept_keys(runs)]
            out.append(Skipped(f"{experiment} figures per value", "",
                               f"the thesis's {experiment} figures per value of {', '.join(swept)}: drawn only with "
                               f"--per-value-figures (the comparison of each value, fig-axis-*, leads the report)"))
        for runs in groups:
            out += EXPERIMENT_FIGURES[experiment](runs)
    return out


def per_value_figures(sweep: Sweep, options: FigureOptions = FigureOptions()) -> list[FigureData | Skipped]:
    """The thesis's figures of the jobs that :func:`build_figures` leaves to ``per_value``:
    one set per value of the keys no thesis figure compares."""
    out: list[FigureData | Skipped] = []
    for experiment in EXPERIMENTS:
        for runs in experiment_runs(sweep, experiment, options):
            if swept_keys(runs):
                out += EXPERIMENT_FIGURES[experiment](runs)
    return out
