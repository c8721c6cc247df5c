"""Replays: watch trained agents play, as a video (top and side views) and a 3D MCAP scene.

:func:`replay` is what ``slimebot replay`` runs: find the models (:mod:`.models`), play
the episodes (:mod:`.play`), draw the video (:mod:`slimebot.envs.drawing`) and record the scene
(:mod:`.scene`). Every input is checked before the first step is played.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from slimebot.agents.config import JobConfig
from slimebot.agents.opponents import OPPONENTS
from slimebot.agents.replay.models import Side, champion_side, final_depth, job_folder, load_side
from slimebot.agents.replay.play import play
from slimebot.agents.replay.scene import write_scene
from slimebot.envs.drawing import Trajectory, video_path, write_video
from slimebot.runlog.errors import UserInputError


@dataclass
class ReplayResult:
    trajectory: Trajectory
    video: Path | None
    scene: Path | None
    notes: list[str] = field(default_factory=list)  # what was chosen for the user where they did not say


def resolve_opponent(spec: str | None, job: Path | None, notes: list[str]) -> Side:
    """``champion`` (the job's newest), ``random``, a model path, or None: champion if the job has one."""
    if spec == "random":
        return Side.random()
    if spec == "champion" or spec is None:
        if job is None:
            if spec == "champion":
                raise UserInputError("--opponent champion needs a job folder (with champions/); "
                                     "this model is not inside one: use --opponent random or --opponent MODEL")
            notes.append("opponent: random buttons (the model is not inside a job folder)")
            return Side.random()
        try:
            return champion_side(job)
        except FileNotFoundError:
            if spec == "champion":
                raise
            notes.append(f"opponent: random buttons (job {job.name} has no champion yet)")
            return Side.random()
    return load_side(Path(spec))


def replay(model: Path | str, out: Path | str | None, opponent: str | None = None, depth: float | None = None,
           episodes: int = 1, max_steps: int | None = None, seed: int = 0, deterministic: bool = False,
           scene: Path | str | None = None, with_scene: bool = True) -> ReplayResult:
    """Play ``episodes`` episodes of the model(s) at ``model`` and write the video and the scene.

    Args:
        model: a job folder, a folder of models, or a model ``.zip`` (:mod:`.models`).
        out: the video (``.mp4``, or ``.gif``; an ``.mp4`` becomes a ``.gif`` without
            ffmpeg); None for no video.
        opponent: see :func:`resolve_opponent`.
        depth: the court's depth; default: the depth the job ended at (0 outside a job).
        max_steps: stop after this many steps even if episodes are left.
        scene: the ``.mcap`` scene; default: beside the video with the suffix ``.mcap``.
        with_scene: False: no scene.
    """
    video = video_path(out) if out is not None else None  # a bad suffix fails before any work
    scene_path = None
    if with_scene:
        scene_path = Path(scene) if scene is not None else (Path(out).with_suffix(".mcap") if out is not None else None)
    if scene_path is not None and scene_path.suffix.lower() != ".mcap":
        raise UserInputError(f"scene file {scene_path}: the suffix must be .mcap")
    if video is None and scene_path is None:
        raise UserInputError("nothing to write: give a video file, a scene file, or both")
    notes: list[str] = []
    model = Path(model)
    right = load_side(model)
    mode = right.mode
    if mode is None:  # a model file always knows its mode; random buttons are only an opponent
        raise UserInputError(f"{model}: not a model (random buttons play only as the opponent)")
    job = job_folder(model)
    config = JobConfig.of_job(job) if job is not None else None
    left = resolve_opponent(opponent, job, notes)
    if left.mode is not None and left.mode != mode:
        raise UserInputError(f"the opponent ({left.name}) is a {left.mode} model but {model} is {right.mode}: "
                             f"both sides must play the same mode (1v1 models see 18 numbers, 2v2 models 30)")
    if depth is None:
        if config is not None and job is not None:
            depth = final_depth(job, config)
            notes.append(f"depth: {depth:g}, where job {job.name} ended")
        else:
            depth = 0.0
            notes.append("depth: 0 (the model is not inside a job folder; choose one with --depth)")
    training = config.env.training if config is not None else True
    trajectory = play(right, left, mode, float(depth), episodes=episodes, max_steps=max_steps, seed=seed,
                      deterministic=deterministic, training=training)
    written_video = write_video(trajectory, video) if video is not None else None
    written_scene = write_scene(trajectory, scene_path) if scene_path is not None else None
    return ReplayResult(trajectory, written_video, written_scene, notes)


__all__ = ["OPPONENTS", "ReplayResult", "Side", "play", "replay", "resolve_opponent", "write_scene"]
