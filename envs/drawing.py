"""Drawing a replay: a top view and a side view of the court per step, written as MP4 or GIF.

A :class:`Trajectory` is what a replay recorded: the positions of the players and the
ball, the lives and the step, one row per frame. :class:`FrameDrawer` turns one row into
a picture with PIL (no matplotlib: a frame costs about a millisecond), and
:func:`write_video` streams the pictures to ffmpeg (the binary that ships inside the
``imageio-ffmpeg`` wheel) or, where there is none, into a GIF.

The picture, top to bottom: a header (episode, step, depth, each side's score and lives),
the top view (x along the court, the depth z downwards: the near side is at the bottom,
where the side view's camera stands), and the side view (x along the court, height y up).
The right team is the learners' (seat 0, and 1 in 2v2), drawn in warm colours; the left
team in blue; dots behind the ball show its path since the last serve (0.4 s at most).
The game's sizes come from :mod:`slimebot.envs.core`; this module needs neither torch nor the
trainer, and it is imported only where something is drawn (``slimebot replay``, an env
made with a ``render_mode``), so PIL loads only then.
"""

from __future__ import annotations

import functools
import shutil
from dataclasses import dataclass, field
from pathlib import Path
from typing import cast

import numpy as np
from PIL import Image, ImageDraw, ImageFont

from slimebot.envs.core import BALL_RADIUS, COURT_HALF_LENGTH, DT, NET_HALF_WIDTH, NET_HEIGHT, PLAYER_RADIUS, STUB_RADIUS
from slimebot.runlog.errors import UserInputError
from slimebot.runlog.game import MAX_DEPTH

FPS = round(1.0 / DT)  # one frame per game step: the video plays in real time
SIDE_VIEW_HEIGHT = 24.0  # the side view shows y in [0, 24]; a higher ball is marked at the top
TRAIL_FRAMES = 12  # the ball's path over the last 0.4 s

VIDEO_SUFFIXES = (".mp4", ".gif")


@dataclass
class Trajectory:
    """One replay, frame by frame (T frames, P players; seats as in ``envs/core.py``).

    ``lives`` holds (right side, left side). ``step`` is the step within the episode
    (0 is the state after the reset); ``episode`` counts from 0; ``ended`` marks the
    last frame of each finished episode.
    """

    mode: str
    depth: float
    pos: np.ndarray  # [T, P, 3] players (x, y, z)
    ball: np.ndarray  # [T, 3]
    lives: np.ndarray  # [T, 2]
    step: np.ndarray  # [T]
    episode: np.ndarray  # [T]
    ended: np.ndarray | None = None  # [T] bool; None: no episode finished
    max_lives: int = 5
    #: what plays each side, for the header: (right, left)
    side_names: tuple[str, str] = ("right", "left")
    metadata: dict[str, str] = field(default_factory=dict)

    def __post_init__(self) -> None:
        n = len(self.step)
        if self.ended is None:
            self.ended = np.zeros(n, dtype=bool)
        players = 2 if self.mode == "1v1" else 4
        shapes = {"pos": (n, players, 3), "ball": (n, 3), "lives": (n, 2), "episode": (n,), "ended": (n,)}
        for name, shape in shapes.items():
            if np.shape(getattr(self, name)) != shape:
                raise ValueError(f"Trajectory.{name} has shape {np.shape(getattr(self, name))}, expected {shape}")

    def __len__(self) -> int:
        return len(self.step)

    @property
    def n_players(self) -> int:
        return self.pos.shape[1]

    def score(self, frame: int) -> tuple[int, int]:
        """Points won so far in the frame's episode: (right side, left side)."""
        right_lives, left_lives = self.lives[frame]
        return self.max_lives - int(left_lives), self.max_lives - int(right_lives)


# --- colours -----------------------------------------------------------------------------
BACKGROUND = (246, 246, 242)
TEXT = (30, 30, 34)
FAINT_TEXT = (110, 110, 118)
OUTSIDE_DEPTH = (214, 214, 210)  # the floor beyond the depth walls (up to the maximum depth)
FLOOR = (233, 220, 178)
SKY = (232, 241, 250)
GROUND = (150, 132, 92)
WALL = (92, 64, 40)
NET = (70, 70, 76)
BALL = (250, 204, 20)
TRAIL = (196, 160, 40)
OUTLINE = (20, 20, 20)
# one colour per seat: right team warm (front, back), left team blue (front, back)
SEAT_COLOURS = {
    "1v1": [(228, 87, 46), (46, 134, 222)],
    "2v2": [(228, 87, 46), (168, 50, 26), (46, 134, 222), (27, 79, 138)],
}


@dataclass(frozen=True)
class Layout:
    """Where everything goes, in pixels; the defaults make an 800 x 864 picture."""

    scale: float = 16.0  # pixels per game unit
    margin: int = 16
    header: int = 56
    gap: int = 28  # above each view, for its title

    @property
    def width(self) -> int:
        return int(2 * COURT_HALF_LENGTH * self.scale) + 2 * self.margin

    @property
    def top_view_y0(self) -> int:
        return self.header + self.gap

    @property
    def side_view_y0(self) -> int:
        return self.top_view_y0 + int(MAX_DEPTH * self.scale) + self.gap

    @property
    def height(self) -> int:
        h = self.side_view_y0 + int(SIDE_VIEW_HEIGHT * self.scale) + self.margin
        return h + (-h) % 16  # a multiple of 16, as video encoders want

    def px(self, x: float) -> float:
        return self.margin + (x + COURT_HALF_LENGTH) * self.scale

    def top(self, z: float) -> float:
        """Screen row of depth z in the top view (z = 0 in the middle, +z downwards)."""
        return self.top_view_y0 + (MAX_DEPTH / 2 + z) * self.scale

    def side(self, y: float) -> float:
        """Screen row of height y in the side view."""
        return self.side_view_y0 + (SIDE_VIEW_HEIGHT - y) * self.scale


@functools.lru_cache(maxsize=None)
def _font(size: int) -> ImageFont.ImageFont | ImageFont.FreeTypeFont:
    return ImageFont.load_default(size=size)


class FrameDrawer:
    """Draws the frames of one trajectory: the court once, then the moving parts per frame."""

    def __init__(self, trajectory: Trajectory, layout: Layout = Layout()):
        self.trajectory = trajectory
        self.layout = layout
        self.colours = SEAT_COLOURS[trajectory.mode]
        self.font = _font(15)
        self.small_font = _font(12)
        self.background = self._draw_court()

    @property
    def size(self) -> tuple[int, int]:
        return self.layout.width, self.layout.height

    def _draw_court(self) -> Image.Image:
        L, depth = self.layout, self.trajectory.depth
        image = Image.new("RGB", (L.width, L.height), BACKGROUND)
        draw = ImageDraw.Draw(image)
        x0, x1 = L.px(-COURT_HALF_LENGTH), L.px(COURT_HALF_LENGTH)
        # top view: the floor up to the maximum depth, the playable part between the walls
        draw.rectangle([x0, L.top(-MAX_DEPTH / 2), x1, L.top(MAX_DEPTH / 2)], fill=OUTSIDE_DEPTH)
        draw.rectangle([x0, L.top(-depth / 2), x1, L.top(depth / 2)], fill=FLOOR)
        for z in (-depth / 2, depth / 2):
            draw.line([x0, L.top(z), x1, L.top(z)], fill=WALL, width=3)
        draw.rectangle([L.px(-NET_HALF_WIDTH), L.top(-depth / 2) - 1, L.px(NET_HALF_WIDTH), L.top(depth / 2) + 1], fill=NET)
        walls = f"walls at z = \u00b1{depth / 2:g}" if depth > 2 * BALL_RADIUS else "no depth walls: the 2D game, z = 0"
        draw.text((x0, L.top_view_y0 - 20), f"top view: length x, depth z ({walls})", fill=FAINT_TEXT, font=self.small_font)
        # side view: sky, ground, net with its round stub
        draw.rectangle([x0, L.side(SIDE_VIEW_HEIGHT), x1, L.side(0)], fill=SKY)
        draw.line([x0, L.side(0), x1, L.side(0)], fill=GROUND, width=3)
        draw.rectangle([L.px(-NET_HALF_WIDTH), L.side(NET_HEIGHT), L.px(NET_HALF_WIDTH), L.side(0)], fill=NET)
        r = STUB_RADIUS * L.scale
        cx, cy = L.px(0.0), L.side(NET_HEIGHT)
        draw.ellipse([cx - r, cy - r, cx + r, cy + r], fill=NET)
        draw.text((x0, L.side_view_y0 - 20), "side view: length x, height y", fill=FAINT_TEXT, font=self.small_font)
        return image

    def draw(self, frame: int) -> Image.Image:
        """The picture of one frame."""
        tr, L = self.trajectory, self.layout
        image = self.background.copy()
        draw = ImageDraw.Draw(image)
        self._draw_header(draw, frame)
        self._draw_trail(draw, frame)  # under the bodies
        r_player, r_ball = PLAYER_RADIUS * L.scale, BALL_RADIUS * L.scale
        # the side view looks from +z: draw the farther (smaller z) bodies first; the ball last, always seen
        order = np.argsort(tr.pos[frame, :, 2])
        for seat in order:
            x, y, z = tr.pos[frame, seat]
            colour = self.colours[seat]
            cx, cz = L.px(x), L.top(z)
            draw.ellipse([cx - r_player, cz - r_player, cx + r_player, cz + r_player], fill=colour, outline=OUTLINE)
            cy = L.side(y)
            draw.pieslice([cx - r_player, cy - r_player, cx + r_player, cy + r_player], 180, 360, fill=colour, outline=OUTLINE)
            if tr.n_players == 4:
                label = str(seat % 2 + 1)  # teammate 1 (front) or 2 (back)
                draw.text((cx, cz), label, fill=(255, 255, 255), font=self.small_font, anchor="mm")
                draw.text((cx, cy - r_player / 2), label, fill=(255, 255, 255), font=self.small_font, anchor="mm")
        bx, by, bz = tr.ball[frame]
        cx = L.px(bx)
        draw.ellipse([cx - r_ball, L.top(bz) - r_ball, cx + r_ball, L.top(bz) + r_ball], fill=BALL, outline=OUTLINE, width=2)
        if by <= SIDE_VIEW_HEIGHT - BALL_RADIUS:
            cy = L.side(by)
            draw.ellipse([cx - r_ball, cy - r_ball, cx + r_ball, cy + r_ball], fill=BALL, outline=OUTLINE, width=2)
        else:  # above the view: a marker at its top edge with the height
            top = L.side(SIDE_VIEW_HEIGHT)
            draw.polygon([(cx, top), (cx - 6, top + 10), (cx + 6, top + 10)], fill=BALL, outline=OUTLINE)
            draw.text((cx + 9, top + 1), f"y={by:.0f}", fill=TEXT, font=self.small_font)
        return image

    def _draw_trail(self, draw: ImageDraw.ImageDraw, frame: int) -> None:
        """Small dots where the ball was in the last few frames, back to the last serve: its path."""
        tr, L = self.trajectory, self.layout
        ended = cast(np.ndarray, tr.ended)  # an array once __post_init__ ran
        for k in range(frame - 1, max(-1, frame - 1 - TRAIL_FRAMES), -1):
            x, y, z = tr.ball[k]
            nx, ny, _ = tr.ball[k + 1]
            if ended[k] or tr.episode[k] != tr.episode[frame] or np.hypot(x - nx, y - ny) > 3.0:
                break  # a new episode or the serve after a point: a jump, not a path
            cx = L.px(x)
            for cy in (L.top(z), L.side(y)):
                draw.ellipse([cx - 2, cy - 2, cx + 2, cy + 2], fill=TRAIL)

    def _draw_header(self, draw: ImageDraw.ImageDraw, frame: int) -> None:
        tr, L = self.trajectory, self.layout
        right_score, left_score = tr.score(frame)
        right_lives, left_lives = (int(v) for v in tr.lives[frame])
        left_colour, right_colour = self.colours[-1 if tr.n_players == 2 else 2], self.colours[0]
        draw.text((L.margin, 8), f"episode {int(tr.episode[frame]) + 1}   step {int(tr.step[frame])}   depth {tr.depth:g}",
                  fill=TEXT, font=self.font)
        mid = L.width / 2
        draw.text((mid, 8), f"{left_score} : {right_score}", fill=TEXT, font=_font(18), anchor="mt")
        self._draw_lives(draw, mid - 40, left_lives, left_colour, direction=-1)
        self._draw_lives(draw, mid + 40, right_lives, right_colour, direction=+1)
        right_name, left_name = tr.side_names
        draw.text((L.margin, 32), f"left: {left_name}", fill=left_colour, font=self.small_font)
        draw.text((L.width - L.margin, 32), f"right: {right_name}", fill=right_colour, font=self.small_font, anchor="ra")
        if cast(np.ndarray, tr.ended)[frame]:  # an array once __post_init__ ran
            winner = "left wins" if left_score > right_score else "right wins" if right_score > left_score else "a draw"
            draw.text((mid, 34), f"episode over: {winner}", fill=TEXT, font=self.font, anchor="mt")

    def _draw_lives(self, draw: ImageDraw.ImageDraw, x: float, lives: int, colour: tuple, direction: int) -> None:
        """One dot per life, filled while the life is left, growing away from the score."""
        r = 5
        for k in range(self.trajectory.max_lives):
            cx = x + direction * (k * 3 * r + r)
            filled = k < lives
            draw.ellipse([cx - r, 17 - r, cx + r, 17 + r], fill=colour if filled else None, outline=colour, width=2)


def ffmpeg_executable() -> str | None:
    """The ffmpeg binary of the imageio-ffmpeg wheel (or ``IMAGEIO_FFMPEG_EXE``, or the
    system's), or None when there is none that can run."""
    try:
        import imageio_ffmpeg

        exe = imageio_ffmpeg.get_ffmpeg_exe()
    except (ImportError, RuntimeError):
        return None
    return exe if shutil.which(exe) else None  # IMAGEIO_FFMPEG_EXE is returned unchecked


def video_path(out: Path | str) -> Path:
    """The file the video goes to: ``out`` itself, or ``out`` as a GIF when it asks for
    MP4 and no ffmpeg is there. Raises :class:`UserInputError` for another suffix."""
    out = Path(out)
    suffix = out.suffix.lower()
    if suffix not in VIDEO_SUFFIXES:
        raise UserInputError(f"video file {out}: the suffix must be one of {', '.join(VIDEO_SUFFIXES)}, got {out.suffix!r}")
    if suffix == ".mp4" and ffmpeg_executable() is None:
        return out.with_suffix(".gif")
    return out


def write_video(trajectory: Trajectory, out: Path | str, layout: Layout = Layout()) -> Path:
    """Draw every frame of ``trajectory`` into ``out`` (see :func:`video_path`); returns the path written."""
    if len(trajectory) == 0:
        raise ValueError("the trajectory has no frames to draw")
    path = video_path(out)
    path.parent.mkdir(parents=True, exist_ok=True)
    drawer = FrameDrawer(trajectory, layout)
    frames = (drawer.draw(k) for k in range(len(trajectory)))
    tmp = path.with_name(f".{path.stem}.tmp{path.suffix}")  # a half-written video never has the final name
    try:
        if path.suffix.lower() == ".mp4":
            _write_mp4(frames, drawer.size, tmp)
        else:
            _write_gif(frames, tmp)
        tmp.replace(path)
    finally:
        tmp.unlink(missing_ok=True)
    return path


def _write_mp4(frames, size: tuple[int, int], path: Path) -> None:
    import imageio_ffmpeg

    writer = imageio_ffmpeg.write_frames(str(path), size, fps=FPS, codec="libx264", pix_fmt_out="yuv420p",
                                         quality=7, macro_block_size=16, ffmpeg_log_level="error",
                                         output_params=["-preset", "veryfast"])
    writer.send(None)  # start ffmpeg
    try:
        for image in frames:
            writer.send(image.tobytes())
    finally:
        writer.close()


def _write_gif(frames, path: Path) -> None:
    # Every frame is mapped onto one palette (the colours above are few), which is much
    # faster than an adaptive palette per frame and keeps colours steady between frames.
    # (PIL merges identical consecutive frames, adding up their durations; frames of a
    # replay always differ, if only in the step shown.)
    frames = iter(frames)
    first = next(frames).quantize(colors=64, dither=Image.Dither.NONE)
    rest = (image.quantize(palette=first, dither=Image.Dither.NONE) for image in frames)
    first.save(path, format="GIF", save_all=True, append_images=rest, duration=round(1000 * DT), loop=0, optimize=False)


def count_frames(path: Path | str) -> int:
    """How many frames a video written by :func:`write_video` holds (MP4 or GIF)."""
    path = Path(path)
    if path.suffix.lower() == ".gif":
        with Image.open(path) as image:
            return image.n_frames
    import imageio_ffmpeg

    frames, _ = imageio_ffmpeg.count_frames_and_secs(str(path))
    return frames
