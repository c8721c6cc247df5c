"""``slimebot replay`` on real trained jobs: the final models of the 1v1 and 2v2 smoke jobs.

Checks the video's frame count, that every MCAP message decodes against the schema stored
in the file (not the one in our process) and shows the recorded states, the clear errors,
and the ``slimebot figures --replays`` section.
"""

from __future__ import annotations

import json
import shutil
import zipfile
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory

from slimebot.agents.replay import replay
from slimebot.envs.drawing import count_frames, ffmpeg_executable
from slimebot.orchestrator.cli import main as slimebot

VIDEO = ".mp4" if ffmpeg_executable() else ".gif"


@pytest.fixture(scope="module")
def jobs(smoke_jobs) -> dict[str, Path]:
    """The two smoke jobs (1v1 and 2v2, a few seconds each), trained for real (conftest.smoke_jobs)."""
    for mode, (_, proc, _) in smoke_jobs.items():
        assert proc.returncode == 0, f"the {mode} smoke job failed: {proc.stderr[-3000:]}"
    folders = {mode: folder for mode, (folder, _, _) in smoke_jobs.items()}
    return {**folders, "sweep": folders["1v1"].parent}


def decoded_scene(path: Path) -> tuple[dict, list]:
    """(schemas by topic, [(topic, log_time, message)]) decoded with the file's own schemas."""
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        schemas = {ch.topic: summary.schemas[ch.schema_id] for ch in summary.channels.values()}
        messages = [(ch.topic, msg.log_time, decoded) for _, ch, msg, decoded in reader.iter_decoded_messages()]
    return schemas, messages


def test_replay_of_the_smoke_job_writes_video_and_scene(jobs, tmp_path, capsys):
    out = tmp_path / f"smoke{VIDEO}"
    assert slimebot(["replay", str(jobs["1v1"]), "--out", str(out), "--max-steps", "300", "--episodes", "3"]) == 0
    printed = capsys.readouterr().out
    assert "champion gen-0003 (left)" in printed and "depth 12" in printed  # smoke: 3 champions, depth 0 -> 12
    # the same replay in-process, to know the states the files must show (a seed gives the same play)
    result = replay(jobs["1v1"], tmp_path / f"again{VIDEO}", max_steps=300, episodes=3)
    tr = result.trajectory
    episodes_started = int(tr.episode.max()) + 1
    assert len(tr) == 300 + episodes_started
    assert count_frames(out) == len(tr)
    assert out.read_bytes() == result.video.read_bytes()  # deterministic given the seed

    schemas, messages = decoded_scene(out.with_suffix(".mcap"))
    assert {(t, s.name, s.encoding) for t, s in schemas.items()} == {
        ("/court", "foxglove.SceneUpdate", "protobuf"), ("/scene", "foxglove.SceneUpdate", "protobuf")}
    court = [m for t, _, m in messages if t == "/court"]
    frames = [(time, m) for t, time, m in messages if t == "/scene"]
    assert len(court) == 1 and len(frames) == len(tr)
    walls = [c for c in court[0].entities[0].cubes if abs(abs(c.pose.position.y) - 6.0) < 1e-6]
    assert len(walls) == 2  # the depth walls at z = +-6 (Foxglove's y = -z)
    for k in (0, 150, len(tr) - 1):
        time, update = frames[k]
        assert time == round(k / 30 * 1e9)  # real time, 30 steps per second
        by_id = {e.id: e for e in update.entities}
        players = [(s.pose.position.x, s.pose.position.z, -s.pose.position.y) for s in by_id["players"].spheres]
        np.testing.assert_allclose(players, tr.pos[k], atol=1e-4)  # foxglove (x, -z, y) -> game (x, y, z)
        b = by_id["ball"].spheres[0].pose.position
        np.testing.assert_allclose((b.x, b.z, -b.y), tr.ball[k], atol=1e-4)
        assert f"step {tr.step[k]}" in by_id["score"].texts[0].text


def test_2v2_replay_against_random_at_a_chosen_depth(jobs, tmp_path, capsys):
    out = tmp_path / "team.gif"
    code = slimebot(["replay", str(jobs["2v2"] / "final" / "teammate-2.zip"), "--opponent", "random",
                     "--depth", "20", "--max-steps", "90", "--out", str(out), "--no-scene", "--deterministic"])
    assert code == 0
    printed = capsys.readouterr().out
    assert "smoke-2v2 final (right) vs random buttons (left), 2v2, depth 20" in printed
    assert count_frames(out) == 91 and not out.with_suffix(".mcap").exists()
    result = replay(jobs["2v2"], None, opponent=str(jobs["2v2"] / "champions" / "gen-0001"), max_steps=10,
                    scene=tmp_path / "team.mcap")
    assert result.trajectory.n_players == 4 and result.video is None
    _, messages = decoded_scene(result.scene)
    assert all(len({e.id: e for e in m.entities}["players"].spheres) == 4 for t, _, m in messages if t == "/scene")


def error_of(argv: list[str], capsys) -> str:
    assert slimebot(argv) == 2
    return capsys.readouterr().err


def test_wrong_mode_and_bad_paths_give_clear_errors(jobs, tmp_path, capsys):
    out = str(tmp_path / "x.gif")
    err = error_of(["replay", str(jobs["2v2"]), "--opponent", str(jobs["1v1"] / "final" / "learner.zip"), "--out", out], capsys)
    assert "is a 1v1 model" in err and "is 2v2" in err and "18" in err
    err = error_of(["replay", str(tmp_path / "nowhere"), "--out", out], capsys)
    assert "nowhere does not exist" in err
    err = error_of(["replay", str(jobs["1v1"]), "--out", str(tmp_path / "x.avi")], capsys)
    assert "suffix must be one of .mp4, .gif" in err
    err = error_of(["replay", str(jobs["1v1"]), "--depth", "25", "--out", out], capsys)
    assert "--depth must be in [0, 24]" in err

    loose = tmp_path / "loose"
    loose.mkdir()
    shutil.copy(jobs["1v1"] / "final" / "learner.zip", loose / "learner.zip")
    err = error_of(["replay", str(loose / "learner.zip"), "--opponent", "champion", "--out", out], capsys)
    assert "--opponent champion needs a job folder" in err
    assert slimebot(["replay", str(loose), "--max-steps", "5", "--out", out]) == 0  # a folder of models: random, depth 0
    assert "opponent: random buttons" in capsys.readouterr().out

    err = error_of(["replay", str(tmp_path), "--out", out], capsys)
    assert "holds no models (learner.zip or teammate-1.zip + teammate-2.zip)" in err
    with zipfile.ZipFile(tmp_path / "junk.zip", "w") as z:
        z.writestr("hello.txt", "not a model")
    err = error_of(["replay", str(tmp_path / "junk.zip"), "--out", out], capsys)
    assert "junk.zip is not a stable-baselines3 PPO model" in err

    unfinished = tmp_path / "unfinished"
    unfinished.mkdir()
    shutil.copy(jobs["1v1"] / "job.toml", unfinished / "job.toml")
    err = error_of(["replay", str(unfinished), "--out", out], capsys)
    assert "has no final/ models yet" in err
    assert not list(tmp_path.glob("*.gif"))[1:]  # only the one successful replay wrote a video


def test_figures_report_links_a_replay_per_job(jobs, tmp_path):
    figures = tmp_path / "figures"
    assert slimebot(["figures", "--results", str(jobs["sweep"]), "--out", str(figures), "--format", "png",
                     "--replays", "--replay-steps", "60"]) == 0
    report = (figures / "report.md").read_text()
    section = report[report.index("## Replays"):]
    for job in ("smoke-1v1", "smoke-2v2"):
        assert f"[3D scene](replays/{job}.mcap)" in section
        assert count_frames(figures / "replays" / f"{job}{VIDEO}") == 61
        assert (figures / "replays" / f"{job}.mcap").stat().st_size > 0
    # off by default
    plain = tmp_path / "plain"
    assert slimebot(["figures", "--results", str(jobs["sweep"]), "--out", str(plain), "--format", "png"]) == 0
    assert "## Replays" not in (plain / "report.md").read_text() and not (plain / "replays").exists()


def test_bench_replay_prints_rates(capsys):
    assert slimebot(["bench", "replay", "--json", "--steps", "30"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["steps"] == 30
    for mode in ("1v1", "2v2"):
        assert {"play", "draw", "gif", "scene"} <= set(result[mode]) and all(v > 0 for v in result[mode].values())
