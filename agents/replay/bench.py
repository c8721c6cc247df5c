"""``slimebot bench replay [--json]``: how fast a replay plays, draws and writes.

Both sides are played by PPO policies of the trainer's default shape (SB3's MlpPolicy,
freshly initialised: speed does not depend on the weights), one torch thread. Each row
times one stage over the same ``--steps`` steps, 1v1 and 2v2:

- play: the game and two policy forward passes per step (four seats in 2v2);
- draw: the top and side views of every frame (PIL);
- mp4 / gif: drawing and writing the video file (ffmpeg from imageio-ffmpeg; GIF by PIL);
- scene: writing the MCAP scene (protobuf ``foxglove.SceneUpdate``).

``--json`` prints ``{"1v1": {"play": frames/s, ...}, "2v2": {...}, "steps": ...}``.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

import torch
from stable_baselines3.common.policies import ActorCriticPolicy

from slimebot.agents.replay.models import Side
from slimebot.agents.replay.play import play
from slimebot.agents.replay.scene import write_scene
from slimebot.envs.adapter_common import action_space, observation_space
from slimebot.envs.core import GameConfig
from slimebot.envs.drawing import FrameDrawer, Trajectory, ffmpeg_executable, write_video
from slimebot.runlog.errors import UserInputError
from slimebot.runlog.game import MODES


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--json", action="store_true", help="print one JSON object instead of a table")
    parser.add_argument("--steps", type=int, default=600, help="steps per replay (default 600: 20 s of play)")


def policy_side(mode: str, name: str) -> Side:
    policy = ActorCriticPolicy(observation_space(GameConfig(mode=mode).obs_dim), action_space("multibinary"),
                               lr_schedule=lambda _: 3e-4)
    policy.set_training_mode(False)
    return Side(name=name, policies=[policy], mode=mode, action_space="multibinary")


def _rate(frames: int, stage) -> float:
    start = time.perf_counter()
    stage()
    return frames / (time.perf_counter() - start)


def measure(mode: str, steps: int, folder: Path) -> dict[str, float]:
    """Frames per second of each stage of one replay of ``steps`` steps."""
    right, left = policy_side(mode, "right"), policy_side(mode, "left")
    holder: dict[str, Trajectory] = {}
    rates = {"play": _rate(steps, lambda: holder.update(tr=play(right, left, mode, 12.0, max_steps=steps, seed=1)))}
    tr = holder["tr"]
    drawer = FrameDrawer(tr)
    rates["draw"] = _rate(len(tr), lambda: [drawer.draw(k) for k in range(len(tr))])
    if ffmpeg_executable() is not None:
        rates["mp4"] = _rate(len(tr), lambda: write_video(tr, folder / f"{mode}.mp4"))
    rates["gif"] = _rate(len(tr), lambda: write_video(tr, folder / f"{mode}.gif"))
    rates["scene"] = _rate(len(tr), lambda: write_scene(tr, folder / f"{mode}.mcap"))
    return {stage: round(rate, 1) for stage, rate in rates.items()}


def main(args: argparse.Namespace) -> int:
    if args.steps < 1:
        raise UserInputError(f"--steps must be >= 1, got {args.steps}")
    torch.set_num_threads(1)
    with tempfile.TemporaryDirectory() as folder:
        result = {mode: measure(mode, args.steps, Path(folder)) for mode in MODES}
    result["steps"] = args.steps
    if args.json:
        print(json.dumps(result))
        return 0
    stages = list(result["1v1"])
    print(f"slimebot bench replay: frames per second of each stage, {args.steps} steps, one torch thread")
    print(f"{'stage':>6} {'1v1':>10} {'2v2':>10}")
    for stage in stages:
        print(f"{stage:>6} {result['1v1'][stage]:>10,.0f} {result['2v2'][stage]:>10,.0f}")
    return 0
