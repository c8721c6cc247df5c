"""A replay as a 3D scene: an MCAP file of ``foxglove.SceneUpdate`` messages for Foxglove Studio.

Two topics, protobuf-encoded with their schemas (``foxglove-schemas-protobuf``) in the
file, so any MCAP reader can decode them:

- ``/court``: the court, once at the start: the floor between the depth walls (and, faint,
  the floor up to the maximum depth 24), the net with its round stub, the depth walls and
  the end walls.
- ``/scene``: per frame, the players (spheres half sunk in the floor: the game's
  half-spheres), the ball, and a text above the net with the episode, step, score and lives.

Coordinates: Foxglove's z is up, the game's y is; a game point (x, y, z) is drawn at
(x, -z, y), which keeps the axes right-handed. Messages are stamped at the game's own
clock (30 steps per second from time 0), so Foxglove plays them in real time.
"""

from __future__ import annotations

from pathlib import Path

from foxglove_schemas_protobuf.Color_pb2 import Color
from foxglove_schemas_protobuf.CubePrimitive_pb2 import CubePrimitive
from foxglove_schemas_protobuf.CylinderPrimitive_pb2 import CylinderPrimitive
from foxglove_schemas_protobuf.Pose_pb2 import Pose
from foxglove_schemas_protobuf.Quaternion_pb2 import Quaternion
from foxglove_schemas_protobuf.SceneEntity_pb2 import SceneEntity
from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate
from foxglove_schemas_protobuf.SpherePrimitive_pb2 import SpherePrimitive
from foxglove_schemas_protobuf.TextPrimitive_pb2 import TextPrimitive
from foxglove_schemas_protobuf.Vector3_pb2 import Vector3
from google.protobuf.timestamp_pb2 import Timestamp
from mcap_protobuf.writer import Writer

from slimebot.envs.core import BALL_RADIUS, COURT_HALF_LENGTH, DT, NET_HALF_WIDTH, NET_HEIGHT, PLAYER_RADIUS, STUB_RADIUS
from slimebot.envs.drawing import BALL, FLOOR, NET, OUTSIDE_DEPTH, SEAT_COLOURS, WALL, Trajectory
from slimebot.runlog.errors import UserInputError
from slimebot.runlog.game import MAX_DEPTH

FRAME_ID = "court"
COURT_TOPIC = "/court"
SCENE_TOPIC = "/scene"
WALL_HEIGHT = 6.0  # the depth walls reach the ceiling (48); drawn this high so they do not hide the play
THIN = 0.05  # the thickness of a wall or floor of zero size (depth 0)
_UPRIGHT = Quaternion(x=0.0, y=0.0, z=0.0, w=1.0)
_ALONG_DEPTH = Quaternion(x=0.7071067811865476, y=0.0, z=0.0, w=0.7071067811865476)  # a cylinder lying along the depth


def _point(x: float, y: float, z: float) -> Vector3:
    """A game point (x, y up, z depth) in Foxglove's frame (z up)."""
    return Vector3(x=float(x), y=float(-z), z=float(y))


def _colour(rgb: tuple[int, int, int], alpha: float = 1.0) -> Color:
    return Color(r=rgb[0] / 255, g=rgb[1] / 255, b=rgb[2] / 255, a=alpha)


def _cube(centre: tuple[float, float, float], size: tuple[float, float, float], rgb, alpha: float = 1.0) -> CubePrimitive:
    """A box given in game axes: centre (x, y, z) and size (along x, y, z)."""
    sx, sy, sz = size
    return CubePrimitive(pose=Pose(position=_point(*centre), orientation=_UPRIGHT),
                         size=Vector3(x=sx, y=sz, z=sy), color=_colour(rgb, alpha))


def _timestamp(frame: int) -> tuple[int, Timestamp]:
    ns = round(frame * DT * 1e9)
    return ns, Timestamp(seconds=ns // 1_000_000_000, nanos=ns % 1_000_000_000)


def court_entity(depth: float, stamp: Timestamp) -> SceneEntity:
    """The court at ``depth``: floor, net and stub, depth walls, end walls."""
    length = 2 * COURT_HALF_LENGTH
    d = max(depth, THIN)
    cubes = [
        _cube((0.0, -0.06, 0.0), (length, 0.02, MAX_DEPTH), OUTSIDE_DEPTH, 0.5),  # up to the maximum depth
        _cube((0.0, -0.05, 0.0), (length, 0.1, d), FLOOR),  # the playable floor
        _cube((0.0, NET_HEIGHT / 2, 0.0), (2 * NET_HALF_WIDTH, NET_HEIGHT, d), NET),
    ]
    for x in (-COURT_HALF_LENGTH, COURT_HALF_LENGTH):  # the end walls
        cubes.append(_cube((x, WALL_HEIGHT / 2, 0.0), (THIN, WALL_HEIGHT, d), WALL, 0.25))
    if depth > 2 * BALL_RADIUS:  # the depth walls exist only then (envs/core.py)
        for z in (-depth / 2, depth / 2):
            cubes.append(_cube((0.0, WALL_HEIGHT / 2, z), (length, WALL_HEIGHT, THIN), WALL, 0.25))
    stub = CylinderPrimitive(pose=Pose(position=_point(0.0, NET_HEIGHT, 0.0), orientation=_ALONG_DEPTH),
                             size=Vector3(x=2 * STUB_RADIUS, y=2 * STUB_RADIUS, z=d), bottom_scale=1.0, top_scale=1.0,
                             color=_colour(NET))
    return SceneEntity(timestamp=stamp, frame_id=FRAME_ID, id="court", cubes=cubes, cylinders=[stub])


def frame_entities(trajectory: Trajectory, frame: int, stamp: Timestamp) -> list[SceneEntity]:
    """The moving parts of one frame: players, ball, and the score text."""
    colours = SEAT_COLOURS[trajectory.mode]
    players = [
        SpherePrimitive(pose=Pose(position=_point(*trajectory.pos[frame, seat]), orientation=_UPRIGHT),
                        size=Vector3(x=2 * PLAYER_RADIUS, y=2 * PLAYER_RADIUS, z=2 * PLAYER_RADIUS),
                        color=_colour(colours[seat]))
        for seat in range(trajectory.n_players)
    ]
    ball = SpherePrimitive(pose=Pose(position=_point(*trajectory.ball[frame]), orientation=_UPRIGHT),
                           size=Vector3(x=2 * BALL_RADIUS, y=2 * BALL_RADIUS, z=2 * BALL_RADIUS), color=_colour(BALL))
    right_score, left_score = trajectory.score(frame)
    right_lives, left_lives = (int(v) for v in trajectory.lives[frame])
    right_name, left_name = trajectory.side_names
    text = (f"episode {int(trajectory.episode[frame]) + 1}  step {int(trajectory.step[frame])}  depth {trajectory.depth:g}\n"
            f"left ({left_name}) {left_score} : {right_score} right ({right_name})\n"
            f"lives {left_lives} : {right_lives}")
    label = TextPrimitive(pose=Pose(position=_point(0.0, 12.0, 0.0), orientation=_UPRIGHT), billboard=True,
                          font_size=14.0, scale_invariant=True, color=_colour((20, 20, 20)), text=text)
    return [
        SceneEntity(timestamp=stamp, frame_id=FRAME_ID, id="players", spheres=players),
        SceneEntity(timestamp=stamp, frame_id=FRAME_ID, id="ball", spheres=[ball]),
        SceneEntity(timestamp=stamp, frame_id=FRAME_ID, id="score", texts=[label]),
    ]


def write_scene(trajectory: Trajectory, out: Path | str) -> Path:
    """Write the replay's 3D scene to ``out`` (an ``.mcap`` file); returns the path."""
    out = Path(out)
    if out.suffix.lower() != ".mcap":
        raise UserInputError(f"scene file {out}: the suffix must be .mcap, got {out.suffix!r}")
    if len(trajectory) == 0:
        raise ValueError("the trajectory has no frames to record")
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(f".{out.name}.tmp")  # a half-written scene never has the final name
    try:
        with open(tmp, "wb") as f:
            writer = Writer(f)
            writer.add_metadata("replay", dict(trajectory.metadata))
            ns, stamp = _timestamp(0)
            writer.write_message(COURT_TOPIC, SceneUpdate(entities=[court_entity(trajectory.depth, stamp)]),
                                 log_time=ns, publish_time=ns)
            for frame in range(len(trajectory)):
                ns, stamp = _timestamp(frame)
                writer.write_message(SCENE_TOPIC, SceneUpdate(entities=frame_entities(trajectory, frame, stamp)),
                                     log_time=ns, publish_time=ns, sequence=frame)
            writer.finish()
        tmp.replace(out)
    finally:
        tmp.unlink(missing_ok=True)
    return out
