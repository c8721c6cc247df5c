"""A sweep file's jobs as it writes them: each grid point over the base, then each explicit
job over the base (``slimebot.orchestrator.sweep`` has the format).

This is only the expansion, with no job config validation (that is the trainer's,
``slimebot.agents.config``): ``slimebot.orchestrator.sweep`` validates every job it gives, and the analysis
(``slimebot.results.projection``) reads the thesis's program from its sweep files by it, without
the trainer.
"""

from __future__ import annotations

import copy
import itertools
import json
import re
from pathlib import Path
from typing import Any

from slimebot.runlog.config_keys import dotted_items, set_dotted
from slimebot.runlog.errors import UserInputError


def expand_jobs(data: dict[str, Any], source: Path | str, default_name: str) -> list[tuple[str, dict[str, Any]]]:
    """A sweep file's table -> its jobs as ``(readable id prefix, job dict)``: the grid's
    product over ``[base]``, then each ``[[jobs]]`` merged over it; with neither, the base
    alone (its prefix its ``name``, else ``default_name``)."""
    source = Path(source)
    base = sweep_table(data, "base", source)
    axes = _grid_axes(sweep_table(data, "grid", source), source)
    explicit = data.get("jobs", [])
    if not isinstance(explicit, list) or not all(isinstance(j, dict) for j in explicit):
        raise UserInputError(f"{source}: 'jobs' must be an array of tables ([[jobs]])")

    raw_jobs: list[tuple[str, dict[str, Any]]] = []
    if axes:
        keys = list(axes)
        for values in itertools.product(*(axes[k] for k in keys)):
            job = copy.deepcopy(base)
            for key, value in zip(keys, values):
                set_dotted(job, key, value)
            raw_jobs.append(("-".join(_id_part(k, v) for k, v in zip(keys, values)), job))
    for index, overrides in enumerate(explicit):
        job = deep_merge(base, overrides)
        label = overrides.get("name", f"job{index}")
        raw_jobs.append((_slug(str(label)), job))
    if not raw_jobs:
        raw_jobs.append((_slug(str(base.get("name", default_name))), copy.deepcopy(base)))
    return raw_jobs


def sweep_table(data: dict[str, Any], key: str, source: Path) -> dict[str, Any]:
    """The table ``key`` of a sweep file (empty if absent); anything else there is an error."""
    value = data.get(key, {})
    if not isinstance(value, dict):
        raise UserInputError(f"{source}: '{key}' must be a table ([{key}]), not {type(value).__name__}")
    return value


def _grid_axes(grid: dict[str, Any], source: Path) -> dict[str, list]:
    """The grid's axes as dotted key -> values; ``delta = [..]`` under ``[grid.curriculum]``
    and ``"curriculum.delta" = [..]`` are the same axis."""
    axes: dict[str, list] = {}
    for key, value in dotted_items(grid).items():
        if not isinstance(value, list):
            raise UserInputError(f"{source}: [grid] {key} must be a list of values, not {value!r}")
        if not value:
            raise UserInputError(f"{source}: [grid] {key} is empty; give it at least one value")
        if len({json.dumps(v, sort_keys=True) for v in value}) != len(value):
            raise UserInputError(f"{source}: [grid] {key} repeats a value: {value}")
        axes[key] = value
    return axes


def deep_merge(base: dict[str, Any], overrides: dict[str, Any]) -> dict[str, Any]:
    """A copy of ``base`` with ``overrides`` applied, tables merged key by key."""
    merged = copy.deepcopy(base)
    for key, value in overrides.items():
        if isinstance(value, dict) and isinstance(merged.get(key), dict):
            merged[key] = deep_merge(merged[key], value)
        else:
            merged[key] = copy.deepcopy(value)
    return merged


def _id_part(key: str, value: Any) -> str:
    """``("curriculum.delta", 1500)`` -> ``"delta1500"``; ``("env.reward", "shaped")`` ->
    ``"reward_shaped"``."""
    name = key.rsplit(".", 1)[-1]
    if isinstance(value, str):
        return _slug(f"{name}_{value}")
    if isinstance(value, bool):
        text = "true" if value else "false"
    elif isinstance(value, float) and value.is_integer():
        text = str(int(value))
    else:
        text = str(value)
    return _slug(name + text)


def _slug(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9.-]+", "_", text).strip("_.") or "job"
