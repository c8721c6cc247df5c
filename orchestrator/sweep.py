"""Sweep files: a base job config, grid axes and explicit jobs, expanded to jobs with ids.

A sweep file (TOML)::

    [sweep]
    name = "thesis-incremental"          # the folder under --results (default: the file's stem)
    description = "Section 8.1.2"
    extension = "none"                   # optional: the rule for raising budgets later, stated before it runs

    [base]                               # a job config (agents.config.JobConfig keys)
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
the base is the one job. Overrides from the command line (``slimebot sweep run SWEEP.toml
ppo.learning_rate=3e-4``) are set in every job, as if its table held them; a key the grid
varies cannot be overridden. Every job is validated once, by the job config's own validation
(``JobConfig.from_dict``), and stored in its resolved form (``JobConfig.to_dict``); this
module adds only the sweep-level checks.

Job ids (``docs/log-format.md``) are readable and stable: the grid values, then a hash
of the job's config, e.g. ``delta1500-eta4-seed3-1f0c9a2e``. The same grid point always
maps to the same id (and folder); any change of its config gives a new id, except a
change of the keys that only say how far a job runs and how it is checkpointed
(``slimebot.runlog.config_keys.RESUMABLE_KEYS``: ``total_steps``, ``checkpoint_every``,
``tensorboard``), which the hash leaves out: a raised ``total_steps`` continues the
job in its folder.
"""

from __future__ import annotations

import hashlib
import json
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from slimebot.agents.config import JobConfig
from slimebot.runlog.config_keys import RESUMABLE_KEYS, apply_overrides, dotted_items, read_toml
from slimebot.runlog.errors import UserInputError
from slimebot.runlog.sweepfile import expand_jobs, sweep_table

SWEEP_TABLES = {"sweep", "base", "grid", "jobs"}
SWEEP_KEYS = {"name", "description", "extension"}
_NAME_PATTERN = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._-]*$")


@dataclass(frozen=True)
class SweepJob:
    """One expanded job: its id and its resolved config (a ``JobConfig.to_dict()``)."""

    id: str
    config: dict[str, Any]


@dataclass(frozen=True)
class SweepFile:
    """A validated sweep file."""

    name: str
    description: str
    source: Path
    jobs: tuple[SweepJob, ...]
    extension: str = ""     # the extension rule it registers at launch (slimebot.results.registry)

    @property
    def job_ids(self) -> list[str]:
        return [job.id for job in self.jobs]


def read_sweep_file(path: Path | str, overrides: dict[str, Any] | None = None) -> SweepFile:
    """Read, expand and validate a sweep file, with dotted ``overrides`` set in every job.
    Raises ``ValueError`` naming the file and the key, ``FileNotFoundError`` if there is no
    such file."""
    path = Path(path)
    return parse_sweep(read_toml(path, "sweep file"), source=path, overrides=overrides)


def parse_sweep(data: dict[str, Any], source: Path | str, overrides: dict[str, Any] | None = None) -> SweepFile:
    """Expand and validate a sweep already read from TOML (``source`` names it in errors);
    ``overrides`` (dotted keys) are set in every job before its validation."""
    source = Path(source)
    unknown = sorted(set(data) - SWEEP_TABLES)
    if unknown:
        raise UserInputError(f"{source}: unknown key(s) {unknown}; a sweep file has {sorted(SWEEP_TABLES)}")
    header = sweep_table(data, "sweep", source)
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

    extension = header.get("extension", "")
    if not isinstance(extension, str):
        raise UserInputError(f"{source}: [sweep] extension must be a string (the rule for raising budgets later), "
                             f"not {type(extension).__name__}")

    raw_jobs = expand_jobs(data, source, default_name=name)  # (readable id prefix, job dict)
    if overrides:
        axes = set(dotted_items(sweep_table(data, "grid", source)))
        varied = sorted(axes & set(overrides))
        if varied:
            raise UserInputError(f"{source}: {varied[0]} is an axis of its [grid]; an override would give every "
                                 "grid point the same value: change the grid in the file instead")
        try:
            raw_jobs = [(prefix, apply_overrides(raw, overrides)) for prefix, raw in raw_jobs]
        except UserInputError as err:
            raise UserInputError(f"{source}: {err}") from None
    where = f"{source} with {', '.join(f'{k}={v!r}' for k, v in overrides.items())}" if overrides else str(source)

    jobs = []
    seen: dict[str, int] = {}
    for number, (prefix, raw) in enumerate(raw_jobs):
        job_id = f"{prefix}-{config_hash(raw)}"
        if job_id in seen:
            raise UserInputError(f"{where}: jobs {seen[job_id]} and {number} have the same config (id {job_id}; "
                                 f"{', '.join(RESUMABLE_KEYS)} do not make another job)")
        seen[job_id] = number
        raw["name"] = job_id
        config = JobConfig.from_dict(raw, source=f"{where}, job {job_id}")  # the one validation
        jobs.append(SweepJob(job_id, config.to_dict()))
    return SweepFile(name=name, description=description, source=source, jobs=tuple(jobs), extension=extension)


def config_hash(raw: dict[str, Any]) -> str:
    """8 hex digits of the job's config as written in the sweep (its name and the
    :data:`~slimebot.runlog.config_keys.RESUMABLE_KEYS` left out)."""
    content = {k: v for k, v in raw.items() if k != "name" and k not in RESUMABLE_KEYS}
    return hashlib.sha1(json.dumps(content, sort_keys=True, separators=(",", ":")).encode()).hexdigest()[:8]
