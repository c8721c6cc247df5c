"""The statistics behind every verdict and band: one of each kind, used everywhere.

- :func:`share_interval`: the Clopper-Pearson (exact binomial) 95% interval of a share of
  seeds, ``k`` of ``n``;
- :func:`bootstrap_interval`: the percentile bootstrap 95% interval of a statistic of seeds,
  resampling the seeds with replacement within each stratum (one stratum: the plain
  bootstrap of a mean); the eq. 6.4 table, the claims and the figures' bands all use it;
- :func:`logrank_p`: the log-rank test that two groups' times to an event (right-censored:
  a seed that never got there counts as censored at its last step) come from one curve;
- :func:`permutation_p`: the one-sided permutation test that one group's values exceed
  another's, by the difference of their means.

Every random draw has a fixed seed, so a report made twice from the same logs is the same.
"""

from __future__ import annotations

import functools
import itertools
import warnings
from typing import Callable, Mapping

import numpy as np

CONFIDENCE = 0.95
RESAMPLES = 10_000          # bootstrap resamples and random permutations
SEED = 0


def share_interval(k: int, n: int, confidence: float = CONFIDENCE) -> tuple[float, float]:
    """Clopper-Pearson interval of a share ``k / n`` (two-sided, ``confidence``): (0, 1) for n = 0."""
    if n == 0:
        return 0.0, 1.0
    from scipy.stats import beta  # scipy takes a second to import: only when a verdict is made

    a = (1 - confidence) / 2
    low = 0.0 if k == 0 else float(beta.ppf(a, k, n - k + 1))
    high = 1.0 if k == n else float(beta.ppf(1 - a, k + 1, n - k))
    return low, high


@functools.lru_cache(maxsize=None)   # every claim's test text asks it again; the answer never changes
def deciding_counts(level: float, n: int) -> tuple[list[int], list[int]]:
    """Which counts of ``n`` seeds make a share test at ``level`` hold (the interval above it) and
    which make it fail (below it): ``(holds, fails)``; every other count is undecided."""
    holds = [k for k in range(n + 1) if share_interval(k, n)[0] > level]
    fails = [k for k in range(n + 1) if share_interval(k, n)[1] < level]
    return holds, fails


def bootstrap_interval(samples: np.ndarray | Mapping[object, np.ndarray],
                       statistic: Callable | None = None, resamples: int = RESAMPLES,
                       seed: int = SEED) -> tuple[float, float]:
    """Percentile bootstrap 95% interval of ``statistic`` (default: the mean of one sample).

    ``samples`` is one array of per-seed values, or a mapping stratum -> array (the cells of
    a grid): each resample draws every stratum's seeds with replacement, keeping its size,
    and ``statistic`` gets the resampled mapping. (NaN, NaN) where a stratum is empty. A 2-D
    array [seeds, points] (curves on a grid) gives each point's interval of the mean, as
    two arrays: the figures' bands."""
    rng = np.random.default_rng(seed)
    if not isinstance(samples, Mapping):
        values = np.asarray(samples, dtype=float)
        if len(values) == 0:
            return np.nan, np.nan
        if statistic is None and values.ndim == 2:   # seeds x points: each point's mean, NaN seeds skipped
            return _column_means_interval(values, rng, resamples)
        if statistic is None:      # the mean of one sample: all resamples at once
            draws = values[rng.integers(0, len(values), (resamples, len(values)))].mean(axis=1)
        else:
            draws = np.array([statistic(drawn[None]) for drawn in _resampled({None: values}, rng, resamples)])
    else:
        strata = {key: np.asarray(v, dtype=float) for key, v in samples.items()}
        if any(len(v) == 0 for v in strata.values()) or statistic is None:
            return np.nan, np.nan
        draws = np.array([statistic(drawn) for drawn in _resampled(strata, rng, resamples)])
    low, high = np.percentile(draws, [100 * (1 - CONFIDENCE) / 2, 100 * (1 + CONFIDENCE) / 2])
    return float(low), float(high)


def _resampled(strata: dict[object, np.ndarray], rng: np.random.Generator, resamples: int, chunk: int = 1000):
    """The ``resamples`` resamples of ``strata``, one after the other: each a mapping stratum ->
    its seeds drawn with replacement (keeping its size), the indices drawn a chunk at a time.

    The draws are exactly those of drawing each resample's strata in turn, one
    ``rng.integers(0, len(v), len(v))`` per stratum: ``Generator.integers`` draws every index on
    its own from the same stream whether the bound is one number or one per index, so one call
    with each column's bound (the strata side by side) takes the same numbers in the same order."""
    sizes = [len(v) for v in strata.values()]
    bounds = np.repeat(np.asarray(sizes, dtype=np.int64), sizes)
    edges = np.cumsum([0, *sizes])
    for start in range(0, resamples, chunk):
        index = rng.integers(0, np.broadcast_to(bounds, (min(chunk, resamples - start), len(bounds))))
        drawn = {key: v[index[:, a:b]] for (key, v), a, b in zip(strata.items(), edges[:-1], edges[1:])}
        for i in range(len(index)):
            yield {key: d[i] for key, d in drawn.items()}


def _column_means_interval(values: np.ndarray, rng: np.random.Generator, resamples: int,
                           chunk: int = 500) -> tuple[np.ndarray, np.ndarray]:
    """Per column of ``values`` [seeds, points]: the interval of the mean over the seeds with a
    value there; the same resampled seeds for every column, drawn in chunks to bound memory."""
    n = len(values)
    draws = []
    with np.errstate(invalid="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)   # a resample of only NaN seeds: NaN
        for start in range(0, resamples, chunk):
            index = rng.integers(0, n, (min(chunk, resamples - start), n))
            draws.append(np.nanmean(values[index], axis=1))
        low, high = np.nanpercentile(np.concatenate(draws), [100 * (1 - CONFIDENCE) / 2, 100 * (1 + CONFIDENCE) / 2], axis=0)
    return low, high


def logrank_p(durations_a, observed_a, durations_b, observed_b) -> float:
    """Two-sided log-rank p-value that groups a and b share one time-to-event curve (NaN: a group is empty)."""
    from lifelines.statistics import logrank_test

    if not len(durations_a) or not len(durations_b):
        return np.nan
    result = logrank_test(np.asarray(durations_a, float), np.asarray(durations_b, float),
                          event_observed_A=np.asarray(observed_a, bool), event_observed_B=np.asarray(observed_b, bool))
    p = float(result.p_value)
    return 1.0 if np.isnan(p) else p   # no event in either group: nothing tells them apart


def permutation_p(a, b, resamples: int = RESAMPLES, seed: int = SEED) -> float:
    """One-sided p-value that the values of ``a`` are larger than ``b``'s: the share of relabellings
    of the pooled seeds whose difference of means is at least the observed one (every relabelling
    when there are few enough, else ``resamples`` random ones)."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    if not len(a) or not len(b):
        return np.nan
    pooled, n = np.concatenate([a, b]), len(a)
    observed = a.mean() - b.mean()
    combinations = itertools.combinations(range(len(pooled)), n)
    if _binomial(len(pooled), n) <= resamples:
        diffs = []
        for chosen in combinations:
            mask = np.zeros(len(pooled), bool)
            mask[list(chosen)] = True
            diffs.append(pooled[mask].mean() - pooled[~mask].mean())
        diffs = np.asarray(diffs)
    else:
        rng = np.random.default_rng(seed)
        perms = np.argsort(rng.random((resamples, len(pooled))), axis=1)
        shuffled = pooled[perms]
        diffs = shuffled[:, :n].mean(axis=1) - shuffled[:, n:].mean(axis=1)
    return float(np.mean(diffs >= observed - 1e-12))


def _binomial(n: int, k: int) -> int:
    from math import comb

    return comb(n, k)
