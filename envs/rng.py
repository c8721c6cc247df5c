"""Counter-based random numbers, one independent stream per game.

A game's serve needs three uniforms. Drawing them from one ``np.random.Generator`` per game
would tie the games to the order they are stepped in; a counter-based generator instead
computes ``uniform(key, draw)`` from the game's key and the draw's number alone, so N
games stepped together draw exactly what N single games would.

The hash is SplitMix64 (Steele, Lea and Flood, 2014), applied twice: once to the game's
seed to make its key, once to key + draw * golden. The functions are compiled
(:func:`slimebot.envs.jit.compiled`): the step's serve calls :func:`uniform` directly.
"""

from __future__ import annotations

import numpy as np

from slimebot.envs.jit import compiled

_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_MIX1 = np.uint64(0xBF58476D1CE4E5B9)
_MIX2 = np.uint64(0x94D049BB133111EB)
# uint64 shifts: a uint64 mixed with a signed integer would be promoted to float64
_S30, _S27, _S31, _S11 = (np.uint64(s) for s in (30, 27, 31, 11))
_UNIT = 1.0 / 9007199254740992.0  # 2**-53


@compiled
def splitmix64(x: np.uint64) -> np.uint64:
    """The SplitMix64 finaliser of ``x + golden`` (uint64 in, uint64 out; wraps on overflow)."""
    z = x + _GOLDEN
    z = (z ^ (z >> _S30)) * _MIX1
    z = (z ^ (z >> _S27)) * _MIX2
    return z ^ (z >> _S31)


@compiled
def uniform(key: np.uint64, draw: np.uint64) -> float:
    """Draw number ``draw`` of the stream ``key``: a uniform in [0, 1) with 53 random bits."""
    return np.float64(splitmix64(key + draw * _GOLDEN) >> _S11) * _UNIT


@compiled
def _keys(seeds: np.ndarray) -> np.ndarray:
    keys = np.empty(seeds.size, dtype=np.uint64)
    for i in range(seeds.size):
        keys[i] = splitmix64(seeds[i])
    return keys


def stream_keys(seeds: np.ndarray) -> np.ndarray:
    """The key of each game's stream, from its integer seed (uint64 [n])."""
    return _keys(np.asarray(seeds).astype(np.uint64).ravel())
