"""Which thesis experiment a job belongs to, and which config keys make a sweep's grid.

Nothing here reads the orchestrator's queue: everything comes from the jobs' own configs
(``job.toml``, the TOML layout of ``docs/design.md``; the loaders read a folder written
before 0.2.0 in the current layout), so figures can be made from any results folder, even
one copied away from the machine that ran it.

Experiments (``docs/experiments.md``):

- ``stationary``: 1v1, the depth never changes (``curriculum.stuck = true``).
- ``incremental``: 1v1, the depth grows by ``curriculum.eta`` when the evaluation reaches
  ``curriculum.delta`` (Algorithm 6.3).
- ``team-2d``: 2v2 with a fixed depth.
- ``team-3d``: 2v2 with the depth curriculum.
"""

from __future__ import annotations

from typing import Any, Iterable

from slimebot.runlog.config_keys import RESUMABLE_KEYS, dotted_items

STATIONARY, INCREMENTAL, TEAM_2D, TEAM_3D = "stationary", "incremental", "team-2d", "team-3d"
EXPERIMENTS = (STATIONARY, INCREMENTAL, TEAM_2D, TEAM_3D)

DELTA, ETA, SEED, INIT_DEPTH, REWARD, MODE, STUCK = (
    "curriculum.delta", "curriculum.eta", "seed", "curriculum.init_depth", "env.reward", "mode", "curriculum.stuck")
# always shown as grid columns, even where a sweep keeps them constant
WELL_KNOWN_KEYS = (DELTA, ETA, SEED, INIT_DEPTH, REWARD, MODE, STUCK)
# keys that name a job, or say how far it ran, rather than describe it: a sweep whose
# budget was raised for some jobs (continued in place) is not split by its horizons
IDENTITY_KEYS = ("name", *RESUMABLE_KEYS)
# what the thesis's figures compare (or what decides which experiment a job is); any other
# key a sweep varies is its own question (slimebot.results.axes compares its values)
COVERED_KEYS = (*WELL_KNOWN_KEYS, "curriculum.incremental", *IDENTITY_KEYS)



def flatten_config(config: dict[str, Any]) -> dict[str, Any]:
    """``{"curriculum": {"eta": 4}}`` -> ``{"curriculum.eta": 4}``; lists become tuples
    (comparable, hashable)."""
    return {key: tuple(value) if isinstance(value, list) else value for key, value in dotted_items(config).items()}


def is_stationary(config: dict[str, Any]) -> bool:
    """Whether the depth stays fixed: ``curriculum.stuck`` true, or ``curriculum.incremental`` false."""
    curriculum = config.get("curriculum", {})
    return bool(curriculum.get("stuck", False)) or curriculum.get("incremental", True) is False


def irrelevant_keys(config: dict[str, Any]) -> tuple[str, ...]:
    """The grid keys whose value does not act in this job, shown blank in its rows: a depth
    that never grows has no ``delta`` to reach nor ``eta`` to add (a stationary or 2D team
    job), and a job at full depth from the start (``incremental = false``) no initial depth.
    So a groupby by delta and eta never mixes those jobs in with the incremental ones."""
    if not is_stationary(config):
        return ()
    if config.get("curriculum", {}).get("incremental", True) is False:
        return (DELTA, ETA, INIT_DEPTH)
    return (DELTA, ETA)


def experiment_of(config: dict[str, Any]) -> str:
    """The thesis experiment a job's config belongs to (one of ``EXPERIMENTS``)."""
    team = str(config.get("mode", "1v1")) == "2v2"
    if is_stationary(config):
        return TEAM_2D if team else STATIONARY
    return TEAM_3D if team else INCREMENTAL


def grid_keys(flat_configs: list[dict[str, Any]]) -> list[str]:
    """The keys that vary across a sweep's jobs, plus the well-known ones present, in a stable order."""
    present = set().union(*flat_configs) if flat_configs else set()
    varying = {k for k in present
               if k not in IDENTITY_KEYS and len({_hashable(c.get(k)) for c in flat_configs}) > 1}
    known = [k for k in WELL_KNOWN_KEYS if k in present or k in varying]
    return known + sorted(varying - set(known))


def facet_keys(flat_configs: list[dict[str, Any]], series_keys: Iterable[str]) -> list[str]:
    """Varying keys that a figure must split on: not its series keys, not the seed, and not
    merely a function of those (a per-seed ``ppo.seed``, a ``name`` per job).

    Jobs that differ in such a key are not repeats of each other, so they are drawn in
    separate figures rather than averaged together.
    """
    series = [k for k in series_keys] + [SEED]
    facets = []
    for key in grid_keys(flat_configs):
        if key in series or key in IDENTITY_KEYS:
            continue
        by_series: dict[tuple, set] = {}
        for c in flat_configs:
            by_series.setdefault(tuple(_hashable(c.get(k)) for k in series), set()).add(_hashable(c.get(key)))
        if any(len(values) > 1 for values in by_series.values()):
            facets.append(key)
    return facets


def _hashable(value: Any) -> Any:
    return tuple(value) if isinstance(value, list) else value
