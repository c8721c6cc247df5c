"""Times to an event as right-censored data: Kaplan-Meier estimates with lifelines.

The time to full depth (eq. 6.4) is unknown for a run that ended, or is still running,
before it got there: it is *right-censored* at the run's last step. Averaging only the runs
that got there is biased towards the fast ones. The Kaplan-Meier estimator uses every run:
the share of runs still short of the event after ``t`` steps (the survival curve), and its
median with a 95% interval. A median that the data cannot reach is ``inf`` (more than half
of the runs were censored first), and an upper bound of ``inf`` says the interval is open.

:func:`km_table` gives, for each (delta, eta) of the eq. 6.4 times
(:func:`slimebot.results.table.job_times`), the median steps to full depth and its interval;
:func:`survival_figure` draws the curves, one panel per delta; :func:`leaving_figure`, the
stationary depth-0 seeds' times to leave random play and to play near-optimally (does a
seed stuck at random play leave later, or never?).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from slimebot.results.curves import Curve, held_until
from slimebot.results.figure_data import FigureData, Panel, Series, Skipped
from slimebot.results.figures import Runs, fmt, millions
from slimebot.results.jobfacts import first_eval_reaching
from slimebot.runlog.format import EVAL

ETA_COLORS = ("tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple", "tab:brown")


@dataclass(frozen=True)
class Estimate:
    """A Kaplan-Meier fit: the survival curve and its median (``inf``: not reached)."""

    n: int
    events: int
    median: float
    low: float                  # 95% interval of the median
    high: float
    timeline: np.ndarray        # steps at which the curve steps down (0 first)
    survival: np.ndarray        # share still short of the event just after each step


def durations(times: pd.DataFrame, measure: str) -> tuple[np.ndarray, np.ndarray]:
    """Each run's time (the step it got there, else the last step it reached) and whether it got there."""
    observed = times[measure].notna().to_numpy()
    duration = np.where(observed, times[measure].to_numpy(dtype=float), times["steps_done"].to_numpy(dtype=float))
    return duration, observed


def kaplan_meier(duration: np.ndarray, observed: np.ndarray) -> Estimate:
    """The Kaplan-Meier estimate of runs with these times (``observed``: the event happened)."""
    duration, observed = np.asarray(duration, dtype=float), np.asarray(observed, dtype=bool)
    if len(duration) == 0:
        return Estimate(0, 0, np.inf, np.inf, np.inf, np.zeros(1), np.ones(1))
    # lifelines (and scipy under it) takes a second to import: only when an estimate is made,
    # so that `slimebot figures --help` and the loaders stay quick
    from lifelines import KaplanMeierFitter
    from lifelines.utils import median_survival_times

    fit = KaplanMeierFitter().fit(duration, event_observed=observed, alpha=0.05)
    interval = median_survival_times(fit.confidence_interval_).to_numpy(dtype=float).ravel()
    curve = fit.survival_function_
    return Estimate(n=len(duration), events=int(observed.sum()), median=float(fit.median_survival_time_),
                    low=float(interval[0]), high=float(interval[1]),
                    timeline=curve.index.to_numpy(dtype=float), survival=curve.iloc[:, 0].to_numpy(dtype=float))


def km_table(times: pd.DataFrame, measure: str = "full_depth") -> pd.DataFrame:
    """One row per (delta, eta): seeds, how many got there, the median steps and its 95% interval."""
    rows = []
    for (delta, eta), cell in times.groupby(["delta", "eta"], sort=True):
        est = kaplan_meier(*durations(cell, measure))
        rows.append({"delta": delta, "eta": eta, "seeds": est.n, "reached": est.events,
                     "median": est.median, "ci_low": est.low, "ci_high": est.high,
                     "last_step": float(cell["steps_done"].max())})
    return pd.DataFrame(rows)


def steps_text(value: float, last_step: float) -> str:
    """``7.3M``; a median or bound the data do not reach: ``> 4M`` (beyond the last step seen)."""
    return f"> {millions(last_step)}" if not np.isfinite(value) else millions(value)


def km_markdown(times: pd.DataFrame, measure: str = "full_depth") -> str:
    table = km_table(times, measure)
    lines = ["| delta | eta | seeds | got there | median steps to full depth | 95% interval |", "|---:|---:|---:|---:|---|---|"]
    for r in table.to_dict("records"):
        lines.append(f"| {fmt(r['delta'])} | {fmt(r['eta'])} | {r['seeds']} | {r['reached']} | "
                     f"{steps_text(r['median'], r['last_step'])} | "
                     f"[{steps_text(r['ci_low'], r['last_step'])}, {steps_text(r['ci_high'], r['last_step'])}] |")
    lines += ["", "Kaplan-Meier estimates: a run that ended (or is still running) short of full depth counts as "
              "censored at its last step, not as a failure and not dropped. A median of \"> N\" means more than half "
              "of the runs had not got there by the last step seen; an interval bound of \"> N\" is open."]
    return "\n".join(lines)


def step_curve(est: Estimate) -> tuple[np.ndarray, np.ndarray]:
    """The survival curve as a line that steps down at each event (for a plain line plot)."""
    x = np.repeat(est.timeline, 2)[1:]
    y = np.repeat(est.survival, 2)[:-1]
    return x, y


def held_curve(est: Estimate, last_step: float) -> tuple[np.ndarray, np.ndarray]:
    """:func:`step_curve`, holding its last level up to the last step seen (a curve that ends
    at its last event would hide the censored runs' time)."""
    held = held_until(Curve(*step_curve(est)), last_step)
    return held.x, held.y


def survival_figure(times: pd.DataFrame, stem: str, title: str, measure: str = "full_depth") -> FigureData:
    """One panel per delta: for each eta, the share of seeds not yet at full depth against steps."""
    panels = []
    etas = sorted(times["eta"].unique())
    for delta, by_delta in times.groupby("delta", sort=True):
        series = []
        for eta, cell in by_delta.groupby("eta", sort=True):
            est = kaplan_meier(*durations(cell, measure))
            last = float(cell["steps_done"].max())
            x, y = held_curve(est, last)
            median = steps_text(est.median, last)
            series.append(Series(f"eta {fmt(eta)}: median {median} ({est.events}/{est.n})", x, y,
                                 color=ETA_COLORS[etas.index(eta) % len(ETA_COLORS)]))
        panels.append(Panel(f"delta = {fmt(delta)}", "share of seeds not yet at full depth", series=series,
                            hlines=[(0.5, "median")]))
    return FigureData(stem, "", title,
                      "Kaplan-Meier survival curves of the time to full depth (eq. 6.4): a run that ended short of "
                      "full depth is censored at its last step. Where a curve crosses 0.5 is the median.",
                      panels, times["job_id"].tolist(), columns=min(len(panels), 2), sharey=True)


def leaving_figure(runs: Runs, lengths: dict[float, str], stem: str = "fig-km-depth0") -> FigureData | Skipped:
    """The stationary depth-0 seeds: for each evaluation length in ``lengths`` (length ->
    what reaching it means), the Kaplan-Meier share of seeds whose evaluations have not yet
    reached it, against steps. A seed stopped or still running short of it is censored at
    its last step, so a curve that stays flat to the end says: these seeds did not get there
    in the steps they had, not that they never would."""
    stem += runs.suffix
    jobs = runs.where(curriculum__init_depth=0.0)
    if not jobs:
        return Skipped(stem, "", "needs stationary jobs at depth 0")
    done = runs.sweep.jobs.set_index("job_id")["steps_done"]
    last = float(max(done[j] for j in jobs))
    series = []
    for i, (length, meaning) in enumerate(sorted(lengths.items())):
        steps = np.array([first_eval_reaching(runs.sweep.job_topic(EVAL, j), length) for j in jobs], dtype=float)
        observed = ~np.isnan(steps)
        est = kaplan_meier(np.where(observed, steps, [float(done[j]) for j in jobs]), observed)
        x, y = held_curve(est, last)
        series.append(Series(f"{meaning} (an evaluation of {length:g}): median {steps_text(est.median, last)} "
                             f"({est.events}/{est.n})", x, y, color=ETA_COLORS[i % len(ETA_COLORS)]))
    return FigureData(stem, "", f"Stationary depth 0: when each seed leaves random play{runs.facet}",
                      "Kaplan-Meier share of the depth-0 seeds whose evaluations have not yet reached a length, "
                      "against steps; a seed that ended short of it is censored at its last step. A curve that "
                      "stays above 0 to the last step: those seeds did not get there within their budget.",
                      [Panel("stationary depth 0", "share of seeds not yet there", series=series,
                             hlines=[(0.5, "median")], ylim=(0.0, 1.05))], jobs)
