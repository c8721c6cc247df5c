"""Drawing replays: frames show the bodies where they are; videos hold one frame per state."""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest
from PIL import Image

from slimebot.envs.actions import random_buttons
from slimebot.envs.core import GameConfig, SlimeVolleyCore
from slimebot.envs.curriculum import DepthCurriculum
from slimebot.envs.drawing import (BALL, FLOOR, OUTSIDE_DEPTH, SEAT_COLOURS, TRAIL, FrameDrawer, Layout, Trajectory, count_frames,
                          ffmpeg_executable, video_path, write_video)
from test_runlog import PROJECT, loaded_packages


def random_trajectory(mode: str, depth: float, steps: int, seed: int = 3) -> Trajectory:
    """States of a real game with random buttons (every frame before its step)."""
    core = SlimeVolleyCore(1, GameConfig(mode=mode), DepthCurriculum(init_depth=depth, stuck=True), seed=seed)
    rng = np.random.default_rng(seed)
    core.reset()
    rows = []
    for t in range(steps):
        rows.append((core.pos[0].copy(), core.ball_pos[0].copy(), core.lives[0].copy(), int(core.t[0])))
        core.step(random_buttons(rng, (1, core.n_players)))
    pos, ball, lives, step = (np.array(x) for x in zip(*rows))
    return Trajectory(mode, depth, pos, ball, lives, step, np.zeros(steps, np.int64), side_names=("a", "b"))


def pixel(image: Image.Image, xy) -> tuple[int, int, int]:
    return image.getpixel((int(round(xy[0])), int(round(xy[1]))))


@pytest.mark.parametrize("mode,depth", [("1v1", 0.0), ("1v1", 10.0), ("2v2", 24.0)])
def test_frames_show_players_and_ball_where_they_are(mode, depth):
    tr = random_trajectory(mode, depth, 60)
    layout = Layout()
    drawer = FrameDrawer(tr, layout)
    for frame in (0, 35, 59):
        image = drawer.draw(frame)
        assert image.size == (layout.width, layout.height) and layout.height % 16 == 0
        for seat in range(tr.n_players):
            x, y, z = tr.pos[frame, seat]
            # the top view: a disc around (x, z); the side view: the dome above (x, y). Where
            # two bodies overlap the one drawn last covers the other, so any player's colour
            assert pixel(image, (layout.px(x) + 0.7 * 16, layout.top(z))) in SEAT_COLOURS[mode]
            assert pixel(image, (layout.px(x) + 0.7 * 16, layout.side(y) - 3)) in SEAT_COLOURS[mode]
        colours = {c for _, c in image.getcolors(maxcolors=1 << 16)}
        assert set(SEAT_COLOURS[mode]) <= colours  # every seat is drawn in its own colour
        bx, by, bz = tr.ball[frame]
        assert pixel(image, (layout.px(bx), layout.top(bz))) == BALL
        if by < 23.0:
            assert pixel(image, (layout.px(bx), layout.side(by))) == BALL


def test_depth_walls_bound_the_floor():
    layout = Layout()
    image = FrameDrawer(random_trajectory("1v1", 8.0, 2), layout).draw(0)
    x = layout.px(-18.0)  # far from players and net
    assert pixel(image, (x, layout.top(3.0))) == FLOOR  # inside the walls at z = +-4
    assert pixel(image, (x, layout.top(6.0))) == OUTSIDE_DEPTH  # beyond them


def test_ended_frame_says_who_won():
    tr = random_trajectory("1v1", 0.0, 3)
    tr.lives[2] = (0, 3)
    tr.ended[2] = True
    drawer = FrameDrawer(tr)
    assert tr.score(2) == (2, 5)  # right took 2 lives, left all 5
    assert drawer.draw(2).tobytes() != drawer.draw(1).tobytes()


@pytest.mark.parametrize("suffix", [".mp4", ".gif"])
def test_video_has_one_frame_per_state(tmp_path, suffix):
    if suffix == ".mp4" and ffmpeg_executable() is None:
        pytest.skip("no ffmpeg (imageio-ffmpeg ships one on the usual platforms)")
    tr = random_trajectory("2v2", 6.0, 75)
    path = write_video(tr, tmp_path / f"replay{suffix}")
    assert path == tmp_path / f"replay{suffix}" and path.stat().st_size > 0
    assert count_frames(path) == 75
    assert not list(tmp_path.glob(".*tmp*"))  # no temporary file left behind


def test_gif_frames_keep_the_drawing(tmp_path):
    tr = random_trajectory("1v1", 12.0, 5)
    with Image.open(write_video(tr, tmp_path / "r.gif")) as gif:
        gif.seek(4)
        frame = gif.convert("RGB")
    drawn = FrameDrawer(tr).draw(4)
    layout = Layout()
    for seat in range(2):  # the colours survive the GIF's palette
        x, y, z = tr.pos[4, seat]
        at = (layout.px(x), layout.top(z))
        assert pixel(frame, at) == pixel(drawn, at) == SEAT_COLOURS["1v1"][seat]


def test_video_suffix_is_checked():
    with pytest.raises(ValueError, match=r"\.mp4, \.gif"):
        video_path("replay.avi")
    assert video_path("x.gif").suffix == ".gif"


def test_mp4_falls_back_to_gif_without_ffmpeg(tmp_path):
    # imageio-ffmpeg finds no binary when IMAGEIO_FFMPEG_EXE points at a missing file
    code = ("import sys, numpy as np; from slimebot.envs.drawing import Trajectory, write_video;"
            "z = np.zeros; tr = Trajectory('1v1', 0.0, z((4, 2, 3)), z((4, 3)), z((4, 2)), np.arange(4), z(4));"
            "print(write_video(tr, sys.argv[1]))")
    env = {**os.environ, "IMAGEIO_FFMPEG_EXE": str(tmp_path / "no-ffmpeg")}
    done = subprocess.run([sys.executable, "-c", code, str(tmp_path / "r.mp4")], capture_output=True, text=True, env=env)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == str(tmp_path / "r.gif")
    assert count_frames(tmp_path / "r.gif") == 4 and not (tmp_path / "r.mp4").exists()


def test_trajectory_shapes_are_checked():
    with pytest.raises(ValueError, match="pos"):
        Trajectory("2v2", 0.0, np.zeros((3, 2, 3)), np.zeros((3, 3)), np.zeros((3, 2)), np.arange(3), np.zeros(3))


def test_drawing_needs_only_the_game():
    # the env's rgb_array frames are drawn here: envs/ imports nothing of the project but
    # itself and the ground floor (runlog/)
    assert loaded_packages("slimebot.envs.drawing", "slimebot.envs.render") & PROJECT == {"envs", "runlog"}


def test_the_ball_leaves_a_short_path_that_stops_at_a_serve():
    n = 20
    ball = np.stack([np.linspace(-20.0, -10.0, n), np.full(n, 8.0), np.zeros(n)], axis=1)
    ball[15:] = (0.0, 10.5, 0.0)  # a point at frame 15: the ball is served again from above the net
    pos = np.tile([[12.0, 0.0, 0.0], [-12.0, 0.0, 0.0]], (n, 1, 1))
    tr = Trajectory("1v1", 10.0, pos, ball, np.full((n, 2), 5), np.arange(n), np.zeros(n))
    drawer, layout = FrameDrawer(tr), Layout()
    image = drawer.draw(14)
    for k in (6, 10):  # frames within the trail's reach
        assert pixel(image, (layout.px(ball[k, 0]), layout.side(ball[k, 1]))) == TRAIL
        assert pixel(image, (layout.px(ball[k, 0]), layout.top(ball[k, 2]))) == TRAIL
    after_serve = drawer.draw(16)
    assert pixel(after_serve, (layout.px(ball[13, 0]), layout.side(ball[13, 1]))) != TRAIL
