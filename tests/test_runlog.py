"""The ground floor (``runlog``): the log format's reader against the mcap library's, damage, its imports, and durations."""

import subprocess
import sys

import pytest
from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer

from slimebot.runlog.format import (EPISODE, EVAL, INCREMENT, JOB, CorruptSegmentError, Record, RunLog, closed_segments,
                           read_log_dir, read_records, read_segment)


def _log(tmp_path, episodes: int = 5):
    """A log of two closed segments: /job, episodes, an evaluation and an increment in each."""
    log = RunLog(tmp_path / "log", "job-1", {"config": {"mode": "1v1"}, "versions": {}})
    for segment in range(2):
        for i in range(episodes):
            step = 100 * (segment * episodes + i + 1)
            log.write(EPISODE, {"step": step, "episode": i, "length": 100, "depth": 0.0, "reward": [float("nan")],
                                "contacts": [1.0], "region_steps": [0.0]}, log_time_ns=step)
            if i == 2:
                log.write(EVAL, {"step": step, "depth": 0.0, "n_episodes": 2, "mean_length": 450.5, "std_length": 0.5,
                                 "mean_score": 0.0, "lengths": [450, 451]}, log_time_ns=step)
                log.write(INCREMENT, {"step": step, "old_depth": 0.0, "new_depth": 1.0, "eval_mean_length": 450.5},
                          log_time_ns=step)
        log.close_segment()
    return tmp_path / "log"


def _library(path, topics=None) -> list[Record]:
    """The reference: the mcap library's reader, in file order."""
    import json

    with open(path, "rb") as f:
        return [Record(channel.topic, message.log_time, json.loads(message.data))
                for _, channel, message in make_reader(f).iter_messages(topics=topics, log_time_order=False)]


def _same(a: list[Record], b: list[Record]) -> bool:
    # NaN != NaN: compare the JSON texts
    import json

    return [(r.topic, r.log_time_ns, json.dumps(r.payload)) for r in a] == \
           [(r.topic, r.log_time_ns, json.dumps(r.payload)) for r in b]


def test_the_reader_agrees_with_the_mcap_library(tmp_path):
    segments = closed_segments(_log(tmp_path))
    assert len(segments) == 2
    for segment in segments:
        assert _same(list(read_records(segment)), _library(segment))      # every topic, in the order written
        wanted = [JOB, EVAL, INCREMENT]
        assert _same(list(read_records(segment, wanted)), _library(segment, wanted))
        by_topic = read_segment(segment, [EPISODE, EVAL])
        assert set(by_topic) == {EPISODE, EVAL}                           # only the topics asked for
        reference = [r for r in _library(segment) if r.topic == EPISODE]
        assert by_topic[EPISODE].log_time_ns == [r.log_time_ns for r in reference]
        assert [p["step"] for p in by_topic[EPISODE].payloads] == [r.payload["step"] for r in reference]
    records = list(read_log_dir(tmp_path / "log"))
    assert [r.payload["segment"] for r in records if r.topic == JOB] == [1, 2]
    assert [r.topic for r in records[:5]] == [JOB, EPISODE, EPISODE, EPISODE, EVAL]


@pytest.mark.parametrize("compression", [CompressionType.LZ4, CompressionType.NONE])
def test_chunks_of_other_writers_are_read_too(tmp_path, compression):
    path = tmp_path / "other.mcap"
    with open(path, "wb") as f:
        writer = Writer(f, compression=compression)
        writer.start()
        schema = writer.register_schema(name="s", encoding="jsonschema", data=b"{}")
        channel = writer.register_channel(topic=EVAL, message_encoding="json", schema_id=schema)
        for step in range(3):
            writer.add_message(channel, log_time=step, data=b'{"step": %d}' % step, publish_time=step)
        writer.finish()
    assert read_segment(path)[EVAL].payloads == [{"step": 0}, {"step": 1}, {"step": 2}]


def test_damaged_segments_raise_naming_the_file(tmp_path):
    segment = closed_segments(_log(tmp_path))[0]
    data = segment.read_bytes()
    flipped = bytearray(data)
    flipped[flipped.index(b"zstd") + 4 + 8 + 20] ^= 0xFF                 # one byte of the compressed messages
    for name, damaged in (("flipped", bytes(flipped)), ("truncated", data[:200]), ("unclosed", data[:-40] + data[-8:])):
        path = tmp_path / f"{name}.mcap"
        path.write_bytes(damaged)
        with pytest.raises(CorruptSegmentError, match=f"{name}.mcap is unreadable") as caught:
            read_segment(path)
        assert caught.value.path == path and caught.value.reason


PROJECT = {"runlog", "envs", "agents", "orchestrator", "results", "torch"}  # torch: what agents/ brings


def loaded_packages(*modules: str) -> set[str]:
    """The packages a fresh interpreter holds after importing ``modules``: top-level ones, and
    slimebot's own by their names under it (``slimebot.envs.core`` counts as ``envs``)."""
    code = (f"import sys, {', '.join(modules)}; "
            "print(' '.join({m.removeprefix('slimebot.').split('.')[0] for m in sys.modules}))")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    return set(done.stdout.split())


def test_runlog_imports_nothing_of_the_project_but_itself():
    assert loaded_packages("slimebot.runlog.format") & PROJECT == {"runlog"}


def test_durations_print_as_a_clock_or_in_a_legible_unit():
    from slimebot.runlog.duration import clock, readable

    assert [clock(s) for s in (None, 0, 59.6, 3599.4, 90_061)] == ["-", "0:00:00", "0:01:00", "0:59:59", "25:01:01"]
    assert [readable(s) for s in (0.51, 42, 450, 112_320, 786_240)] == ["0.51 s", "42 s", "7.5 min", "31.2 h", "9.1 days"]


def test_one_definition_of_a_sweep_folder_serves_the_figures_and_the_orchestrator(tmp_path):
    from slimebot.runlog.format import QUEUE_FILENAME, holds_queue, sweep_dirs

    def sweep(name: str, queue: bool, job: bool):
        (tmp_path / name).mkdir()
        if queue:
            (tmp_path / name / QUEUE_FILENAME).write_text("")
        if job:
            (tmp_path / name / "job-1" / "log").mkdir(parents=True)
        return tmp_path / name

    a, b, c = sweep("a", queue=True, job=True), sweep("b", queue=False, job=True), sweep("c", queue=True, job=False)
    hidden = sweep(".hidden", queue=True, job=True)
    assert sweep_dirs(tmp_path) == [a, b]  # the figures: job folders (logs copied without the queue too)
    assert sweep_dirs(tmp_path, holds=holds_queue) == [a, c]  # the orchestrator: the queue (no job started yet too)
    assert sweep_dirs(a) == sweep_dirs(a, holds=holds_queue) == [a]  # a sweep folder is its own
    assert sweep_dirs(tmp_path, "c") == [] and sweep_dirs(tmp_path, "c", holds=holds_queue) == [c]
    assert sweep_dirs(a, "a") == [a] and sweep_dirs(tmp_path, ".hidden") == [hidden]  # by name: hidden ones too
    assert sweep_dirs(tmp_path / "nowhere") == sweep_dirs(tmp_path / "nowhere", holds=holds_queue) == []
