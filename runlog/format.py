"""The log format of a training run: its topics, their schemas, the MCAP writer and the one reader.

The ground floor that ``agents/`` (which writes logs) and ``results/`` (which reads them)
both build on; it imports neither, nor torch: only the standard library and ``mcap``
(with ``zstandard``, the decompressor ``mcap`` itself depends on). ``docs/log-format.md``
describes the format for people; this module is the format in code. Any MCAP tool
(Foxglove, the ``mcap`` CLI) can read the files too: each topic is a channel of JSON
messages described by a JSON Schema.

Writing: :class:`RunLog`. Reading: :func:`read_segment` decodes one closed segment into
one :class:`TopicMessages` per topic (what the figures want: columns); :func:`read_records`
and :func:`read_log_dir` give the same messages one :class:`Record` at a time, in the
order they were written. A damaged segment raises :class:`CorruptSegmentError`.
Finding logs: :func:`job_dirs` (a sweep folder's job folders) and :func:`sweep_dirs` (a results
folder's sweep folders), the one definition the figures and the orchestrator share.

Segments
--------
A job's log is a sequence of numbered segments, ``log/segment-00001.mcap``, ... The open
segment is written as ``segment-NNNNN.mcap.part`` and becomes ``.mcap`` only when it is
closed (summary written, fsync, rename), which the trainer does at every checkpoint. A
crash therefore loses at most the ``.part`` file, and :meth:`RunLog.resume` discards it
together with any segment newer than the checkpoint, so that no step is logged twice.

Wall-clock values
-----------------
Fields that depend on the wall clock (fps, seconds, hostnames) live under the key
``"wall"`` of a payload. Everything else is a pure function of the job's config and seed:
a resumed job writes exactly the same payloads, ``"wall"`` aside.
"""

from __future__ import annotations

import json
import os
import struct
import time
import zlib
from dataclasses import dataclass
from pathlib import Path
from typing import Any, BinaryIO, Callable, Iterable, Iterator

import zstandard
from mcap.opcode import Opcode
from mcap.writer import MCAP0_MAGIC, CompressionType, Writer

from slimebot.runlog.errors import closest
from slimebot.runlog.game import MODES

# --- the topics -----------------------------------------------------------------------
# Writers and readers name topics by these constants; when each is written and what it
# holds are TOPIC_DESCRIPTIONS and TOPIC_FIELDS below.
JOB = "/job"
EPISODE = "/train/episode"
EVAL = "/eval"
INCREMENT = "/curriculum/increment"
CHAMPION = "/selfplay/champion"
UPDATE = "/ppo/update"
RECALL = "/eval/recall"   # `slimebot eval`: the final policy evaluated at chosen depths, after training

#: the learning agents, in the order of every per-agent list of a payload
AGENT_NAMES = {"1v1": ["learner"], "2v2": ["teammate-1", "teammate-2"]}

# --- a job's folder (docs/log-format.md): what the trainer writes and the readers look for
JOB_TOML = "job.toml"          # the resolved config
LOG_DIR = "log"                # the MCAP segments
CHECKPOINTS_DIR = "checkpoints"
CHAMPIONS_DIR = "champions"    # gen-NNNN/, the frozen opponents
FINAL_DIR = "final"            # the models at the end
RECALL_DIR = "recall"          # the MCAP segments of `slimebot eval` (one per run), beside log/

# --- a sweep's folder: one per sweep under a results folder (``--results``), named after the
# sweep; it holds the sweep's queue (there from ``slimebot sweep run`` on) and a folder per job
QUEUE_FILENAME = "queue.sqlite"  # the queue (slimebot.orchestrator.queue)

SEGMENT_GLOB = "segment-*.mcap"
PART_SUFFIX = ".part"
# The open segment's messages reach its file at least this often (a chunk is finished and
# written), so that read_open_segment sees a running job that is less than this behind.
LIVE_FLUSH_S = 30.0

# --- the schemas ----------------------------------------------------------------------
# Every field a topic's messages carry, as JSON Schema, so that MCAP tools (Foxglove's
# message paths, plots) know them: TOPIC_FIELDS are required in every message (the writer
# checks them); TOPIC_EXTRA_FIELDS are what the trainer writes besides (older logs may lack
# them); WALL_FIELDS the wall-clock values under "wall". A message may carry more (the
# schemas stay open), but the trainer writes nothing undeclared (tests check it).
_NUM = {"type": "number"}
_INT = {"type": "integer"}
_STR = {"type": "string"}


def _list(items: dict, description: str | None = None) -> dict:
    return {"type": "array", "items": items, **({"description": description} if description else {})}


def _object(properties: dict[str, dict], others: dict | bool | None = None, description: str | None = None) -> dict:
    """An object schema; ``others``: the schema of undeclared keys (True: anything), None: not said."""
    schema: dict[str, Any] = {"type": "object", "properties": properties}
    if others is not None:
        schema["additionalProperties"] = others
    if description:
        schema["description"] = description
    return schema


_PER_AGENT = "one entry per learning agent: 1v1 [learner]; 2v2 [teammate-1, teammate-2]"
_SECTION = {"type": "object", "additionalProperties": True}  # a job.toml table; JobConfig owns its keys

#: ``/job``'s ``config``: the resolved job config (``job.toml``); its tables are open because
#: ``slimebot.agents.config.JobConfig`` owns their keys (and ``ppo`` takes any stable-baselines3 keyword).
_CONFIG = _object({
    "name": _STR, "mode": {"type": "string", "enum": list(MODES)}, "seed": _INT, "total_steps": _INT,
    "checkpoint_every": _INT, "torch_threads": _INT, "portable_floats": {"type": "boolean"},
    "stop_at_eval_length": _NUM,
    "env": _SECTION, "curriculum": _SECTION, "selfplay": _SECTION, "ppo": _SECTION, "turn_based": _SECTION,
}, others=True, description="the resolved job config, as job.toml holds it")

#: ``/ppo/update``'s ``values``: the stable-baselines3 logger's, by its key names. Keys
#: appear only when SB3 records them (``rollout/*`` once an episode has ended,
#: ``train/clip_range_vf`` with a value clip, ``train/std`` with gSDE); any other is a number.
SB3_VALUES = _object({
    "train/approx_kl": _NUM, "train/clip_fraction": _NUM, "train/clip_range": _NUM, "train/clip_range_vf": _NUM,
    "train/entropy_loss": _NUM, "train/explained_variance": _NUM, "train/learning_rate": _NUM,
    "train/loss": _NUM, "train/policy_gradient_loss": _NUM, "train/value_loss": _NUM, "train/std": _NUM,
    "train/n_updates": _INT, "rollout/ep_len_mean": _NUM, "rollout/ep_rew_mean": _NUM,
    "time/iterations": _INT, "time/total_timesteps": _INT,
}, others=_NUM, description="the stable-baselines3 logger's values of this update")

_EVAL_FIELDS = {
    "step": _INT, "depth": _NUM, "n_episodes": _INT, "mean_length": _NUM,
    "std_length": _NUM, "mean_score": _NUM, "lengths": _list(_INT, "per episode"),
}

# topic -> required fields with their JSON Schemas
TOPIC_FIELDS: dict[str, dict[str, dict]] = {
    JOB: {"job_id": _STR, "segment": _INT, "config": _CONFIG,
          "versions": _object({}, others=_STR, description="package -> version")},
    EPISODE: {
        "step": _INT, "episode": _INT, "length": _INT, "depth": _NUM,
        "reward": _list(_NUM, _PER_AGENT), "contacts": _list(_NUM, _PER_AGENT),
        "region_steps": _list(_NUM, _PER_AGENT + "; steps in the teammate's region, 0 in 1v1"),
    },
    EVAL: _EVAL_FIELDS,
    INCREMENT: {"step": _INT, "old_depth": _NUM, "new_depth": _NUM, "eval_mean_length": _NUM},
    CHAMPION: {"step": _INT, "generation": _INT, "score": _NUM},
    UPDATE: {"step": _INT, "agent": _STR, "values": SB3_VALUES},
    RECALL: {**_EVAL_FIELDS, "trained_depth": {"type": "number", "description": "the depth the job's training ended at"}},
}
#: topics written after training, into RECALL_DIR (a training job's log/ holds every other one)
AFTER_TRAINING = (RECALL,)

# topic -> fields the trainer writes that older logs may lack
TOPIC_EXTRA_FIELDS: dict[str, dict[str, dict]] = {
    EVAL: {
        "scores": _list(_NUM, "per episode: the learners' lives taken minus lives lost"),
        "mean_contacts": _list(_NUM, "ball contacts per episode, " + _PER_AGENT),
        "champion_generation": {"type": "integer", "description": "the opponent's generation (0: random buttons)"},
    },
}

TOPIC_EXTRA_FIELDS[RECALL] = TOPIC_EXTRA_FIELDS[EVAL]     # an evaluation like any other
TOPIC_EXTRA_FIELDS[JOB] = {
    "compute": _object({}, others=_STR, description="which path ran each phase (rollout, evaluation, update): "
                       "'compiled' (slimebot.agents.kernels, the same bits on every CPU) or 'torch'"),
}

_FLOATS = _object({}, others=_STR, description="what decided this process's floating point: "
                  "the CPU, torch's kernels, MKL's mode, threads, portable (yes/no)")

# topic -> the wall-clock values under "wall" (the only fields a resumed job may write differently)
WALL_FIELDS: dict[str, dict[str, dict]] = {
    JOB: {"host": _STR, "floats": _FLOATS},
    EVAL: {"seconds": _NUM},
    RECALL: {"seconds": _NUM, "floats": _FLOATS},
    UPDATE: {"fps": _NUM, "collect_s": _NUM, "train_s": _NUM, "time/fps": _NUM, "time/time_elapsed": _NUM},
}

# topic -> when it is written (the schema's description)
TOPIC_DESCRIPTIONS = {
    JOB: "once per segment: the job's id, config and package versions",
    EPISODE: "each finished training episode",
    EVAL: "each evaluation against the current champion",
    INCREMENT: "each depth increment (Algorithm 6.3)",
    CHAMPION: "each new self-play champion",
    UPDATE: "each PPO update of one learning agent",
    RECALL: "each evaluation of the final policy at a chosen depth, against the final champion (slimebot eval)",
}


def topic_schema(topic: str) -> dict:
    """The JSON Schema of a topic's messages: every field the trainer writes (extra fields are allowed)."""
    fields = TOPIC_FIELDS[topic]
    properties = {**fields, **TOPIC_EXTRA_FIELDS.get(topic, {})}
    if topic in WALL_FIELDS:
        properties["wall"] = _object(WALL_FIELDS[topic], description="wall-clock values: differ on a resumed job")
    return {
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": topic,
        "description": TOPIC_DESCRIPTIONS[topic],
        "type": "object",
        "properties": properties,
        "required": list(fields),
    }


#: topic -> the fields its schema declares integers (``step``, ``episode``, ``length``, ...).
#: JSON has no integer type of its own, so a reader that wants int64 columns asks here.
INT_FIELDS: dict[str, list[str]] = {topic: [name for name, schema in fields.items() if schema.get("type") == "integer"]
                                    for topic, fields in TOPIC_FIELDS.items()}


# --- segments -------------------------------------------------------------------------

def segment_path(log_dir: Path, number: int) -> Path:
    return Path(log_dir) / f"segment-{number:05d}.mcap"


def segment_number(path: Path) -> int:
    """The number of a segment file (``segment-00012.mcap`` or its ``.part``: 12)."""
    return int(Path(path).name.split("-")[1].split(".")[0])


def closed_segments(log_dir: Path) -> list[Path]:
    """The closed segments of a log folder, in order."""
    return sorted(Path(log_dir).glob(SEGMENT_GLOB))


# --- the folders ----------------------------------------------------------------------

def is_job_dir(path: Path) -> bool:
    """A job folder: it holds the job's config or its log."""
    return path.is_dir() and ((path / JOB_TOML).is_file() or (path / LOG_DIR).is_dir())


def job_dirs(sweep_dir: Path) -> list[Path]:
    """The job folders of a sweep folder, sorted."""
    return sorted(p for p in Path(sweep_dir).iterdir() if is_job_dir(p))


def holds_jobs(path: Path) -> bool:
    """A sweep folder as the results see it: it holds job folders (logs to read)."""
    return path.is_dir() and bool(job_dirs(path))


def holds_queue(path: Path) -> bool:
    """A sweep folder as the orchestrator sees it: it holds the sweep's queue (before any job folder)."""
    return (Path(path) / QUEUE_FILENAME).is_file()


def sweep_dirs(results: Path | str, name: str | None = None,
               holds: Callable[[Path], bool] = holds_jobs) -> list[Path]:
    """The sweep folders of a results folder, or the folder itself if it is one.

    A sweep folder is ``results`` itself or, if it is not one, a folder in it (hidden ones
    aside), sorted; with ``name``, ``results/name`` or ``results`` itself by that name.
    What marks one is what the caller reads from it: ``holds`` is :func:`holds_jobs` (the
    results: job folders) or :func:`holds_queue` (the orchestrator: the queue). Empty if
    there is none; each caller says why in its own words.
    """
    results = Path(results)
    if name is not None:
        return [p for p in (results / name, results) if p.name == name and holds(p)][:1]
    if holds(results):
        return [results]
    if not results.is_dir():
        return []
    return sorted(p for p in results.iterdir() if p.is_dir() and not p.name.startswith(".") and holds(p))


def sweep_name_hint(results: Path | str, name: str, holds: Callable[[Path], bool] = holds_jobs) -> str:
    """`` (did you mean 'lr'?)`` when ``name`` is a near miss of a sweep folder under
    ``results`` (``--sweep lrr``), else nothing: the end of a "no sweep" error."""
    near = closest(name, [p.name for p in sweep_dirs(results, holds=holds) if p != Path(results)])
    return f" (did you mean {near!r}?)" if near else ""


# --- writing --------------------------------------------------------------------------

class RunLog:
    """Writer of one job's log folder, one segment at a time.

    ``write`` opens a segment lazily; ``close_segment`` finishes it atomically. Use
    :meth:`resume` (not the constructor) when continuing from a checkpoint.
    """

    def __init__(self, log_dir: Path | str, job_id: str, job_payload: dict[str, Any], next_segment: int = 1):
        self.log_dir = Path(log_dir)
        self.log_dir.mkdir(parents=True, exist_ok=True)
        self.job_id = job_id
        self._job_payload = job_payload  # config and versions, repeated in every segment
        self.next_segment = next_segment
        self._file: BinaryIO | None = None
        self._writer: Writer | None = None
        self._channels: dict[str, int] = {}
        self._flushed = time.monotonic()

    @classmethod
    def resume(cls, log_dir: Path | str, job_id: str, job_payload: dict[str, Any], closed: int) -> "RunLog":
        """Continue after ``closed`` segments: anything newer (open or closed later) is discarded."""
        log_dir = Path(log_dir)
        for stale in log_dir.glob("segment-*.mcap*"):
            if stale.name.endswith(PART_SUFFIX) or segment_number(stale) > closed:
                stale.unlink()
        return cls(log_dir, job_id, job_payload, next_segment=closed + 1)

    @property
    def closed_count(self) -> int:
        """How many segments this log has closed (the number a checkpoint records)."""
        return self.next_segment - 1

    def _open(self) -> tuple[BinaryIO, Writer]:
        """Open the next segment: its file and its writer (kept in ``_file``, ``_writer``)."""
        path = segment_path(self.log_dir, self.next_segment)
        file = open(str(path) + PART_SUFFIX, "wb")
        writer = Writer(file, compression=CompressionType.ZSTD)
        self._file, self._writer = file, writer
        writer.start(profile="", library="slimebot")
        self._channels = {}
        for topic in TOPIC_FIELDS:
            schema_id = writer.register_schema(
                name=topic, encoding="jsonschema", data=json.dumps(topic_schema(topic)).encode()
            )
            self._channels[topic] = writer.register_channel(topic=topic, message_encoding="json", schema_id=schema_id)
        self._write_now(JOB, {"job_id": self.job_id, "segment": self.next_segment, **self._job_payload})
        return file, writer

    def write(self, topic: str, payload: dict[str, Any], log_time_ns: int | None = None) -> None:
        """Record one message. Raises ``KeyError`` for an unknown topic or a missing field."""
        missing = [f for f in TOPIC_FIELDS[topic] if f not in payload]
        if missing:
            raise KeyError(f"{topic} message lacks field(s) {missing}")
        if self._writer is None:
            self._open()
        self._write_now(topic, payload, log_time_ns)

    def _write_now(self, topic: str, payload: dict[str, Any], log_time_ns: int | None = None) -> None:
        now = time.time_ns() if log_time_ns is None else log_time_ns
        data = json.dumps(payload, separators=(",", ":"), allow_nan=True).encode()
        writer = self._writer
        if writer is None:
            raise RuntimeError("no open log segment to write to")  # _open sets it before its first message
        writer.add_message(channel_id=self._channels[topic], log_time=now, data=data, publish_time=now)
        if time.monotonic() - self._flushed >= LIVE_FLUSH_S:
            # a complete chunk in the open file (the messages are the same; only where
            # chunks end differs): read_open_segment reads a running job up to here
            writer.flush()
            self._flushed = time.monotonic()

    def close_segment(self) -> int:
        """Finish the open segment (if any) durably; returns the number of closed segments.

        A segment is opened even when nothing was written since the last close, so that
        segment numbers and checkpoints stay in one-to-one correspondence.
        """
        file, writer = (self._file, self._writer) if self._file and self._writer else self._open()
        writer.finish()
        file.flush()
        os.fsync(file.fileno())
        file.close()
        part = Path(str(segment_path(self.log_dir, self.next_segment)) + PART_SUFFIX)
        os.replace(part, segment_path(self.log_dir, self.next_segment))
        fsync_dir(self.log_dir)
        self._writer, self._file = None, None
        self.next_segment += 1
        return self.next_segment - 1

    def abandon(self) -> None:
        """Drop the open segment without closing it (what a crash would do)."""
        if self._file is not None:
            self._file.close()
            Path(self._file.name).unlink(missing_ok=True)
        self._writer, self._file = None, None


def fsync_dir(path: Path) -> None:
    """Make a rename inside ``path`` durable (the directory entry itself is synced)."""
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


# --- reading --------------------------------------------------------------------------

class CorruptSegmentError(Exception):
    """A log segment that cannot be read; the message names the file.

    ``path`` is the segment, ``reason`` what is wrong with it (the decoder's error).
    """

    def __init__(self, path: Path, reason: str):
        super().__init__(f"log segment {path} is unreadable: {reason}")
        self.path = Path(path)
        self.reason = reason


@dataclass(frozen=True)
class TopicMessages:
    """One topic's messages of one segment, in the order they were written."""

    log_time_ns: list[int]
    payloads: list[dict[str, Any]]


@dataclass(frozen=True)
class Record:
    """One decoded message."""

    topic: str
    log_time_ns: int
    payload: dict[str, Any]


def read_segment(path: Path | str, topics: Iterable[str] | None = None) -> dict[str, TopicMessages]:
    """The messages of one closed segment, by topic (only ``topics``; None: every topic).

    A topic the segment holds no message of is absent. Every chunk's CRC is checked.
    Raises :class:`CorruptSegmentError` for a file that is not a complete, closed MCAP
    file or whose messages do not decode.
    """
    raw = _read(Path(path), topics, order=None)
    return {topic: TopicMessages(times, payloads) for topic, (times, payloads) in raw.items()}


def read_open_segment(path: Path | str, topics: Iterable[str] | None = None) -> dict[str, TopicMessages]:
    """The messages a segment still being written (``segment-NNNNN.mcap.part``) holds so
    far, by topic: those of its complete chunks (the writer completes one at least every
    :data:`LIVE_FLUSH_S` seconds); the record being written at the end is left out. A
    job's resume discards its open segment, so what this returns is provisional until the
    segment closes. Raises :class:`CorruptSegmentError` for a file that is not MCAP."""
    raw = _read(Path(path), topics, order=None, complete=False)
    return {topic: TopicMessages(times, payloads) for topic, (times, payloads) in raw.items()}


def read_records(path: Path | str, topics: Iterable[str] | None = None) -> Iterator[Record]:
    """The messages of one closed segment one at a time, in the order they were written
    (across topics); see :func:`read_segment`. The whole segment is decoded (and any
    :class:`CorruptSegmentError` raised) before the first record is yielded."""
    order: list[str] = []
    raw = _read(Path(path), topics, order)
    cursors = {topic: zip(times, payloads) for topic, (times, payloads) in raw.items()}
    for topic in order:
        log_time_ns, payload = next(cursors[topic])
        yield Record(topic, log_time_ns, payload)


def read_log_dir(log_dir: Path | str, topics: Iterable[str] | None = None) -> Iterator[Record]:
    """Every message of every closed segment of one job, segment by segment."""
    topics = list(topics) if topics is not None else None
    for path in closed_segments(Path(log_dir)):
        yield from read_records(path, topics)


# The decoder walks the file's records itself rather than through ``mcap.reader``: a
# closed segment is small and read whole, only the wanted channels' message bytes are
# kept, and each topic's JSON is decoded by one ``json.loads`` of all its messages. On the
# thesis's sweep that decodes in a third of the mcap library reader's CPU time (10.9 s
# against 33.9 s), and ``slimebot bench figures`` runs cold in 28.5 s against 41.8 s (two
# cores); tests/test_runlog.py checks that both readers agree. The layouts are the MCAP
# spec's (https://mcap.dev/spec), all little-endian; a record is an opcode, a u64 length
# and that many bytes of body.
_RECORD = struct.Struct("<BQ")                 # opcode, body length
_RECORD_HEAD = _RECORD.size
_CHANNEL_HEAD = struct.Struct("<HHI")          # Channel: id, schema id, topic length (then the topic)
_CHUNK_HEAD = struct.Struct("<QQQII")          # Chunk: start time, end time, uncompressed size, CRC, compression length
_U16, _U64 = struct.Struct("<H"), struct.Struct("<Q")
_MESSAGE_TIME = 6                              # Message: channel id (u16), sequence (u32), then log time (u64)
_MESSAGE_DATA = 22                             # ... publish time (u64), then the data
_FOOTER, _CHANNEL, _MESSAGE, _CHUNK = int(Opcode.FOOTER), int(Opcode.CHANNEL), int(Opcode.MESSAGE), int(Opcode.CHUNK)

_Collected = dict[str, tuple[list[int], list[bytes]]]  # topic -> (log times, message data)


def _read(path: Path, topics: Iterable[str] | None, order: list[str] | None,
          complete: bool = True) -> dict[str, tuple[list[int], list]]:
    """topic -> (log times, decoded payloads); ``order``, if given, gets each message's topic
    in file order; ``complete``: a closed file (else an open one's records so far)."""
    try:
        wanted = None if topics is None else set(topics)
        data = path.read_bytes()
        raw = _messages(data, wanted, order) if complete else _messages_so_far(data, wanted)
        return {topic: (times, json.loads(b"[" + b",".join(datas) + b"]")) for topic, (times, datas) in raw.items()}
    except Exception as err:  # a damaged file raises from struct, zstd, json, ...
        raise CorruptSegmentError(path, f"{type(err).__name__}: {err}") from err


def _messages(data: bytes, topics: set[str] | None, order: list[str] | None) -> _Collected:
    magic = len(MCAP0_MAGIC)
    if len(data) < 2 * magic or not data.startswith(MCAP0_MAGIC) or not data.endswith(MCAP0_MAGIC):
        raise ValueError("not a complete MCAP file (its magic bytes are missing: truncated or overwritten)")
    walk = _Walk(topics, order)
    if not walk.records(data, magic, len(data) - magic, top=True):
        raise ValueError("no footer record: the file was not closed")
    return walk.out


def _messages_so_far(data: bytes, topics: set[str] | None) -> _Collected:
    """The messages of an open file's complete top-level records (its chunks so far)."""
    if not data.startswith(MCAP0_MAGIC):
        raise ValueError("not an MCAP file (its magic bytes are missing)")
    walk = _Walk(topics, None)
    i = len(MCAP0_MAGIC)
    while i + _RECORD_HEAD <= len(data):
        end = i + _RECORD_HEAD + _RECORD.unpack_from(data, i)[1]
        if end > len(data):
            break  # the record being written
        walk.records(data, i, end, top=True)
        i = end
    return walk.out


class _Walk:
    """The wanted messages of one file, gathered from its records and its chunks' records."""

    def __init__(self, topics: set[str] | None, order: list[str] | None):
        self.topics, self.order = topics, order
        self.out: _Collected = {}
        self.channels: dict[int, tuple[str, list[int], list[bytes]]] = {}  # wanted channel id -> where its messages go

    def records(self, data: bytes, start: int, end: int, top: bool = False) -> bool:
        """Walk the records in ``data[start:end]``; True at the footer (which only the top level holds)."""
        i = start
        channels, order = self.channels, self.order
        while i < end:
            opcode, length = _RECORD.unpack_from(data, i)
            body, i = i + _RECORD_HEAD, i + _RECORD_HEAD + length
            if i > end:
                raise ValueError(f"record at byte {body - _RECORD_HEAD} runs past the end of its container")
            if opcode == _MESSAGE:
                target = channels.get(_U16.unpack_from(data, body)[0])
                if target is not None:
                    target[1].append(_U64.unpack_from(data, body + _MESSAGE_TIME)[0])
                    target[2].append(data[body + _MESSAGE_DATA:i])
                    if order is not None:
                        order.append(target[0])
            elif opcode == _CHANNEL:
                channel, _, topic_length = _CHANNEL_HEAD.unpack_from(data, body)
                start_topic = body + _CHANNEL_HEAD.size
                topic = data[start_topic:start_topic + topic_length].decode()
                if self.topics is None or topic in self.topics:
                    times, datas = self.out.setdefault(topic, ([], []))
                    channels[channel] = (topic, times, datas)
            elif opcode == _CHUNK and top:
                self._chunk(data, body)
            elif opcode == _FOOTER and top:
                return True
        return False

    def _chunk(self, data: bytes, body: int) -> None:
        _, _, size, crc, name_length = _CHUNK_HEAD.unpack_from(data, body)
        name_start = body + _CHUNK_HEAD.size
        compression = data[name_start:name_start + name_length].decode()
        (records_length,) = _U64.unpack_from(data, name_start + name_length)
        records_start = name_start + name_length + _U64.size
        records = _decompress(compression, data[records_start:records_start + records_length], size)
        if crc and zlib.crc32(records) != crc:
            raise ValueError(f"chunk at byte {body - _RECORD_HEAD} fails its CRC check")
        self.records(records, 0, len(records))


def _decompress(compression: str, data: bytes, size: int) -> bytes:
    if compression == "zstd":   # what RunLog writes
        records = zstandard.ZstdDecompressor().decompress(data, max_output_size=size)
    elif compression == "lz4":  # other MCAP writers' default; lz4 is a dependency of mcap, loaded only here
        import lz4.frame

        records = lz4.frame.decompress(data)
    elif compression == "":
        records = data
    else:
        raise ValueError(f"unknown chunk compression {compression!r}")
    if len(records) != size:
        raise ValueError(f"chunk decompresses to {len(records)} bytes, not {size}")
    return records
