"""What a training run records: the topics, their schemas, and the MCAP writer and reader.

This module is the one owner of the log format (``docs/log-format.md``). Training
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
#: ``agents.config.JobConfig`` owns their keys (and ``ppo`` takes any stable-baselines3 keyword).
_CONFIG = _object({
    "name": _STR, "mode": {"type": "string", "enum": ["1v1", "2v2"]}, "seed": _INT, "total_steps": _INT,
    "checkpoint_every": _INT, "torch_threads": _INT,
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

# topic -> required fields with their JSON Schemas
TOPIC_FIELDS: dict[str, dict[str, dict]] = {
    "/job": {"job_id": _STR, "segment": _INT, "config": _CONFIG,
             "versions": _object({}, others=_STR, description="package -> version")},
    "/train/episode": {
        "step": _INT, "episode": _INT, "length": _INT, "depth": _NUM,
        "reward": _list(_NUM, _PER_AGENT), "contacts": _list(_NUM, _PER_AGENT),
        "region_steps": _list(_NUM, _PER_AGENT + "; steps in the teammate's region, 0 in 1v1"),
    },
    "/eval": {
        "step": _INT, "depth": _NUM, "n_episodes": _INT, "mean_length": _NUM,
        "std_length": _NUM, "mean_score": _NUM, "lengths": _list(_INT, "per episode"),
    },
    "/curriculum/increment": {"step": _INT, "old_depth": _NUM, "new_depth": _NUM, "eval_mean_length": _NUM},
    "/selfplay/champion": {"step": _INT, "generation": _INT, "score": _NUM},
    "/ppo/update": {"step": _INT, "agent": _STR, "values": SB3_VALUES},
}

# topic -> fields the trainer writes that older logs may lack
TOPIC_EXTRA_FIELDS: dict[str, dict[str, dict]] = {
    "/eval": {
        "scores": _list(_NUM, "per episode: the learners' lives taken minus lives lost"),
        "mean_contacts": _list(_NUM, "ball contacts per episode, " + _PER_AGENT),
        "champion_generation": {"type": "integer", "description": "the opponent's generation (0: random buttons)"},
    },
}

# topic -> the wall-clock values under "wall" (the only fields a resumed job may write differently)
WALL_FIELDS: dict[str, dict[str, dict]] = {
    "/job": {"host": _STR},
    "/eval": {"seconds": _NUM},
    "/ppo/update": {"fps": _NUM, "collect_s": _NUM, "train_s": _NUM, "time/fps": _NUM, "time/time_elapsed": _NUM},
}

# topic -> when it is written (the schema's description)
TOPIC_DESCRIPTIONS = {
    "/job": "once per segment: the job's id, config and package versions",
    "/train/episode": "each finished training episode",
    "/eval": "each evaluation against the current champion",
    "/curriculum/increment": "each depth increment (Algorithm 6.3)",
    "/selfplay/champion": "each new self-play champion",
    "/ppo/update": "each PPO update of one learning agent",
}

AGENT_NAMES = {"1v1": ["learner"], "2v2": ["teammate-1", "teammate-2"]}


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
