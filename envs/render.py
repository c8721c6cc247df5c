"""Pictures of one game for gymnasium's render modes, drawn by the replay's renderer.

:class:`GameFrames` keeps the few latest states of game 0 of a core (the current one and
the ball's trail behind it) and draws the current one with
:class:`slimebot.envs.drawing.FrameDrawer`, the same picture as ``slimebot replay``: a header
(episode, step, depth, score and lives), a top view and a side view. :class:`Window`
shows pictures on screen for ``render_mode="human"``, where a display exists.

Imported only when an env renders: PIL (and for a window, matplotlib) load then.
"""

from __future__ import annotations

from collections import deque
from typing import Any

import numpy as np

from slimebot.envs.core import EpisodeStats, SlimeVolleyCore, bodies_from_observation
from slimebot.envs.drawing import FPS, TRAIL_FRAMES, FrameDrawer, Trajectory

# matplotlib backends that draw into files, not windows (Jupyter's inline one only shows still pictures)
_NON_INTERACTIVE = {"agg", "cairo", "pdf", "pgf", "ps", "svg", "template"}


class GameFrames:
    """The latest states of game 0 of a core, and their picture.

    Call :meth:`reset` after the core's reset and :meth:`step` after each of its steps;
    :meth:`picture` draws the state the last call left, an ended episode's last state
    included (read from its final observation: the core has already reset the game).
    """

    def __init__(self, mode: str, max_lives: int, side_names: tuple[str, str] = ("agent", "opponent")):
        self.mode = mode
        self.max_lives = max_lives
        self.side_names = side_names
        # the current state and the ones behind it that the ball's trail needs
        self.states: deque[tuple] = deque(maxlen=TRAIL_FRAMES + 1)
        self.episode = -1
        self._drawer: FrameDrawer | None = None

    def reset(self, core: SlimeVolleyCore) -> None:
        self.episode += 1
        self.states.clear()
        self._record(core.pos[0], core.ball_pos[0], core.lives[0], 0, ended=False)

    def step(self, core: SlimeVolleyCore, done: np.ndarray, ended: EpisodeStats) -> None:
        if not done[0]:
            self._record(core.pos[0], core.ball_pos[0], core.lives[0], int(core.t[0]), ended=False)
            return
        players, ball = bodies_from_observation(ended.final_obs[0, 0], self.mode)
        self._record(players, ball, ended.lives[0], int(ended.length[0]), ended=True)

    def _record(self, pos: np.ndarray, ball: np.ndarray, lives: np.ndarray, step: int, ended: bool) -> None:
        self.states.append((np.array(pos, dtype=np.float32), np.array(ball, dtype=np.float32),
                            np.array(lives, dtype=np.int16), step, self.episode, ended))

    def picture(self, depth: float) -> np.ndarray:
        """The current state as an RGB image, uint8 [height, width, 3]."""
        if not self.states:
            raise RuntimeError("nothing to draw yet: call reset() first")
        pos, ball, lives, step, episode, ended = (np.array(column) for column in zip(*self.states))
        trajectory = Trajectory(mode=self.mode, depth=float(depth), pos=pos, ball=ball, lives=lives, step=step,
                                episode=episode, ended=ended, max_lives=self.max_lives, side_names=self.side_names)
        if self._drawer is None or self._drawer.trajectory.depth != trajectory.depth:
            self._drawer = FrameDrawer(trajectory)  # draws the court, which only the depth changes
        else:
            self._drawer.trajectory = trajectory
        return np.asarray(self._drawer.draw(len(trajectory) - 1))


class Window:
    """A matplotlib window showing one picture after another, at the game's 30 frames per second.

    ``no_window_hint`` ends the error raised where matplotlib can only draw into files.
    """

    def __init__(self, no_window_hint: str) -> None:
        import matplotlib.pyplot as plt

        backend = plt.get_backend().lower()
        if backend in _NON_INTERACTIVE or "inline" in backend:
            raise RuntimeError(f"render_mode='human' needs an interactive matplotlib backend, got {backend!r} "
                               f"(is tkinter or Qt installed?); {no_window_hint}")
        self._plt = plt
        self.figure, self.axes = plt.subplots(num="Slimebot Volleyball")
        self.axes.set_axis_off()
        self.figure.subplots_adjust(0, 0, 1, 1)
        self._image: Any = None  # matplotlib's AxesImage, once shown

    def show(self, picture: np.ndarray) -> None:
        if self._image is None:
            self._image = self.axes.imshow(picture)
            self._plt.show(block=False)
        else:
            self._image.set_data(picture)
        self._plt.pause(1.0 / FPS)  # draws the window and holds the frame for its time

    def close(self) -> None:
        self._plt.close(self.figure)
