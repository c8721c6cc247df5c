"""Playing the episodes of a replay: one game, two sides, every state recorded.

The right side (seat 0, and 1 in 2v2) is the model being watched, the left side its
opponent, as in training. Frames are the states *between* steps: each episode starts
with the state after its reset (step 0) and ends with the state its last step left
(step L), so an episode of L steps gives L + 1 frames, and a replay of S steps over E
episodes gives S + E frames.

The core resets an ended game inside ``step``, so the last state of an episode is read
back from the episode's final observation (seat 0 sees every body, unmirrored for its own
team and the ball, with the opponents' x mirrored) and its lives from ``EpisodeStats``.
"""

from __future__ import annotations

import numpy as np
import torch

from slimebot.agents.replay.models import Side
from slimebot.envs.core import GameConfig, SlimeVolleyCore, bodies_from_observation
from slimebot.envs.curriculum import DepthCurriculum
from slimebot.envs.drawing import Trajectory
from slimebot.runlog.game import MAX_DEPTH


def play(right: Side, left: Side, mode: str, depth: float, episodes: int = 1, max_steps: int | None = None,
         seed: int = 0, deterministic: bool = False, training: bool = True) -> Trajectory:
    """Play ``episodes`` episodes (or stop after ``max_steps`` steps) and record every state.

    Args:
        right, left: the sides; a side with a mode must match ``mode``.
        depth: the court's depth, fixed for the whole replay.
        seed: the game's serves, the random side's buttons and the policies' samples.
        deterministic: the policies' most likely actions instead of samples.
        training: serve towards the right side only, as in training.
    """
    for side in (right, left):
        if side.mode is not None and side.mode != mode:
            raise ValueError(f"{side.name} plays {side.mode} but this replay is {mode}")
    if not 0.0 <= depth <= MAX_DEPTH:
        raise ValueError(f"depth must be in [0, {MAX_DEPTH:g}], got {depth!r}")
    if episodes < 1:
        raise ValueError(f"episodes must be >= 1, got {episodes!r}")
    if max_steps is not None and max_steps < 1:
        raise ValueError(f"max_steps must be >= 1, got {max_steps!r}")

    with torch.random.fork_rng(devices=[]):  # the policies sample from torch's global generator
        torch.manual_seed(seed)
        return _play(right, left, mode, float(depth), episodes, max_steps, seed, deterministic, training)


def _play(right: Side, left: Side, mode: str, depth: float, episodes: int, max_steps: int | None, seed: int,
          deterministic: bool, training: bool) -> Trajectory:
    config = GameConfig(mode=mode, training=training, reward="common")
    core = SlimeVolleyCore(1, config, DepthCurriculum(init_depth=depth, stuck=True), seed=seed)
    rng = np.random.default_rng(seed)
    seats = core.n_players // 2  # per side
    pos, ball, lives, step, episode, ended_at = [], [], [], [], [], []

    def record(p: np.ndarray, b: np.ndarray, l: np.ndarray, t: int, e: int, last: bool = False) -> None:
        pos.append(np.array(p, dtype=np.float32))
        ball.append(np.array(b, dtype=np.float32))
        lives.append(np.array(l, dtype=np.int16))
        step.append(t)
        episode.append(e)
        ended_at.append(last)

    obs = core.reset()
    record(core.pos[0], core.ball_pos[0], core.lives[0], 0, 0)
    buttons = np.zeros((1, core.n_players, 5), dtype=np.int8)
    steps, finished = 0, 0
    while finished < episodes and (max_steps is None or steps < max_steps):
        buttons[:, :seats] = right.buttons(obs[:, :seats], rng, deterministic)
        buttons[:, seats:] = left.buttons(obs[:, seats:], rng, deterministic)
        obs, _, done, ended = core.step(buttons)
        steps += 1
        if not done[0]:
            record(core.pos[0], core.ball_pos[0], core.lives[0], int(core.t[0]), finished)
            continue
        players, ball_at_end = bodies_from_observation(ended.final_obs[0, 0], mode)
        record(players, ball_at_end, ended.lives[0], int(ended.length[0]), finished, last=True)
        finished += 1
        if finished < episodes and (max_steps is None or steps < max_steps):
            record(core.pos[0], core.ball_pos[0], core.lives[0], 0, finished)

    return Trajectory(
        mode=mode, depth=float(depth), pos=np.array(pos), ball=np.array(ball), lives=np.array(lives),
        step=np.array(step, dtype=np.int64), episode=np.array(episode, dtype=np.int64),
        ended=np.array(ended_at, dtype=bool), max_lives=config.lives,
        side_names=(right.name, left.name),
        metadata={"mode": mode, "depth": f"{depth:g}", "seed": str(seed), "right": right.name, "left": left.name,
                  "deterministic": str(deterministic).lower(), "steps": str(steps), "episodes_finished": str(finished)},
    )
