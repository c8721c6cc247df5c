"""The job config's layout as files hold it: TOML, dotted keys, and the keys that moved between versions.

A job config is a TOML table of tables (``slimebot.agents.config.JobConfig.to_dict``); a sweep's grid,
a checkpoint comparison and the results' columns all name its entries with dotted keys
(``"curriculum.delta"``). Configs are stored in ``job.toml``, in each log's ``/job`` record,
in checkpoints and in a sweep's queue, so a results folder written by an older version still
holds the old layout: :func:`upgrade_moved_keys` reads it in the new one. Files people write
(job and sweep files) are refused instead when they use an old place (``slimebot.agents.config``).
"""

from __future__ import annotations

import copy
import json
import sys
from pathlib import Path
from typing import Any

from slimebot.runlog.errors import UserInputError

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

#: Keys that moved between tables (in 0.2.0, Algorithm 6.3's settings joined delta in
#: ``[curriculum]``): the old place -> the new one.
MOVED_KEYS: dict[str, str] = {
    "env.init_depth": "curriculum.init_depth",
    "env.incremental": "curriculum.incremental",
    "env.stuck": "curriculum.stuck",
    "env.eta": "curriculum.eta",
}


def read_toml(path: Path, kind: str) -> dict[str, Any]:
    """A TOML file's table (``kind`` names it: "job file", "sweep file"); a missing file or
    bad TOML is an error naming the file."""
    if not path.is_file():
        raise FileNotFoundError(f"{kind} {path} does not exist")
    try:
        return tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as err:
        raise UserInputError(f"{path}: not valid TOML: {err}") from err


def moved_keys_in(config: dict[str, Any]) -> list[tuple[str, str]]:
    """The ``(old, new)`` pairs of :data:`MOVED_KEYS` whose old place ``config`` still uses."""
    in_old_place = []
    for old, new in MOVED_KEYS.items():
        table, key = old.split(".")
        if isinstance(config.get(table), dict) and key in config[table]:
            in_old_place.append((old, new))
    return in_old_place


#: Top-level keys added after configs were first written, with the value that reproduces
#: what a config without them did: a resolved config from before reads as complete
#: (``portable_floats``: jobs ran with the machine's own floating point; ``stop_at_eval_length``:
#: they ran their total_steps).
ADDED_KEYS: dict[str, Any] = {"tensorboard": False, "portable_floats": False, "stop_at_eval_length": 0.0}


def upgrade_moved_keys(config: dict[str, Any]) -> dict[str, Any]:
    """A copy of a config dict with the keys of :data:`MOVED_KEYS` in their new places and
    the :data:`ADDED_KEYS` it predates at their old behaviour."""
    config = copy.deepcopy(config)
    for old, new in moved_keys_in(config):
        (table, key), (new_table, new_key) = old.split("."), new.split(".")
        config.setdefault(new_table, {})[new_key] = config[table].pop(key)
    for key, value in ADDED_KEYS.items():
        config.setdefault(key, value)
    return config


def dotted_items(table: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    """``{"curriculum": {"eta": 1}}`` -> ``{"curriculum.eta": 1}``; an empty table gives no key."""
    flat: dict[str, Any] = {}
    for key, value in table.items():
        if isinstance(value, dict):
            flat.update(dotted_items(value, f"{prefix}{key}."))
        else:
            flat[prefix + str(key)] = value
    return flat


def steps_run(total_steps: int, rollout_steps: int) -> int:
    """The steps a job of ``total_steps`` runs: whole rollouts of ``rollout_steps`` (its games
    x ``ppo.n_steps``), so its budget rounded up to one (40,000 at 2,048 a rollout: 40,960)."""
    return -(-int(total_steps) // int(rollout_steps)) * int(rollout_steps)


def planned_steps(config: dict[str, Any]) -> int | None:
    """:func:`steps_run` of a resolved job config (``JobConfig.to_dict``); ``None`` for a
    config without its rollout's size (an older or foreign one)."""
    try:
        return steps_run(config["total_steps"], config["env"]["n_games"] * config["ppo"]["n_steps"])
    except (KeyError, TypeError, ZeroDivisionError):
        return None


def parse_overrides(texts: list[str]) -> dict[str, Any]:
    """Command-line overrides of job keys, ``["ppo.learning_rate=3e-4", "seed=4"]`` ->
    ``{"ppo.learning_rate": 0.0003, "seed": 4}``: each value read as a TOML value (a number,
    ``true``, ``[64, 64]``, ``"text"``), a bare word as a string (``env.reward=shaped``).
    The job config's own validation then checks them as it checks the file's."""
    overrides: dict[str, Any] = {}
    for text in texts:
        key, sep, value = text.partition("=")
        key = key.strip()
        if not sep or not key or any(not part for part in key.split(".")):
            raise UserInputError(f"override {text!r} must be KEY=VALUE with a dotted job key, "
                                 "e.g. ppo.learning_rate=3e-4 or seed=4")
        if key in overrides:
            raise UserInputError(f"override {key} is given twice; give each key once")
        try:
            overrides[key] = tomllib.loads(f"value = {value}")["value"]
        except tomllib.TOMLDecodeError:
            overrides[key] = value  # a bare word: a string
    return overrides


def apply_overrides(table: dict[str, Any], overrides: dict[str, Any]) -> dict[str, Any]:
    """A copy of a job's table (as a file holds it) with the dotted ``overrides`` set."""
    out = copy.deepcopy(table)
    for dotted, value in overrides.items():
        set_dotted(out, dotted, value)
    return out


def set_dotted(table: dict[str, Any], dotted: str, value: Any) -> None:
    """``set_dotted(d, "curriculum.delta", 500)``: ``d["curriculum"]["delta"] = 500``."""
    *parents, last = dotted.split(".")
    for part in parents:
        table = table.setdefault(part, {})
        if not isinstance(table, dict):
            raise UserInputError(f"key {dotted!r}: {part!r} is not a table")
    table[last] = copy.deepcopy(value)


#: Top-level keys a job may change and still be the same job: they change no step's
#: outcome, only how far it runs, how it is checkpointed and what it streams live. A job resumes under changed
#: values (``slimebot.agents.job``), its sweep id leaves them out (a raised budget continues the
#: job in its folder, ``slimebot.orchestrator.sweep``), and figures never split on them
#: (``slimebot.results.experiments``). Not ``torch_threads``: torch's and MKL's sums split by
#: thread, so 1 and 2 threads give other bits (``slimebot.agents.portable_floats``).
RESUMABLE_KEYS = ("total_steps", "checkpoint_every", "tensorboard")


def job_identity(config: dict[str, Any]) -> str:
    """What makes a job the job it is: its resolved config without its name and the
    :data:`RESUMABLE_KEYS`, as canonical JSON (equal strings: the same job)."""
    content = {k: v for k, v in config.items() if k != "name" and k not in RESUMABLE_KEYS}
    return json.dumps(content, sort_keys=True, separators=(",", ":"))
