"""The numbers behind every curve: rolling means over episodes, values on a common step grid,
mean and standard deviation over seeds, and where an increment's red diamond sits.

Every function takes and returns plain numpy arrays, so each figure's data can be checked
in a test without drawing anything. The x axis is always the environment step.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from slimebot.results.stats import bootstrap_interval

DEFAULT_WINDOW = 100      # stable-baselines3 reports ep_len_mean over the last 100 episodes
GRID_POINTS = 400


@dataclass(frozen=True)
class Curve:
    """y against the environment step x (x increasing)."""

    x: np.ndarray
    y: np.ndarray

    def __len__(self) -> int:
        return len(self.x)


def rolling_mean(steps: np.ndarray, values: np.ndarray, window: int = DEFAULT_WINDOW) -> Curve:
    """The mean of the last ``window`` episodes (fewer at the start), at each episode's end step."""
    if window < 1:
        raise ValueError(f"rolling window must be at least 1 episode, not {window}")
    values = np.asarray(values, dtype=float)
    sums = np.cumsum(np.concatenate([[0.0], values]))
    n = np.arange(1, len(values) + 1)
    start = np.maximum(0, n - window)
    return Curve(np.asarray(steps), (sums[n] - sums[start]) / (n - start))


def step_grid(last_step: float, points: int = GRID_POINTS) -> np.ndarray:
    """``points`` evenly spaced steps from ``last_step / points`` to ``last_step``."""
    return np.linspace(last_step / points, last_step, points)


def on_grid(curve: Curve, grid: np.ndarray) -> np.ndarray:
    """The curve's latest value at or before each grid step; NaN before its first point and
    past its last one (a run still going, or shorter, does not extend its last value)."""
    if len(curve) == 0:
        return np.full(len(grid), np.nan)
    index = np.searchsorted(curve.x, grid, side="right") - 1
    values = curve.y[np.clip(index, 0, None)].astype(float)
    values[(index < 0) | (grid > curve.x[-1])] = np.nan
    return values


@dataclass(frozen=True)
class Band:
    """Over seeds at each grid step: the mean, one standard deviation, and the 95% bootstrap
    interval of the mean (``low``, ``high``); ``n`` seeds with a value there."""

    x: np.ndarray
    mean: np.ndarray
    std: np.ndarray
    n: np.ndarray
    low: np.ndarray
    high: np.ndarray


BAND_RESAMPLES = 2_000    # a band is drawn, not decided on: fewer resamples than a verdict's 10,000


def seed_band(curves: list[Curve], grid: np.ndarray, bootstrap: bool = True) -> Band:
    """Mean, sample standard deviation (ddof 1; 0 with one seed) and, with ``bootstrap``, the
    bootstrap interval of the mean (:func:`slimebot.results.stats.bootstrap_interval`; else NaN) across
    curves, point by point."""
    stacked = np.vstack([on_grid(c, grid) for c in curves]) if curves else np.full((0, len(grid)), np.nan)
    n = np.sum(~np.isnan(stacked), axis=0)
    with np.errstate(invalid="ignore", divide="ignore"):
        total = np.nansum(stacked, axis=0)
        mean = np.where(n > 0, total / np.maximum(n, 1), np.nan)
        squares = np.nansum((stacked - mean) ** 2, axis=0)
        std = np.where(n > 1, np.sqrt(squares / np.maximum(n - 1, 1)), np.where(n == 1, 0.0, np.nan))
    nothing = np.full(len(grid), np.nan)
    low, high = bootstrap_interval(stacked, resamples=BAND_RESAMPLES) if bootstrap and len(curves) else (nothing, nothing)
    return Band(grid, mean, std, n, np.asarray(low), np.asarray(high))


def held_until(curve: Curve, step: float) -> Curve:
    """The curve with its last value held until ``step``: a job that ended at ``step`` last
    knew that value (its episodes in progress then never finished). Without it, the mean over
    seeds near the end would leave out the seeds whose last episode ended earliest: the ones
    playing the longest episodes."""
    if len(curve) == 0 or curve.x[-1] >= step:
        return curve
    return Curve(np.append(curve.x, step), np.append(curve.y, curve.y[-1]))


def values_at(curve: Curve, steps: np.ndarray) -> np.ndarray:
    """The curve's value at given steps, as its drawn line passes there (linear between points;
    the first or last value outside them): where a red diamond sits on the line."""
    if len(curve) == 0:
        return np.full(len(steps), np.nan)
    return np.interp(np.asarray(steps, dtype=float), curve.x.astype(float), curve.y.astype(float))


def thin(curve: Curve, points: int = 2 * GRID_POINTS) -> Curve:
    """At most ``points`` samples of a long curve for drawing (the value at evenly spaced steps)."""
    if len(curve) <= points:
        return curve
    grid = np.linspace(curve.x[0], curve.x[-1], points)
    index = np.searchsorted(curve.x, grid, side="right") - 1     # the latest value at each drawn step
    return Curve(grid, curve.y[np.clip(index, 0, None)].astype(float))


# ----------------------------------------------------------------------------- per job

def episode_curve(episodes: pd.DataFrame, column: str = "length", window: int = DEFAULT_WINDOW) -> Curve:
    """Rolling mean of one episode column (``length``, ``reward.teammate-1``, ...) of one job."""
    if not len(episodes):
        return Curve(np.array([]), np.array([]))
    return rolling_mean(episodes["step"].to_numpy(), episodes[column].to_numpy(), window)


def eval_curve(evals: pd.DataFrame) -> Curve:
    """The mean evaluation episode length of one job at each evaluation."""
    if not len(evals):
        return Curve(np.array([]), np.array([]))
    return Curve(evals["step"].to_numpy(), evals["mean_length"].to_numpy(dtype=float))
