"""Sweep files: a base job config, grid axes and explicit jobs, expanded to jobs with ids.

A sweep file (TOML)::

    [sweep]
    name = "thesis-incremental"          # the folder under --results (default: the file's stem)
    description = "Section 8.1.2"

    [base]                               # a job config (slimebot.agents.config.JobConfig keys)
    mode = "1v1"
    total_steps = 20_000_000

    [grid]                               # axes: a job key (dotted) -> its values
    "curriculum.delta" = [500, 800, 1500, 2500]
    "curriculum.eta" = [1, 4, 12]
    seed = [0, 1, 2]

    [[jobs]]                             # optional explicit jobs: overrides of [base]
    name = "long-run"
    total_steps = 40_000_000

The jobs are every point of the grid (the product of the axes, applied over the base) and
then each explicit job (applied over the base, not crossed with the grid). With neither,
the base is the one job. Every job is validated once, by the job config's own validation
(``JobConfig.from_dict``), and stored in its resolved form (``JobConfig.to_dict``); this
module adds only the sweep-level checks.

Job ids (``docs/log-format.md``) are readable and stable: the grid values, then a hash
of the job's config, e.g. ``delta1500-eta4-seed3-1f0c9a2e``. The same grid point always
maps to the same id (and folder); any change of its config gives a new id, except a
change of the keys that only say how far a job runs and how it is checkpointed
(``slimebot.runlog.layout.RESUMABLE_KEYS``: ``total_steps``, ``checkpoint_every``,
``tensorboard``), which the hash leaves out: a raised ``total_steps`` continues the
job in its folder.
"""

from __future__ import annotations

import copy
import hashlib
import itertools
import json
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from slimebot.agents.config import JobConfig, read_toml
from slimebot.runlog.errors import UserInputError
from slimebot.runlog.layout import RESUMABLE_KEYS, dotted_items, set_dotted

SWEEP_TABLES = {"sweep", "base", "grid", "jobs"}
SWEEP_KEYS = {"name", "description"}
_NAME_PATTERN = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._-]*$")


@dataclass(frozen=True)
class Job:
    """One expanded job: its id and its resolved config (a ``JobConfig.to_dict()``)."""

    id: str
    config: dict[str, Any]


@dataclass(frozen=True)
class Sweep:
    """A validated sweep file."""

    name: str
    description: str
    source: Path
    jobs: tuple[Job, ...]

    @property
    def job_ids(self) -> list[str]:
        return [job.id for job in self.jobs]


def read_sweep_file(path: Path | str) -> Sweep:
    """Read, expand and validate a sweep file. Raises ``ValueError`` naming the file and
    the key, ``FileNotFoundError`` if there is no such file."""
    path = Path(path)
    return parse_sweep(read_toml(path, "sweep file"), source=path)


def parse_sweep(data: dict[str, Any], source: Path | str) -> Sweep:
    """Expand and validate a sweep already read from TOML (``source`` names it in errors)."""
    source = Path(source)
    unknown = sorted(set(data) - SWEEP_TABLES)
    if unknown:
        raise UserInputError(f"{source}: unknown key(s) {unknown}; a sweep file has {sorted(SWEEP_TABLES)}")
    header = _table(data, "sweep", source)
    unknown = sorted(set(header) - SWEEP_KEYS)
    if unknown:
        raise UserInputError(f"{source}: unknown key(s) {unknown} in [sweep]; allowed: {sorted(SWEEP_KEYS)}")
    name = header.get("name", source.stem)
    if not isinstance(name, str) or not _NAME_PATTERN.match(name):
        raise UserInputError(
            f"{source}: [sweep] name = {name!r} must be a folder name (letters, digits, '.', '_', '-')"
        )
    description = header.get("description", "")
    if not isinstance(description, str):
        raise UserInputError(f"{source}: [sweep] description must be a string, not {type(description).__name__}")

    base = _table(data, "base", source)
    axes = _grid_axes(_table(data, "grid", source), source)
    explicit = data.get("jobs", [])
    if not isinstance(explicit, list) or not all(isinstance(j, dict) for j in explicit):
        raise UserInputError(f"{source}: 'jobs' must be an array of tables ([[jobs]])")

    raw_jobs: list[tuple[str, dict[str, Any]]] = []  # (readable id prefix, job dict)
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
        raw_jobs.append((_slug(str(base.get("name", name))), copy.deepcopy(base)))

    jobs = []
    seen: dict[str, int] = {}
    for number, (prefix, raw) in enumerate(raw_jobs):
        job_id = f"{prefix}-{config_hash(raw)}"
        if job_id in seen:
            raise UserInputError(f"{source}: jobs {seen[job_id]} and {number} have the same config (id {job_id}; "
                                 f"{', '.join(RESUMABLE_KEYS)} do not make another job)")
        seen[job_id] = number
        raw["name"] = job_id
        config = JobConfig.from_dict(raw, source=f"{source}, job {job_id}")  # the one validation
        jobs.append(Job(job_id, config.to_dict()))
    return Sweep(name=name, description=description, source=source, jobs=tuple(jobs))


def config_hash(raw: dict[str, Any]) -> str:
    """8 hex digits of the job's config as written in the sweep (its name and the
    :data:`~slimebot.runlog.layout.RESUMABLE_KEYS` left out)."""
    content = {k: v for k, v in raw.items() if k != "name" and k not in RESUMABLE_KEYS}
    return hashlib.sha1(json.dumps(content, sort_keys=True, separators=(",", ":")).encode()).hexdigest()[:8]


def _table(data: dict[str, Any], key: str, source: Path) -> dict[str, Any]:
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
