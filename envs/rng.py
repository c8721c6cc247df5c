"""Counter-based random numbers, one independent stream per game, drawn for many games at once.

A game's serve needs three uniforms. Drawing them from one ``np.random.Generator`` per game
would need a Python loop over the games that scored; a counter-based generator instead
computes ``uniform(seed, counter)`` for every game in a handful of vectorized integer
operations, so N games stepped together draw exactly what N single games would.

The hash is SplitMix64 (Steele, Lea and Flood, 2014), applied twice: once to the game's
seed to make its key, once to key + counter.
"""

from __future__ import annotations

import numpy as np

_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_MIX1 = np.uint64(0xBF58476D1CE4E5B9)
_MIX2 = np.uint64(0x94D049BB133111EB)
_S30, _S27, _S31, _S11 = (np.uint64(s) for s in (30, 27, 31, 11))


def splitmix64(x: np.ndarray) -> np.ndarray:
    """The SplitMix64 finaliser of ``x + golden`` (uint64 in, uint64 out; wraps on overflow)."""
    with np.errstate(over="ignore"):
        z = np.asarray(x, dtype=np.uint64) + _GOLDEN
        z = (z ^ (z >> _S30)) * _MIX1
        z = (z ^ (z >> _S27)) * _MIX2
    return z ^ (z >> _S31)


def stream_keys(seeds: np.ndarray) -> np.ndarray:
    """The key of each game's stream, from its integer seed."""
    return splitmix64(np.asarray(seeds).astype(np.uint64))


def uniforms(keys: np.ndarray, counters: np.ndarray, width: int) -> np.ndarray:
    """``width`` uniforms in [0, 1) per stream: draws ``counters*width ... +width-1`` of each key.

    Returns an array of shape ``keys.shape + (width,)``.
    """
    with np.errstate(over="ignore"):
        index = np.asarray(counters, dtype=np.uint64)[..., None] * np.uint64(width) + np.arange(width, dtype=np.uint64)
        bits = splitmix64(np.asarray(keys, dtype=np.uint64)[..., None] + index * _GOLDEN)
    return (bits >> _S11).astype(np.float64) * (1.0 / 9007199254740992.0)
