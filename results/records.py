"""What a training run records: the topics, their schemas, and the MCAP writer and reader.

This module is the one owner of the log format (``shared/spec/logging.md``). Training
writes through :class:`RunLog`; the sweep status and the figures read through
:func:`read_log_dir`. Any MCAP tool (Foxglove, the ``mcap`` CLI) can read the files too:
each topic is a channel of JSON messages described by a JSON Schema.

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
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable, Iterator

from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer

SEGMENT_GLOB = "segment-*.mcap"
PART_SUFFIX = ".part"

# topic -> (title, required fields with their JSON Schema types)
_NUM = {"type": "number"}
_INT = {"type": "integer"}
_NUM_LIST = {"type": "array", "items": {"type": "number"}}
_OBJ = {"type": "object"}

TOPIC_FIELDS: dict[str, dict[str, dict]] = {
    # once per segment: what ran, where
    "/job": {"job_id": {"type": "string"}, "segment": _INT, "config": _OBJ, "versions": _OBJ},
    # each finished training episode; lists run over the learning agents
    # (1v1: [learner]; 2v2: [teammate-1, teammate-2])
    "/train/episode": {
        "step": _INT, "episode": _INT, "length": _INT, "depth": _NUM,
        "reward": _NUM_LIST, "contacts": _NUM_LIST, "region_steps": _NUM_LIST,
    },
    # each evaluation against the current champion
    "/eval": {
        "step": _INT, "depth": _NUM, "n_episodes": _INT, "mean_length": _NUM,
        "std_length": _NUM, "mean_score": _NUM, "lengths": _NUM_LIST,
    },
    # each depth increment (Algorithm 6.3)
    "/curriculum/increment": {"step": _INT, "old_depth": _NUM, "new_depth": _NUM, "eval_mean_length": _NUM},
    # each new self-play champion
    "/selfplay/champion": {"step": _INT, "generation": _INT, "score": _NUM},
    # each PPO update of one learning agent; values: the stable-baselines3 logger's
    "/ppo/update": {"step": _INT, "agent": {"type": "string"}, "values": _OBJ},
}

AGENT_NAMES = {"1v1": ["learner"], "2v2": ["teammate-1", "teammate-2"]}


def topic_schema(topic: str) -> dict:
    """The JSON Schema of a topic's messages (extra fields are allowed)."""
    fields = TOPIC_FIELDS[topic]
    return {
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": topic,
        "type": "object",
        "properties": {**fields, "wall": _OBJ},
        "required": list(fields),
    }


class CorruptSegmentError(Exception):
    """A log segment that cannot be read; the message names the file."""


@dataclass(frozen=True)
class Record:
    """One decoded message."""

    topic: str
    log_time_ns: int
    payload: dict[str, Any]


def segment_path(log_dir: Path, number: int) -> Path:
    return Path(log_dir) / f"segment-{number:05d}.mcap"


def closed_segments(log_dir: Path) -> list[Path]:
    """The closed segments of a log folder, in order."""
    return sorted(Path(log_dir).glob(SEGMENT_GLOB))


def _segment_number(path: Path) -> int:
    return int(path.name.split("-")[1].split(".")[0])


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
        self._file = None
        self._writer: Writer | None = None
        self._channels: dict[str, int] = {}

    @classmethod
    def resume(cls, log_dir: Path | str, job_id: str, job_payload: dict[str, Any], closed: int) -> "RunLog":
        """Continue after ``closed`` segments: anything newer (open or closed later) is discarded."""
        log_dir = Path(log_dir)
        for stale in log_dir.glob("segment-*.mcap*"):
            if stale.name.endswith(PART_SUFFIX) or _segment_number(stale) > closed:
                stale.unlink()
        return cls(log_dir, job_id, job_payload, next_segment=closed + 1)

    @property
    def closed_count(self) -> int:
        """How many segments this log has closed (the number a checkpoint records)."""
        return self.next_segment - 1

    def _open(self) -> None:
        path = segment_path(self.log_dir, self.next_segment)
        self._file = open(str(path) + PART_SUFFIX, "wb")
        self._writer = Writer(self._file, compression=CompressionType.ZSTD)
        self._writer.start(profile="", library="slimebot")
        self._channels = {}
        for topic in TOPIC_FIELDS:
            schema_id = self._writer.register_schema(
                name=topic, encoding="jsonschema", data=json.dumps(topic_schema(topic)).encode()
            )
            self._channels[topic] = self._writer.register_channel(topic=topic, message_encoding="json", schema_id=schema_id)
        self._write_now("/job", {"job_id": self.job_id, "segment": self.next_segment, **self._job_payload})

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
        self._writer.add_message(channel_id=self._channels[topic], log_time=now, data=data, publish_time=now)

    def close_segment(self) -> int:
        """Finish the open segment (if any) durably; returns the number of closed segments.

        A segment is opened even when nothing was written since the last close, so that
        segment numbers and checkpoints stay in one-to-one correspondence.
        """
        if self._writer is None:
            self._open()
        self._writer.finish()
        self._file.flush()
        os.fsync(self._file.fileno())
        self._file.close()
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


def read_segment(path: Path | str, topics: Iterable[str] | None = None) -> Iterator[Record]:
    """Decode the messages of one closed segment, in log-time order."""
    path = Path(path)
    try:
        with open(path, "rb") as f:
            reader = make_reader(f)
            wanted = list(topics) if topics is not None else None
            records = [
                Record(channel.topic, message.log_time, json.loads(message.data))
                for _, channel, message in reader.iter_messages(topics=wanted, log_time_order=False)
            ]
    except Exception as err:  # mcap raises many types on damaged files
        raise CorruptSegmentError(f"log segment {path} is unreadable: {type(err).__name__}: {err}") from err
    yield from records


def read_log_dir(log_dir: Path | str, topics: Iterable[str] | None = None) -> Iterator[Record]:
    """Every message of every closed segment of one job, segment by segment."""
    topics = list(topics) if topics is not None else None
    for path in closed_segments(Path(log_dir)):
        yield from read_segment(path, topics)
