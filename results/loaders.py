"""Reading a sweep's logs into pandas DataFrames: one row per job, one tidy table per topic.

A sweep is a folder of job folders (``docs/log-format.md``)::

    <results>/<sweep>/<job-id>/{job.toml, log/segment-00001.mcap, ...}

:func:`load_sweep` reads every closed segment of every job (a running job is read up to
its last closed segment: the open ``.part`` file is never touched) and returns a
:class:`Sweep`:

- ``sweep.jobs``: one row per job: ``job_id``, ``experiment`` (see
  :mod:`slimebot.results.experiments`), the grid columns, ``total_steps``, ``steps_done``,
  ``finished``, ``segments`` and ``problems``.
- ``sweep.topic("/train/episode")`` (also ``sweep.episodes``, ``sweep.evals``,
  ``sweep.increments``, ``sweep.champions``, ``sweep.updates``): one row per message, with
  ``job_id``, ``segment``, ``log_time_ns``, the job's grid columns, then the payload's
  fields. Nested objects are flattened with dots (``values.train/loss``, ``wall.fps``);
  lists that run over the learning agents become one column per agent
  (``reward.learner``; ``contacts.teammate-1``, ``contacts.teammate-2``); any other list
  (an evaluation's ``lengths``) stays a list in an object column. The fields the topic's
  schema declares integers (``step``, ``episode``, ``length``, ...) are int64 columns.

A damaged job never stops the others: an unreadable or missing segment, or an unreadable
``job.toml``, is reported in ``sweep.problems`` (a :class:`Problem`: its kind, the file, and
as ``str()`` one line naming the file) and in the job's ``problems`` column, and everything
readable is still loaded. Segments are decoded by :func:`slimebot.runlog.format.read_segment`.
"""

from __future__ import annotations

import enum
import hashlib
import os
import pickle
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable

import numpy as np
import pandas as pd

if sys.version_info >= (3, 11):
    import tomllib
else:  # Python 3.10
    import tomli as tomllib

from slimebot.results.experiments import experiment_of, flatten_config, grid_keys, irrelevant_keys
from slimebot.results.parallel import pool_map
from slimebot.runlog.config_keys import upgrade_moved_keys
from slimebot.runlog.format import (AFTER_TRAINING, AGENT_NAMES, CHAMPION, EPISODE, EVAL, FINAL_DIR, INCREMENT, INT_FIELDS, JOB,
                           JOB_TOML, LOG_DIR, PART_SUFFIX, RECALL, RECALL_DIR, TOPIC_FIELDS, UPDATE, CorruptSegmentError,
                           closed_segments, job_dirs, read_open_segment, read_segment, segment_number, segment_path,
                           sweep_dirs, sweep_name_hint)


# what the figures and the table read; /ppo/update is the bulk of a log and plots nothing
FIGURE_TOPICS = (EPISODE, EVAL, INCREMENT, CHAMPION, RECALL)


class ProblemKind(enum.Enum):
    """What can be wrong with a job folder (each is reported; everything else still loads)."""

    CONFIG_MISSING = "config-missing"            # no job.toml
    CONFIG_UNREADABLE = "config-unreadable"      # job.toml does not parse
    CONFIG_FROM_LOG = "config-from-log"          # either of those, and the config came from a /job message
    NO_CONFIG = "no-config"                      # either of those, and no /job message had one
    SEGMENT_UNREADABLE = "segment-unreadable"    # a closed segment does not decode
    SEGMENTS_MISSING = "segments-missing"        # numbers absent between closed segments (deleted files)


@dataclass(frozen=True)
class Problem:
    """One thing wrong with a job folder; ``str()`` is the line the report and the warnings print.

    ``path``: the file it is about (job.toml, a segment) or the folder (the job's, its
    log's); ``detail``: the reader's error; ``segments``: the segment numbers concerned.
    """

    kind: ProblemKind
    path: Path
    detail: str = ""
    segments: tuple[int, ...] = ()

    def __str__(self) -> str:
        names = ", ".join(segment_path(Path(), n).name for n in self.segments)
        return {
            ProblemKind.CONFIG_MISSING: f"{self.path} is missing",
            ProblemKind.CONFIG_UNREADABLE: f"{self.path} is unreadable: {self.detail}",
            ProblemKind.CONFIG_FROM_LOG: f"{self.path}: config taken from the {JOB} message of {names}",
            ProblemKind.NO_CONFIG: f"{self.path}: no config (no readable job.toml and no {JOB} message); "
                                   "plotted without grid values",
            ProblemKind.SEGMENT_UNREADABLE: f"{self.detail}; its steps are missing from the figures",
            ProblemKind.SEGMENTS_MISSING: f"{self.path}: {names} missing (between closed segments); those steps are absent",
        }[self.kind]


@dataclass
class JobLog:
    """What one job folder holds, decoded."""

    job_id: str
    path: Path
    config: dict[str, Any]                      # nested, as in job.toml
    segments: list[int]                         # numbers of the segments read
    tables: dict[str, pd.DataFrame]             # topic -> one row per message
    finished: bool
    problems: list[Problem] = field(default_factory=list)


@dataclass
class Sweep:
    """All jobs of one sweep: a job table and one tidy DataFrame per topic."""

    name: str
    path: Path
    jobs: pd.DataFrame
    tables: dict[str, pd.DataFrame]
    grid_keys: list[str]
    configs: dict[str, dict[str, Any]]          # job_id -> nested config
    problems: list[Problem]                     # every job's
    spans: dict[str, dict[str, tuple[int, int]]] = field(default_factory=dict, repr=False)  # topic -> job -> rows
    loaded: tuple[str, ...] = FIGURE_TOPICS     # the topics read (others were skipped)

    def __repr__(self) -> str:
        """One line: what was loaded (the tables themselves are ``jobs`` and ``topic(...)``)."""
        experiments = self.jobs["experiment"].value_counts(sort=False) if len(self.jobs) else {}
        kinds = ", ".join(f"{n} {name}" for name, n in experiments.items())
        rows = ", ".join(f"{t} {len(self.tables[t]):,} rows" for t in self.loaded if t in self.tables)
        return (f"<Sweep {self.name!r} ({self.path}): {len(self.jobs)} jobs ({kinds}); {rows or 'no messages'}; "
                f"grid {', '.join(self.grid_keys) or '-'}; {len(self.problems)} problem(s)>")

    def topic(self, topic: str) -> pd.DataFrame:
        """The messages of ``topic`` from every job (an empty frame if none were logged)."""
        if topic not in TOPIC_FIELDS:
            raise ValueError(f"unknown topic {topic!r}; topics: {', '.join(TOPIC_FIELDS)}")
        if topic not in self.loaded:
            raise ValueError(f"topic {topic} was not read; load_sweep(..., topics=[..., {topic!r}]) reads it")
        if topic in self.tables:
            return self.tables[topic]
        empty = pd.DataFrame(columns=["job_id", "segment", "log_time_ns", *self.grid_keys, *TOPIC_FIELDS[topic]])
        return empty.astype({name: np.int64 for name in ["log_time_ns", *INT_FIELDS[topic]]})

    def job_topic(self, topic: str, job_id: str) -> pd.DataFrame:
        """One job's rows of ``topic``, in step order (an empty frame if it logged none)."""
        start, stop = self.spans.get(topic, {}).get(job_id, (0, 0))
        return self.topic(topic).iloc[start:stop]

    @property
    def episodes(self) -> pd.DataFrame:
        return self.topic(EPISODE)

    @property
    def evals(self) -> pd.DataFrame:
        return self.topic(EVAL)

    @property
    def increments(self) -> pd.DataFrame:
        return self.topic(INCREMENT)

    @property
    def champions(self) -> pd.DataFrame:
        return self.topic(CHAMPION)

    @property
    def updates(self) -> pd.DataFrame:
        return self.topic(UPDATE)


# ----------------------------------------------------------------------------- discovery

def find_sweeps(results_dir: Path | str, name: str | None = None) -> list[Path]:
    """The sweep folders under ``results_dir`` (or ``results_dir`` itself if it is one):
    :func:`~slimebot.runlog.format.sweep_dirs`, those holding job folders.

    Raises ``FileNotFoundError`` naming what is missing.
    """
    results_dir = Path(results_dir)
    if not results_dir.is_dir():
        raise FileNotFoundError(f"results folder {results_dir} does not exist")
    found = sweep_dirs(results_dir, name)
    if found:
        return found
    if name is not None:
        if (results_dir / name).is_dir():
            raise FileNotFoundError(f"sweep folder {results_dir / name} holds no job folders (<job-id>/job.toml or <job-id>/log/)")
        known = ", ".join(p.name for p in sweep_dirs(results_dir)) or "none"
        raise FileNotFoundError(f"no sweep {name!r} in {results_dir}{sweep_name_hint(results_dir, name)} "
                                f"(sweeps there: {known})")
    raise FileNotFoundError(
        f"{results_dir} holds no sweep: expected <sweep>/<job-id>/job.toml or <sweep>/<job-id>/log/segment-*.mcap")


# ----------------------------------------------------------------------------- one job

def payload_columns(payloads: list[dict], agents: list[str], prefix: str = "") -> dict[str, np.ndarray]:
    """Columns of a list of JSON objects: nested objects flattened with dots, per-agent lists split."""
    keys = set().union(*payloads) if payloads else set()
    ordered = [k for k in payloads[0] if k in keys] + sorted(keys - set(payloads[0])) if payloads else []
    columns: dict[str, np.ndarray] = {}
    for key in ordered:
        values = [p.get(key) for p in payloads]
        sample = next((v for v in values if v is not None), None)
        name = prefix + key
        if isinstance(sample, dict):
            columns.update(payload_columns([v if isinstance(v, dict) else {} for v in values], agents, name + "."))
        elif isinstance(sample, list) and agents and _all_of_length(values, len(agents)):
            matrix = np.asarray(values, dtype=float).reshape(len(values), len(agents))
            for i, agent in enumerate(agents):
                columns[f"{name}.{agent}"] = matrix[:, i]
        elif isinstance(sample, bool) or not isinstance(sample, (int, float)):
            column = np.empty(len(values), dtype=object)
            column[:] = values
            columns[name] = column
        else:
            column = np.asarray(values)
            if column.dtype == object:   # numbers with gaps (None)
                column = np.array([np.nan if v is None else v for v in values], dtype=float)
            columns[name] = column
    return columns


def _all_of_length(values: list, n: int) -> bool:
    try:
        return all(len(v) == n for v in values)
    except TypeError:   # a None or a number among the lists
        return False


def read_config(job_dir: Path) -> tuple[dict[str, Any] | None, Problem | None]:
    """The job's config from its job.toml (in the current layout: slimebot.runlog.config_keys), or (None, why not)."""
    path = job_dir / JOB_TOML
    if not path.is_file():
        return None, Problem(ProblemKind.CONFIG_MISSING, path)
    try:
        with open(path, "rb") as f:
            return upgrade_moved_keys(tomllib.load(f)), None
    except (OSError, tomllib.TOMLDecodeError) as err:
        return None, Problem(ProblemKind.CONFIG_UNREADABLE, path, str(err))


class SegmentCache:
    """Decoded columns of closed segments, kept between runs in a folder of pickles.

    A closed segment never changes, so its decoded columns can be reused: the key is the
    segment's absolute path, size and modification time (a job resumed from an earlier
    checkpoint rewrites its later segments, which changes them), and what was decoded.
    Only a cache this program wrote is ever loaded; delete the folder to clear it.
    """

    VERSION = 1

    def __init__(self, folder: Path | str):
        self.folder = Path(folder)

    def _path(self, segment: Path, agents: list[str], topics: list[str]) -> Path:
        stat = segment.stat()
        key = repr((self.VERSION, str(segment.resolve()), stat.st_size, stat.st_mtime_ns, agents, sorted(topics)))
        return self.folder / f"{hashlib.sha1(key.encode()).hexdigest()}.pkl"

    def get(self, segment: Path, agents: list[str], topics: list[str]) -> dict | None:
        try:
            with open(self._path(segment, agents, topics), "rb") as f:
                return pickle.load(f)
        except (OSError, pickle.UnpicklingError, EOFError, AttributeError, ValueError):
            return None

    def put(self, segment: Path, agents: list[str], topics: list[str], decoded: dict) -> None:
        self.folder.mkdir(parents=True, exist_ok=True)
        path = self._path(segment, agents, topics)
        part = path.with_suffix(f".{os.getpid()}.part")
        with open(part, "wb") as f:
            pickle.dump(decoded, f, protocol=pickle.HIGHEST_PROTOCOL)
        os.replace(part, path)


def decode_segment(path: Path, topics: list[str], agents: list[str], open_segment: bool = False) -> dict:
    """One segment as ``{"job": its /job payload, "columns": {topic: {column: array}}}``;
    ``open_segment``: the ``.part`` of a running job, up to its last complete chunk."""
    decoded = (read_open_segment if open_segment else read_segment)(path, [*topics, JOB])
    job = decoded[JOB].payloads[0] if JOB in decoded else None
    columns = {}
    for topic in topics:
        if topic in decoded:
            messages = decoded[topic]
            columns[topic] = {"log_time_ns": np.asarray(messages.log_time_ns, dtype=np.int64),
                              **payload_columns(messages.payloads, agents)}
    return {"job": job, "columns": columns}


def load_job(job_dir: Path | str, topics: Iterable[str] = FIGURE_TOPICS, cache_dir: Path | str | None = None,
             include_open: bool = False) -> JobLog:
    """Decode one job folder: its config and every closed segment; damage goes to ``problems``.

    With ``cache_dir``, segments decoded by an earlier run are taken from there. With
    ``include_open``, a running job's open segment is read too, up to its last complete
    chunk (:func:`slimebot.runlog.format.read_open_segment`; at most ``LIVE_FLUSH_S`` behind).
    """
    job_dir = Path(job_dir)
    topics = sorted(topics)
    cache = SegmentCache(cache_dir) if cache_dir is not None else None
    config, why = read_config(job_dir)
    problems: list[Problem] = [] if why is None else [why]
    segments = closed_segments(job_dir / LOG_DIR)
    if config is None:
        config = _config_from_segments(job_dir, segments, problems)
    agents = AGENT_NAMES.get(str(config.get("mode", "1v1")), [])

    numbers: list[int] = []
    parts: dict[str, list[tuple[int, dict]]] = {t: [] for t in topics}
    after = [t for t in topics if t in AFTER_TRAINING]   # in recall/, beside the training log: numbered on their own
    for path in closed_segments(job_dir / RECALL_DIR) if after else []:
        try:
            for topic, columns in decode_segment(path, after, agents)["columns"].items():
                parts[topic].append((segment_number(path), columns))
        except CorruptSegmentError as err:
            problems.append(Problem(ProblemKind.SEGMENT_UNREADABLE, path, str(err), ()))
    topics = [t for t in topics if t not in AFTER_TRAINING]
    for path in segments:
        number = segment_number(path)
        decoded = cache.get(path, agents, topics) if cache else None
        if decoded is None:
            try:
                decoded = decode_segment(path, topics, agents)
            except CorruptSegmentError as err:
                problems.append(Problem(ProblemKind.SEGMENT_UNREADABLE, path, str(err), (number,)))
                continue
            if cache:
                cache.put(path, agents, topics, decoded)
        numbers.append(number)
        for topic, columns in decoded["columns"].items():
            parts[topic].append((number, columns))

    if include_open:
        _add_open_segment(job_dir, segments, topics, agents, numbers, parts)

    # numbers without a closed segment at all: an unreadable one is reported already
    unreadable = {n for p in problems if p.kind is ProblemKind.SEGMENT_UNREADABLE for n in p.segments}
    missing = sorted(set(range(1, max(numbers, default=0) + 1)) - set(numbers) - unreadable)
    if missing:
        problems.append(Problem(ProblemKind.SEGMENTS_MISSING, job_dir / LOG_DIR, segments=tuple(missing)))

    tables = {}
    for topic, pieces in parts.items():   # one table per topic, all segments joined
        if not pieces:
            continue
        columns = {"segment": np.concatenate([np.full(len(c["log_time_ns"]), n, dtype=np.int32) for n, c in pieces])}
        columns.update(_concat_columns([c for _, c in pieces]))
        table = _integer_fields(pd.DataFrame(columns), topic)
        if "step" in table and not table["step"].is_monotonic_increasing:
            table = table.sort_values("step", kind="stable", ignore_index=True)
        tables[topic] = table
    finished = _has_final_model(job_dir) or _steps_done(tables) >= int(config.get("total_steps", np.iinfo(np.int64).max))
    return JobLog(job_dir.name, job_dir, config, numbers, tables, finished, problems)


def _add_open_segment(job_dir: Path, closed: list[Path], topics: list[str], agents: list[str], numbers: list[int],
                      parts: dict[str, list[tuple[int, dict]]]) -> None:
    """The open segment that follows the closed ones, if a job is writing one now."""
    following = max((segment_number(p) for p in closed), default=0) + 1
    path = Path(str(segment_path(job_dir / LOG_DIR, following)) + PART_SUFFIX)
    try:
        decoded = decode_segment(path, topics, agents, open_segment=True)
    except (FileNotFoundError, CorruptSegmentError):  # none open, or closed or discarded while read
        return
    numbers.append(segment_number(path))
    for topic, columns in decoded["columns"].items():
        parts[topic].append((segment_number(path), columns))


def _config_from_segments(job_dir: Path, segments: list[Path], problems: list[Problem]) -> dict[str, Any]:
    """The config recorded in the first readable segment's /job message (job.toml lost)."""
    for path in segments:
        try:
            jobs = read_segment(path, [JOB])
        except CorruptSegmentError:
            continue
        config = jobs[JOB].payloads[0].get("config") if JOB in jobs else None
        if isinstance(config, dict):
            problems.append(Problem(ProblemKind.CONFIG_FROM_LOG, job_dir, segments=(segment_number(path),)))
            return upgrade_moved_keys(config)
    problems.append(Problem(ProblemKind.NO_CONFIG, job_dir))
    return {}


def _concat_columns(pieces: list[dict[str, np.ndarray]]) -> dict[str, np.ndarray]:
    """Join per-segment columns; a column some segments lack is NaN (or None) there."""
    # A segment that logged none of the topic's messages has no columns to add; its NaN
    # "gaps" of length 0 would still turn every integer column into floats.
    pieces = [piece for piece in pieces if len(piece["log_time_ns"])] or pieces[:1]
    names = list(dict.fromkeys(name for piece in pieces for name in piece))
    out = {}
    for name in names:
        arrays = []
        for piece in pieces:
            n = len(piece["log_time_ns"])
            if name in piece:
                arrays.append(piece[name])
            else:
                gap = np.empty(n, dtype=object)
                arrays.append(gap if any(p.get(name, np.zeros(0)).dtype == object for p in pieces) else np.full(n, np.nan))
        out[name] = np.concatenate(arrays) if len(arrays) > 1 else arrays[0]
    return out


def _integer_fields(table: pd.DataFrame, topic: str) -> pd.DataFrame:
    """The topic's integer fields (:data:`INT_FIELDS`) as int64 columns.

    JSON keeps no integer type of its own, and a column with a gap (a message that logged
    null) is NaN there: such a column stays float, every other one becomes int64.
    """
    for name in INT_FIELDS[topic]:
        column = table.get(name)
        whole = column is not None and column.dtype.kind == "f" and bool(np.isfinite(column).all())
        if whole and (column == np.round(column)).all():
            table[name] = column.astype(np.int64)
    return table


def _has_final_model(job_dir: Path) -> bool:
    final = job_dir / FINAL_DIR
    return final.is_dir() and any(final.glob("*.zip"))


def _steps_done(tables: dict[str, pd.DataFrame]) -> int:
    steps = [int(t["step"].max()) for t in tables.values() if "step" in t and len(t)]
    return max(steps, default=0)


# ----------------------------------------------------------------------------- one sweep

def load_sweep(sweep_dir: Path | str, topics: Iterable[str] = FIGURE_TOPICS, workers: int | None = None,
               cache_dir: Path | str | None = None, include_open: bool = False) -> Sweep:
    """Every job of a sweep folder; ``workers`` processes decode jobs in parallel (default:
    the cores); with ``cache_dir``, segments decoded before are reused (:class:`SegmentCache`);
    with ``include_open``, running jobs are read up to their open segment's last complete
    chunk (see :func:`load_job`)."""
    sweep_dir = Path(sweep_dir)
    if not sweep_dir.is_dir():
        raise FileNotFoundError(f"sweep folder {sweep_dir} does not exist")
    dirs = job_dirs(sweep_dir)
    if not dirs:
        sweeps = sweep_dirs(sweep_dir)
        if sweeps:  # the results folder above the sweeps, an easy slip
            raise FileNotFoundError(f"{sweep_dir} is a results folder holding sweeps {', '.join(p.name for p in sweeps)}; "
                                    f"pass one of them, e.g. {sweeps[0]}")
        raise FileNotFoundError(f"sweep folder {sweep_dir} holds no job folders (<job-id>/job.toml or <job-id>/log/)")
    topics = list(topics)
    for topic in topics:
        if topic not in TOPIC_FIELDS:
            raise ValueError(f"unknown topic {topic!r}; topics: {', '.join(TOPIC_FIELDS)}")
    logs = pool_map(load_job, dirs, [topics] * len(dirs), [cache_dir] * len(dirs), [include_open] * len(dirs),
                    workers=workers)
    return assemble_sweep(sweep_dir, logs, topics)


def assemble_sweep(sweep_dir: Path, logs: list[JobLog], topics: list[str]) -> Sweep:
    """Join decoded jobs into one sweep: the job table, and grid columns on every topic row."""
    configs = {log.job_id: log.config for log in logs}
    flat = {job_id: flatten_config(config) for job_id, config in configs.items()}
    keys = grid_keys(list(flat.values()))
    rows = []
    for log in logs:
        row: dict[str, Any] = {"job_id": log.job_id, "experiment": experiment_of(log.config)}
        blank = irrelevant_keys(log.config)
        row.update({k: None if k in blank else flat[log.job_id].get(k) for k in keys})
        row.update(total_steps=log.config.get("total_steps"), steps_done=_steps_done(log.tables),
                   finished=log.finished, segments=len(log.segments), problems="; ".join(map(str, log.problems)))
        rows.append(row)
    jobs = pd.DataFrame(rows)

    tables: dict[str, pd.DataFrame] = {}
    spans: dict[str, dict[str, tuple[int, int]]] = {}
    for topic in topics:
        parts = [(log, row) for log, row in zip(logs, rows) if len(log.tables.get(topic, ()))]
        if not parts:
            continue
        counts = np.array([len(log.tables[topic]) for log, _ in parts])
        ends = np.cumsum(counts)
        spans[topic] = {log.job_id: (int(end - n), int(end)) for (log, _), n, end in zip(parts, counts, ends)}
        # plain columns, not categoricals: a groupby by categoricals warns (pandas 2's
        # observed=False) and adds a row for every combination of values, seen or not
        grid = {key: _repeated([row[key] for _, row in parts], counts) for key in ["job_id", *keys]}
        payload = pd.concat([log.tables.pop(topic) for log, _ in parts], ignore_index=True)
        tables[topic] = pd.concat([pd.DataFrame(grid), payload], axis=1)
    problems = [p for log in logs for p in log.problems]
    return Sweep(Path(sweep_dir).name, Path(sweep_dir), jobs, tables, keys, configs, problems, spans, tuple(topics))


def _repeated(values: list, counts: np.ndarray) -> np.ndarray:
    """Value i repeated counts[i] times, in the dtype pandas gives the values (numbers with
    a blank: float with NaN; strings: objects, each row pointing at one string per job)."""
    column = np.empty(len(values), dtype=object)
    column[:] = values  # lists and tuples stay one value each
    return np.repeat(pd.Series(column).infer_objects().to_numpy(), counts)
