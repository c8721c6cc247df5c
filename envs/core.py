"""The Slimebot Volleyball game, N games at once, in numpy.

The physics is the hand-written one of slimevolleygym lifted to 3D, as the thesis's
Slimebot Volleyball does (``docs/environment.md``): x is the court's length (net at
x = 0), y is up, z is the depth, which the curriculum grows from 0 to 24. Every array
holds all games; a step has no Python loop over games. The only loops are over the 2 or 4
players, because the ball bounces off them one after the other, and even those touch only
the games where a collision happens.

Seats: 1v1: seat 0 is the right player (the learner, ``dir`` = +1), seat 1 the left one.
2v2: seats 0, 1 are the right team (teammate-1 in front at |x| = 9, teammate-2 behind at
|x| = 15), seats 2, 3 the left team in the same order.

Deliberate deviations from the reference, all minor:
- The ball is pushed out of a player (or the net stub) by the closed-form number of
  NUDGE steps that the reference's ``while colliding: move by NUDGE`` loop takes, in one
  move; teammates likewise. Results agree up to floating-point rounding.
- A ball exactly at a player's centre (distance 0, where the reference divides by zero)
  is pushed straight up.
- After teammates are pushed apart they are clamped to their half and depth again, so a
  player is never observed outside its area (the reference clamps on the next step).
- The reference leaves the observation of a step that scores a point as it was the step
  before; here observations are always the current state.
- The depth walls exist only when D > 1 (at D <= 1 the walls at +-(D/2 - 0.5) would
  cross): there the ball's z is pinned at 0, as the spec says for D < 0.5.
- Ball contacts are counted once per contact: a step with a collision that follows a
  step without one.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from slimebot.envs.actions import BACKWARD, FORWARD, JUMP, LEFT, N_BUTTONS, RIGHT
from slimebot.envs.curriculum import DepthCurriculum
from slimebot.envs.rng import stream_keys, uniforms
from slimebot.runlog.game import MAX_DEPTH, MAX_EPISODE_STEPS, MODES, OBS_DIM, PLAYERS

# --- Constants of the game (docs/environment.md) ---------------------------------------
COURT_HALF_LENGTH = 24.0  # x in [-24, 24]
COURT_HEIGHT = 48.0
DT = 1.0 / 30.0
GRAVITY = -9.8 * 2 * 1.5  # -29.4
NUDGE = 0.1
FRICTION = 1.0
NET_HALF_WIDTH = 0.5
NET_HEIGHT = 2.0
STUB_RADIUS = 0.5
PLAYER_RADIUS = 1.5
PLAYER_SPEED_X = 17.5
PLAYER_SPEED_Z = 17.5
PLAYER_JUMP_SPEED = 13.5
BALL_RADIUS = 0.5
BALL_MAX_SPEED = 22.5
SERVE_POSITION = (0.0, 10.5, 0.0)
SERVE_DELAY_FRAMES = 30
TEAMMATE_NUDGE = 0.04
OBS_SCALE = 10.0
REWARDS = ("common", "shaped")
REGION_AXES = ("x", "z")
#: Who owns z = 0 when the regions split along z (docs/environment.md): on a court with no
#: depth everyone stands there. "shared": both teammates (no one is out of region on the
#: line; a ball landing on it charges both); "thesis": teammate-2 ("z >= 0", section 8.2.2),
#: players and ball alike; "reference": a player there stands on teammate-2's side and a ball
#: there is charged to teammate-1 (team_volleybot.py's checkSide and its ``ball.z <= 0``).
REGION_LINES = ("shared", "thesis", "reference")

# Start positions per seat: (x, y, z); x is mirrored by the seat's side.
_START_X = {"1v1": (12.0, 12.0), "2v2": (9.0, 15.0, 9.0, 15.0)}
_START_Y = 1.5
_SERVE_BLOCK = 32

# Buttons -> desired (vx, vy, vz) of a right-side player (dir = +1); opposite buttons cancel.
_BUTTON_TO_VELOCITY = np.zeros((N_BUTTONS, 3))
_BUTTON_TO_VELOCITY[FORWARD, 0] = -PLAYER_SPEED_X
_BUTTON_TO_VELOCITY[BACKWARD, 0] = PLAYER_SPEED_X
_BUTTON_TO_VELOCITY[JUMP, 1] = PLAYER_JUMP_SPEED
_BUTTON_TO_VELOCITY[RIGHT, 2] = PLAYER_SPEED_Z
_BUTTON_TO_VELOCITY[LEFT, 2] = -PLAYER_SPEED_Z

#: The split between the teammates' regions along x (2D shaping): halfway between the
#: front (9) and back (15) start positions, a quarter of the court.
REGION_SPLIT_X = 12.0

#: The range a job config accepts for every shaping constant, as each field's metadata: the
#: range keywords of agents.config's ``setting``, in a plain dict (envs do not import agents).
SHAPING_RANGE: dict[str, float] = {"low": -100.0, "high": 100.0}


@dataclass(frozen=True)
class ShapingConfig:
    """Reward shaping of 2v2 (thesis section 8.2); every constant a setting.

    Defaults are the thesis's 2D run (0.001 bonus, 0.01 penalty); its 3D run used
    ``own_region_bonus=0.01, teammate_region_penalty=0.001``. Each field's ``metadata``
    declares the range a job config accepts (:data:`SHAPING_RANGE`; agents.config checks it).
    """

    own_region_bonus: float = field(default=0.001, metadata=SHAPING_RANGE)
    teammate_region_penalty: float = field(default=0.01, metadata=SHAPING_RANGE)
    collision_penalty: float = field(default=0.05, metadata=SHAPING_RANGE)
    #: what the teammate responsible for the region where the ball landed loses
    landing_penalty: float = field(default=2.0, metadata=SHAPING_RANGE)
    #: what the other teammate loses when the ball lands in its partner's region
    other_landing_penalty: float = field(default=0.0, metadata=SHAPING_RANGE)
    #: what both teammates win when the opponents lose a life
    point_reward: float = field(default=1.0, metadata=SHAPING_RANGE)


@dataclass(frozen=True)
class GameConfig:
    """The rules of one set of games.

    Args:
        mode: "1v1" or "2v2".
        training: serve towards the learner's (right) side only, as the reference trainer
            does in every thesis run; off: either side.
        reward: "common" (every seat gets its team's +-1) or "shaped" (2v2 only).
        regions: the axis that splits a team's half between teammates for shaping and
            region counting: "x" (front/back, the 2D runs) or "z" (the 3D runs).
        region_line: who owns z = 0 when regions split along z (:data:`REGION_LINES`).
        max_steps: the episode's time limit.
        lives: lives per side.
    """

    mode: str = "1v1"
    training: bool = True
    reward: str = "common"
    regions: str = "x"
    region_line: str = "shared"
    shaping: ShapingConfig = field(default_factory=ShapingConfig)
    max_steps: int = MAX_EPISODE_STEPS
    lives: int = 5

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise ValueError(f"mode must be one of {MODES}, got {self.mode!r}")
        if self.reward not in REWARDS:
            raise ValueError(f"reward must be one of {REWARDS}, got {self.reward!r}")
        if self.reward == "shaped" and self.mode != "2v2":
            raise ValueError("reward 'shaped' needs mode '2v2' (shaping splits a team's half between teammates)")
        if self.regions not in REGION_AXES:
            raise ValueError(f"regions must be one of {REGION_AXES}, got {self.regions!r}")
        if self.region_line not in REGION_LINES:
            raise ValueError(f"region_line must be one of {REGION_LINES}, got {self.region_line!r}")
        if self.max_steps < 1:
            raise ValueError(f"max_steps must be >= 1, got {self.max_steps!r}")
        if self.lives < 1:
            raise ValueError(f"lives must be >= 1, got {self.lives!r}")

    @property
    def n_players(self) -> int:
        return PLAYERS[self.mode]

    @property
    def obs_dim(self) -> int:
        return OBS_DIM[self.mode]


@dataclass
class EpisodeStats:
    """What the games that ended in one step did over their episodes (k games, P seats)."""

    index: np.ndarray  # [k] which games
    length: np.ndarray  # [k] steps
    reward: np.ndarray  # [k, P] summed training reward (common or shaped)
    score: np.ndarray  # [k, P] summed unshaped reward: lives taken minus lives lost
    contacts: np.ndarray  # [k, P] ball contacts
    region_steps: np.ndarray  # [k, P] steps in the teammate's region (2v2; 0 in 1v1)
    depth: float
    final_obs: np.ndarray  # [k, P, obs_dim]
    #: [k, 2] lives left at the end (right side, left side): a side at 0 ended the episode
    #: (terminated); both above 0 means the time limit did (truncated)
    lives: np.ndarray

    def __len__(self) -> int:
        return len(self.index)

    @classmethod
    def empty(cls, n_players: int, obs_dim: int, depth: float) -> "EpisodeStats":
        p = n_players
        return cls(np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros((0, p)), np.zeros((0, p)),
                   np.zeros((0, p), np.int64), np.zeros((0, p), np.int64), depth, np.zeros((0, p, obs_dim), np.float32),
                   np.zeros((0, 2), np.int64))


# The state arrays of a core, by name: what get_state/set_state carry.
_STATE_ARRAYS = (
    "pos", "vel", "ball_pos", "ball_vel", "ball_prev_x", "delay", "lives", "t",
    "ep_reward", "ep_score", "ep_contacts", "ep_region", "touching", "points", "serves", "keys",
)


class SlimeVolleyCore:
    """N games of Slimebot Volleyball stepped together.

    Args:
        n_games: how many games to step at once.
        config: the rules (:class:`GameConfig`).
        curriculum: the depth, shared by every game of this core.
        seed: game ``i`` gets seed ``seed + i``; the same seed gives the same trajectories.
    """

    def __init__(
        self,
        n_games: int,
        config: GameConfig | None = None,
        curriculum: DepthCurriculum | None = None,
        seed: int = 0,
    ):
        if int(n_games) < 1:
            raise ValueError(f"n_games must be >= 1, got {n_games!r}")
        self.n_games = int(n_games)
        self.config = config or GameConfig()
        self.curriculum = curriculum or DepthCurriculum()
        self.n_players = self.config.n_players
        self.obs_dim = self.config.obs_dim
        n, p = self.n_games, self.n_players
        # dir per seat: +1 for the right team, -1 for the left team
        self.dir = np.repeat([1.0, -1.0], p // 2)
        self.team = np.repeat([0, 1], p // 2)  # 0 = right, 1 = left
        start_x = np.array(_START_X[self.config.mode]) * self.dir
        self._start_pos = np.stack([start_x, np.full(p, _START_Y), np.zeros(p)], axis=1)
        # Contiguous arrays: numpy runs elementwise work on them several times faster than
        # on strided views, which matters at a few microseconds per operation.
        self.pos = np.zeros((n, p, 3))
        self.vel = np.zeros((n, p, 3))
        self.ball_pos = np.zeros((n, 3))
        self.ball_vel = np.zeros((n, 3))
        self._bodies = np.zeros((n, p + 1, 6))  # scratch: every body's (pos, vel), for observations
        self.ball_prev_x = np.zeros(n)
        self.delay = np.zeros(n, dtype=np.int64)
        self.lives = np.zeros((n, 2), dtype=np.int64)
        self.t = np.zeros(n, dtype=np.int64)
        self.ep_reward = np.zeros((n, p))
        self.ep_score = np.zeros((n, p))
        self.ep_contacts = np.zeros((n, p), dtype=np.int64)
        self.ep_region = np.zeros((n, p), dtype=np.int64)
        self.touching = np.zeros((n, p), dtype=bool)
        self.points = np.zeros(n, dtype=np.int64)  # points played this episode (2v2 serve side)
        self.serves = np.zeros(n, dtype=np.uint64)  # the random stream's counter
        self.keys = stream_keys(np.arange(n) + int(seed))
        self._serve_cache = np.zeros((n, _SERVE_BLOCK, 3))  # derived from keys and serves
        self._cache_block = np.full(n, -1, dtype=np.int64)
        self._all = np.arange(n)
        self._build_views()
        self._box_depth = None  # the depth _box was computed for
        self._reset_games(self._all)

    # --- public API -----------------------------------------------------------------
    @property
    def depth(self) -> float:
        return self.curriculum.depth

    def seed(self, seed: int) -> None:
        """Restart every game's random stream: game ``i`` gets seed ``seed + i``."""
        self.keys = stream_keys(np.arange(self.n_games) + int(seed))
        self.serves[:] = 0
        self._cache_block[:] = -1

    def reset(self, seed: int | None = None) -> np.ndarray:
        """Start a new episode in every game; returns observations [N, P, obs_dim]."""
        if seed is not None:
            self.seed(seed)
        self._reset_games(self._all)
        return self.observations()

    def step(self, buttons: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, EpisodeStats]:
        """Advance every game by one frame.

        Args:
            buttons: int array [N, P, 5] of 0/1 (forward, backward, jump, right, left).

        Returns:
            obs [N, P, obs_dim] (float32), reward [N, P] (float32), done [N] (bool), and the
            :class:`EpisodeStats` of the games that ended (they are already reset).
        """
        buttons = self._check_buttons(buttons)
        depth = self.depth
        self._move_players(buttons, depth)
        bumped = self._separate_teammates(depth) if self.n_players == 4 else None
        self._move_ball(depth)
        self._bounce_off_players()
        self._bounce_off_stub()
        landed = self._bounce_off_walls(depth)
        reward, score = self._rewards(landed, bumped)
        self._serve(np.flatnonzero(landed != 0), depth)

        self.t += 1
        self.ep_reward += reward
        self.ep_score += score
        done = (self.t >= self.config.max_steps) | (np.minimum(self.lives[:, 0], self.lives[:, 1]) <= 0)
        obs = self.observations()
        ended = self._finish(np.flatnonzero(done), obs)
        return obs, reward.astype(np.float32), done, ended

    def observations(self, games: np.ndarray | slice = slice(None)) -> np.ndarray:
        """Each seat's view [N, P, obs_dim]: x and vx mirrored by its side, divided by 10.

        1v1: self, ball, opponent (6 each). 2v2: self, teammate, ball, two opponents.
        Opponents' x and vx are multiplied by -dir, as the reference does.
        """
        bodies, p = self._bodies, self.n_players
        bodies[:, :p, :3], bodies[:, :p, 3:] = self.pos, self.vel
        bodies[:, p, :3], bodies[:, p, 3:] = self.ball_pos, self.ball_vel
        seen = np.take(bodies if isinstance(games, slice) else bodies[games], self._view_index, axis=1)
        view = np.multiply(seen, self._view_scale, dtype=np.float32)  # [n, P, bodies seen, 6]
        return view.reshape(view.shape[0], self.n_players, self.obs_dim)

    def _build_views(self) -> None:
        """Which body each seat sees in which order, and the mirror-and-scale of each number."""
        p, ball = self.n_players, self.n_players
        if p == 2:
            order = [[0, ball, 1], [1, ball, 0]]
        else:
            order = [[s, s ^ 1, ball, *((2, 3) if s < 2 else (0, 1))] for s in range(p)]
        self._view_index = np.array(order)
        mirrored = np.array([1.0, 0, 0, 1.0, 0, 0])  # x and vx
        scale = np.empty((p, len(order[0]), 6))
        for seat, bodies in enumerate(order):
            for k, body in enumerate(bodies):
                opponent = body < p and self.team[body] != self.team[seat]
                d = -self.dir[seat] if opponent else self.dir[seat]
                scale[seat, k] = (1.0 - mirrored + mirrored * d) / OBS_SCALE
        self._view_scale = scale

    # --- state for checkpoints ------------------------------------------------------
    def get_state(self) -> dict:
        """Everything needed to continue exactly: games mid-episode, random streams, counters."""
        state = {name: getattr(self, name).copy() for name in _STATE_ARRAYS}
        state["curriculum"] = self.curriculum.get_state()
        return state

    def set_state(self, state: dict) -> None:
        for name in _STATE_ARRAYS:
            value = np.asarray(state[name])
            current = getattr(self, name)
            if value.shape != current.shape:
                raise ValueError(f"state {name!r} has shape {value.shape}, this core needs {current.shape}")
            current[...] = value
        self.curriculum.set_state(state["curriculum"])
        self._cache_block[:] = -1

    # --- one step, in order ---------------------------------------------------------
    def _check_buttons(self, buttons: np.ndarray) -> np.ndarray:
        buttons = np.asarray(buttons)
        expected = (self.n_games, self.n_players, N_BUTTONS)
        if buttons.shape != expected:
            raise ValueError(f"buttons must have shape {expected} (games, seats, buttons), got {buttons.shape}")
        if buttons.dtype != bool and (buttons.max() > 1 or buttons.min() < 0 or
                                      (buttons.dtype.kind == "f" and (buttons % 1).any())):
            raise ValueError("buttons must be 0 or 1 (forward, backward, jump, right, left)")
        return buttons.astype(np.float64)

    def _player_box(self, depth: float) -> tuple[np.ndarray, np.ndarray]:
        """Per seat, the lowest and highest (x, y, z) its centre may take [P, 3]: on or above
        the floor, in its own half (0.5 + r <= x * dir <= 24 - r), within the depth
        (|z| <= D/2 - r, or D/2 when D < r; never negative)."""
        if depth != self._box_depth:
            z = max(depth / 2 - PLAYER_RADIUS if depth >= PLAYER_RADIUS else depth / 2, 0.0)
            inner, outer = NET_HALF_WIDTH + PLAYER_RADIUS, COURT_HALF_LENGTH - PLAYER_RADIUS
            right = ([inner, 0.0, -z], [outer, np.inf, z])
            left = ([-outer, 0.0, -z], [-inner, np.inf, z])
            per_seat = (np.array([right[k] if d > 0 else left[k] for d in self.dir]) for k in (0, 1))
            # full [N, P, 3] arrays: elementwise work without broadcasting runs faster
            self._box = tuple(np.broadcast_to(b, self.pos.shape).copy() for b in per_seat)
            self._box_depth = depth
        return self._box

    def _move_players(self, buttons: np.ndarray, depth: float) -> None:
        vel, pos = self.vel, self.pos
        # desired (vx, vy, vz) of every seat: forward (towards the net) is -x for the right
        # side, so vx = (backward - forward) * speed * dir; right is +z for both sides
        desired = np.dot(buttons.reshape(-1, N_BUTTONS), _BUTTON_TO_VELOCITY).reshape(vel.shape)
        desired[..., 0] *= self.dir
        on_floor = pos[..., 1] <= NUDGE * DT
        vel[..., 1] += GRAVITY * DT
        np.copyto(vel[..., 1], desired[..., 1], where=on_floor)  # a jump only from the floor
        vel[..., 0::2] = desired[..., 0::2]
        pos += vel * DT
        self._clamp_players(depth)

    def _clamp_players(self, depth: float) -> None:
        """Keep every player in its box; the speed along a clamped axis becomes 0."""
        low, high = self._player_box(depth)
        pos, vel = self.pos, self.vel
        vel *= (pos > low) & (pos < high)
        np.minimum(np.maximum(pos, low, out=pos), high, out=pos)

    def _separate_teammates(self, depth: float) -> np.ndarray:
        """Push overlapping teammates apart (0.04 per NUDGE step each); returns bumped [N, P]."""
        bumped = np.zeros((self.n_games, self.n_players), dtype=bool)
        reach = 2 * PLAYER_RADIUS
        for a, b in ((0, 1), (2, 3)):
            d = self.pos[:, a] - self.pos[:, b]
            dist2 = np.einsum("ij,ij->i", d, d)
            games = np.flatnonzero(dist2 < reach * reach)
            if games.size == 0:
                continue
            normal, dist = _unit(d[games])
            steps = np.ceil((reach - dist) / (2 * TEAMMATE_NUDGE))
            shift = normal * (steps * TEAMMATE_NUDGE)[:, None]
            self.pos[games, a] += shift
            self.pos[games, b] -= shift
            bumped[games, a] = bumped[games, b] = True
        if bumped.any():
            self._clamp_players(depth)
        return bumped

    def _move_ball(self, depth: float) -> None:
        """Gravity, speed limit and motion, for the balls not waiting to be served."""
        waiting = self.delay > 0
        self.delay -= waiting
        live = (~waiting).astype(np.float64)
        vel = self.ball_vel
        vel[:, 1] += GRAVITY * DT * live
        speed2 = np.einsum("ij,ij->i", vel, vel)
        fast = (speed2 > BALL_MAX_SPEED * BALL_MAX_SPEED) & ~waiting
        if fast.any():
            vel *= np.where(fast, BALL_MAX_SPEED / np.sqrt(speed2), 1.0)[:, None]
            vel[:, 2] *= np.where(fast, depth / MAX_DEPTH, 1.0)  # eq. 8.1: z speed proportional to depth
        self.ball_prev_x = np.where(waiting, self.ball_prev_x, self.ball_pos[:, 0])
        self.ball_pos += vel * (DT * live)[:, None]

    def _bounce(self, games: np.ndarray, centre: np.ndarray, centre_vel: np.ndarray | None, reach: float) -> None:
        """Push the ball out of a round body and reflect its velocity relative to the body."""
        normal, dist = _unit(self.ball_pos[games] - centre)
        steps = np.ceil((reach - dist) / NUDGE)
        self.ball_pos[games] += normal * (steps * NUDGE)[:, None]
        u = self.ball_vel[games] if centre_vel is None else self.ball_vel[games] - centre_vel
        u = u - 2.0 * np.einsum("ij,ij->i", u, normal)[:, None] * normal
        self.ball_vel[games] = u if centre_vel is None else u + centre_vel

    def _bounce_off_players(self) -> None:
        """The ball bounces off each seat in turn (a bounce moves it before the next check)."""
        reach = BALL_RADIUS + PLAYER_RADIUS
        d = self.ball_pos[:, None, :] - self.pos
        near = np.flatnonzero((np.einsum("npk,npk->np", d, d) < reach * reach).any(axis=1))
        touching = np.zeros_like(self.touching)
        # only these games' balls can move in this phase, so checking only them is exact
        for seat in range(self.n_players if near.size else 0):
            d = self.ball_pos[near] - self.pos[near, seat]
            games = near[np.einsum("ij,ij->i", d, d) < reach * reach]
            if games.size:
                touching[games, seat] = True
                self._bounce(games, self.pos[games, seat], self.vel[games, seat], reach)
        self.ep_contacts += touching & ~self.touching
        self.touching = touching

    def _bounce_off_stub(self) -> None:
        """The round stub on top of the net, at (0, NET_HEIGHT, ball z)."""
        reach = BALL_RADIUS + STUB_RADIUS
        dx = self.ball_pos[:, 0]
        dy = self.ball_pos[:, 1] - NET_HEIGHT
        games = np.flatnonzero(dx * dx + dy * dy < reach * reach)
        if games.size:
            stub = np.zeros((games.size, 3))
            stub[:, 1], stub[:, 2] = NET_HEIGHT, self.ball_pos[games, 2]
            self._bounce(games, stub, None, reach)

    def _bounce_off_walls(self, depth: float) -> np.ndarray:
        """Side walls, ceiling, net, depth walls; returns per game the side that lost a point
        (+1: the ball landed on the right side, -1: on the left, 0: no point)."""
        x, y, z = self.ball_pos[:, 0], self.ball_pos[:, 1], self.ball_pos[:, 2]
        vx, vy, vz = self.ball_vel[:, 0], self.ball_vel[:, 1], self.ball_vel[:, 2]
        wall = COURT_HALF_LENGTH - BALL_RADIUS
        hit = x <= -wall
        vx[hit] *= -FRICTION
        x[hit] = -wall + NUDGE * DT
        hit = x >= wall
        vx[hit] *= -FRICTION
        x[hit] = wall - NUDGE * DT
        ceiling = COURT_HEIGHT - BALL_RADIUS
        hit = y >= ceiling
        vy[hit] *= -FRICTION
        y[hit] = ceiling - NUDGE * DT
        # the net: a ball crossing its face from outside, low enough, is sent back
        face = NET_HALF_WIDTH + BALL_RADIUS
        low = y <= NET_HEIGHT
        hit = low & (x <= face) & (self.ball_prev_x > face)
        vx[hit] *= -FRICTION
        x[hit] = face + NUDGE * DT
        hit = low & (x >= -face) & (self.ball_prev_x < -face)
        vx[hit] *= -FRICTION
        x[hit] = -face - NUDGE * DT
        # depth walls (eq. 8.1: a bounce keeps only D/24 of the z speed)
        z_wall = depth / 2 - BALL_RADIUS
        if depth <= 2 * BALL_RADIUS:
            z[:] = 0.0
        else:
            for sign in (-1.0, 1.0):
                hit = z * sign >= z_wall
                vz[hit] *= -FRICTION * depth / MAX_DEPTH
                z[hit] = sign * (z_wall - NUDGE * DT)
        landed = y <= BALL_RADIUS
        return landed * np.where(x <= 0, -1, 1)

    def _rewards(self, landed: np.ndarray, bumped: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
        """Score the points, take lives; returns (training reward, unshaped reward) [N, P]."""
        right_point = (landed == -1).astype(np.float64) - (landed == 1)  # +1: right side won it
        self.lives[:, 1] -= landed == -1
        self.lives[:, 0] -= landed == 1
        score = np.multiply.outer(right_point, self.dir)  # each seat from its side
        self.points += landed != 0
        if self.n_players == 2:
            return score, score
        in_mate_region = self._in_teammate_region(self.pos)
        self.ep_region += in_mate_region
        if self.config.reward == "common":
            return score, score
        return self._shaped(landed, score, in_mate_region, bumped), score

    def _in_teammate_region(self, positions: np.ndarray, ball: bool = False) -> np.ndarray:
        """[N, P]: whether each seat stands (or the ball, for ``ball``) in the seat's teammate's region.

        Regions split a team's half along x (front: |x| < 12 belongs to the front player,
        teammate-1) or along z (z < 0 belongs to teammate-1, z > 0 to teammate-2; z = 0 as
        ``region_line`` says).
        """
        first = np.arange(self.n_players) % 2 == 0  # teammate-1 seats
        if self.config.regions == "x":
            return (np.abs(positions[..., 0]) < REGION_SPLIT_X) != first
        z, line = positions[..., 2], self.config.region_line
        in_first_region = z <= 0 if ball and line == "reference" else z < 0
        mate = in_first_region != first
        return mate & (z != 0) if line == "shared" else mate

    def _shaped(self, landed: np.ndarray, score: np.ndarray, in_mate_region: np.ndarray,
                bumped: np.ndarray) -> np.ndarray:
        """Section 8.2's additive shaping on top of the points (Fig. 8.18)."""
        s = self.config.shaping
        reward = np.where(in_mate_region, -s.teammate_region_penalty, s.own_region_bonus)
        reward = reward - s.collision_penalty * (bumped & in_mate_region)
        # a point won: +point_reward to both teammates
        reward = reward + s.point_reward * (score > 0)
        # a point lost: only the teammate whose region the ball landed in is charged
        ball_in_mate_region = self._in_teammate_region(self.ball_pos[:, None, :].repeat(self.n_players, 1), ball=True)
        responsible = ~ball_in_mate_region  # the ball landed in this seat's own region
        lost = score < 0
        charge = np.where(responsible, s.landing_penalty, s.other_landing_penalty)
        return reward - charge * lost

    def _serve(self, games: np.ndarray, depth: float) -> None:
        """Put the ball back at the serve position with a random velocity; it waits 30 frames."""
        if games.size == 0:
            return
        u = self._serve_uniforms(games)
        vx = u[:, 0] * 20.0 if self.config.training else u[:, 0] * 40.0 - 20.0
        vy = 10.0 + u[:, 1] * 15.0
        if self.n_players == 2:
            vz = (u[:, 2] * 20.0 - 10.0) * depth / MAX_DEPTH
        else:  # the 2v2 reference: |vz| in [0, 10), its sign alternating by point
            sign = np.where(self.points[games] % 2 == 0, 1.0, -1.0)
            vz = u[:, 2] * 10.0 * sign * depth / MAX_DEPTH
        velocity = np.empty((games.size, 3))
        velocity[:, 0], velocity[:, 1], velocity[:, 2] = vx, vy, vz
        self.ball_pos[games] = SERVE_POSITION
        self.ball_vel[games] = velocity
        self.ball_prev_x[games] = SERVE_POSITION[0]
        self.delay[games] = SERVE_DELAY_FRAMES

    def _serve_uniforms(self, games: np.ndarray) -> np.ndarray:
        """The next three uniforms of each game's stream (a cache of 32 serves per game,
        refilled for the games that used theirs up: the draws depend only on the counter)."""
        counter = self.serves[games]
        self.serves[games] += np.uint64(1)
        block = (counter // _SERVE_BLOCK).astype(np.int64)
        stale = block != self._cache_block[games]
        if stale.any():
            refill = games[stale]
            first = block[stale].astype(np.uint64)[:, None] * np.uint64(_SERVE_BLOCK)
            counters = first + np.arange(_SERVE_BLOCK, dtype=np.uint64)
            self._serve_cache[refill] = uniforms(self.keys[refill][:, None], counters, 3)
            self._cache_block[refill] = block[stale]
        return self._serve_cache[games, (counter % _SERVE_BLOCK).astype(np.int64)]

    def _reset_games(self, games: np.ndarray) -> None:
        self.pos[games] = self._start_pos
        self.vel[games] = 0.0
        self.lives[games] = self.config.lives
        self.t[games] = 0
        self.points[games] = 0
        for counter in (self.ep_reward, self.ep_score, self.ep_contacts, self.ep_region, self.touching):
            counter[games] = 0
        self._serve(games, self.depth)

    def _finish(self, games: np.ndarray, obs: np.ndarray) -> EpisodeStats:
        """Collect the ended games' episode numbers, then reset them (obs updated in place)."""
        if games.size == 0:
            return EpisodeStats.empty(self.n_players, self.obs_dim, self.depth)
        stats = EpisodeStats(
            index=games,
            length=self.t[games].copy(),
            reward=self.ep_reward[games].copy(),
            score=self.ep_score[games].copy(),
            contacts=self.ep_contacts[games].copy(),
            region_steps=self.ep_region[games].copy(),
            depth=self.depth,
            final_obs=obs[games],
            lives=self.lives[games].copy(),
        )
        self._reset_games(games)
        obs[games] = self.observations(games)
        return stats


def bodies_from_observation(obs: np.ndarray, mode: str) -> tuple[np.ndarray, np.ndarray]:
    """Positions of the players [P, 3] and the ball [3] from seat 0's observation.

    Seat 0 sees (1v1) itself, the ball, the opponent, or (2v2) itself, its teammate, the
    ball, the two opponents: 6 numbers each (position, velocity), divided by 10, the
    opponents' x multiplied by -1 (:meth:`SlimeVolleyCore.observations`). The state an
    episode ended in is known only from its final observation, since the core resets the
    game inside ``step``: the replays and the gymnasium env's pictures draw it from here.
    """
    view = np.asarray(obs, dtype=np.float64).reshape(-1, 6)[:, :3] * OBS_SCALE
    ball_row = 1 if mode == "1v1" else 2
    players = np.delete(view, ball_row, axis=0)
    players[len(players) // 2:, 0] *= -1.0  # the opposing team's x, mirrored back
    return players, view[ball_row]


def _unit(d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit vectors and lengths of the rows of ``d``; a zero row points straight up."""
    dist = np.sqrt(np.einsum("ij,ij->i", d, d))
    zero = dist < 1e-12
    if zero.any():
        d = d.copy()
        d[zero] = (0.0, 1.0, 0.0)
        dist = np.where(zero, 1.0, dist)
        normal = d / dist[:, None]
        return normal, np.where(zero, 0.0, dist)
    return d / dist[:, None], dist
