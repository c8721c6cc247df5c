"""``slimebot replay RUN_DIR_OR_MODEL --out FILE``: watch trained agents play.

Writes a video (MP4 with the ffmpeg that ships in imageio-ffmpeg, else GIF) with a top and
a side view of the court, and the same episodes as a 3D scene (``.mcap``, Foxglove's
``SceneUpdate``) beside it.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from slimebot.agents.opponents import OPPONENTS
from slimebot.runlog.errors import UserInputError
from slimebot.runlog.game import MAX_DEPTH


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("model", type=Path, metavar="RUN_DIR_OR_MODEL",
                        help="a job folder (its final models), a folder of models (final/, champions/gen-NNNN/) "
                             "or one model .zip; it plays the right side")
    parser.add_argument("--out", required=True, type=Path, metavar="FILE", help="the video: FILE.mp4 (FILE.gif without ffmpeg) or FILE.gif")
    parser.add_argument("--opponent", default=None, metavar="|".join([*OPPONENTS, "MODEL"]),
                        help="the left side: the job's newest champion, random buttons, or models given as above "
                             "(default: the champion if the job has one, else random)")
    parser.add_argument("--depth", type=float, default=None, metavar="D",
                        help="the court's depth in [0, 24] (default: where the job ended; 0 for a model outside a job)")
    parser.add_argument("--episodes", type=int, default=1, metavar="N", help="episodes to play (default: 1)")
    parser.add_argument("--max-steps", type=int, default=None, metavar="S",
                        help="stop after S steps, even within an episode (default: play the episodes out)")
    parser.add_argument("--seed", type=int, default=0, help="the serves, the random side's buttons and the policies' samples (default: 0)")
    parser.add_argument("--deterministic", action="store_true", help="the policies' most likely actions, not samples")
    scene = parser.add_mutually_exclusive_group()
    scene.add_argument("--scene", type=Path, default=None, metavar="FILE.mcap",
                       help="the 3D scene for Foxglove Studio (default: the video's name with .mcap)")
    scene.add_argument("--no-scene", action="store_true", help="write the video only")


def main(args: argparse.Namespace) -> int:
    if args.episodes < 1:
        raise UserInputError(f"--episodes must be at least 1, got {args.episodes}")
    if args.max_steps is not None and args.max_steps < 1:
        raise UserInputError(f"--max-steps must be at least 1, got {args.max_steps}")
    if args.depth is not None and not 0.0 <= args.depth <= MAX_DEPTH:
        raise UserInputError(f"--depth must be in [0, {MAX_DEPTH:g}], got {args.depth:g}")
    import torch  # here, not at the top: ``slimebot replay --help`` needs none of these

    from slimebot.agents.replay import replay
    from slimebot.envs.drawing import count_frames

    torch.set_num_threads(1)  # one game: a tiny forward pass per step, where threads only cost
    result = replay(args.model, args.out, opponent=args.opponent, depth=args.depth, episodes=args.episodes,
                    max_steps=args.max_steps, seed=args.seed, deterministic=args.deterministic,
                    scene=args.scene, with_scene=not args.no_scene)
    tr = result.trajectory
    for note in result.notes:
        print(note)
    print(f"{tr.side_names[0]} (right) vs {tr.side_names[1]} (left), {tr.mode}, depth {tr.depth:g}: "
          f"{tr.metadata['steps']} steps, {tr.metadata['episodes_finished']} episode(s) finished")
    if result.video is not None:
        print(f"video {result.video} ({count_frames(result.video)} frames)")
    if result.scene is not None:
        print(f"scene {result.scene} (open it in Foxglove Studio, 3D panel)")
    return 0
