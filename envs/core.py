"""The Slimebot Volleyball game, N games at once, compiled.

The physics is the hand-written one of slimevolleygym lifted to 3D, as the thesis's
Slimebot Volleyball does (``docs/environment.md``): x is the court's length (net at
x = 0), y is up, z is the depth, which the curriculum grows from 0 to 24. The state is
numpy arrays holding all games (:class:`SlimeVolleyCore`); a step is one compiled loop
over the games (:func:`_step_games`, numba: :mod:`slimebot.envs.jit`) that runs the
phases below on each game in turn: move the players, separate teammates (2v2), move the
ball, bounce it off the players, the net's stub and the walls, score, serve, observe,
and reset a game that ended. One game (N = 1, the gymnasium env) and N games run the
same code, and its bits are those of the numpy core it replaced (the golden trajectories
of ``tests/test_envs_golden.py``).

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
from slimebot.envs.jit import compiled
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
BUTTON_VALUES_ERROR = "buttons must be 0 or 1 (forward, backward, jump, right, left)"  # checked in Python for other dtypes, in the compiled step for int8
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

#: GameConfig's region settings as the compiled step reads them.
_REGION_LINE_CODE = {line: code for code, line in enumerate(REGION_LINES)}
_SHARED, _THESIS, _REFERENCE = range(len(REGION_LINES))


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
        n, p, c = self.n_games, self.n_players, self.config
        # dir per seat: +1 for the right team, -1 for the left team
        self.dir = np.repeat([1.0, -1.0], p // 2)
        self.team = np.repeat([0, 1], p // 2)  # 0 = right, 1 = left
        start_x = np.array(_START_X[c.mode]) * self.dir
        self._start_pos = np.stack([start_x, np.full(p, _START_Y), np.zeros(p)], axis=1)
        # The state, every game's (what get_state/set_state carry, _STATE_ARRAYS), and what a
        # game that ends in a step leaves behind (its episode's numbers before the reset): views
        # of one buffer per dtype, cut by _float_state and _int_state (the one layout). The
        # compiled functions take the buffers, not 30 arrays: at one game a step's call costs
        # more than its game, and the two ways measured about the same (passing an array or
        # cutting a view, some 50 ns each). The arrays are updated in place: write into them,
        # never rebind them.
        self._floats = _sized_buffer(_float_state, n, p, np.float64)
        (self.pos, self.vel, self.ball_pos, self.ball_vel, self.ball_prev_x, self.ep_reward, self.ep_score,
         self._end_counts) = _float_state(self._floats, n, p)[0]  # _end_counts [N, 4, P]: reward, score, contacts, region
        self._ints = _sized_buffer(_int_state, n, p, np.int64)
        (self.delay, self.lives, self.t, self.ep_contacts, self.ep_region, self.points, self._end_t,
         self._end_lives) = _int_state(self._ints, n, p)[0]  # points: played this episode (2v2 serve side)
        self._words = np.zeros((2, n), dtype=np.uint64)
        self.serves, self.keys = self._words  # the random stream's counter and key
        self.keys[:] = stream_keys(np.arange(n) + int(seed))
        self.touching = np.zeros((n, p), dtype=bool)
        self._end_obs = np.zeros((n, p, self.obs_dim), dtype=np.float32)
        self._no_ends: EpisodeStats | None = None
        self._build_constants()
        self._reset_games(self._all_games())

    # --- public API -----------------------------------------------------------------
    @property
    def depth(self) -> float:
        return self.curriculum.depth

    def seed(self, seed: int) -> None:
        """Restart every game's random stream: game ``i`` gets seed ``seed + i``."""
        self.keys[:] = stream_keys(np.arange(self.n_games) + int(seed))
        self.serves[:] = 0

    def reset(self, seed: int | None = None) -> np.ndarray:
        """Start a new episode in every game; returns observations [N, P, obs_dim]."""
        if seed is not None:
            self.seed(seed)
        self._reset_games(self._all_games())
        return self.observations()

    def step(self, buttons: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, EpisodeStats]:
        """Advance every game by one frame (:func:`_step_games`, the phases in order).

        Args:
            buttons: int array [N, P, 5] of 0/1 (forward, backward, jump, right, left).

        Returns:
            obs [N, P, obs_dim] (float32), reward [N, P] (float32), done [N] (bool), and the
            :class:`EpisodeStats` of the games that ended (they are already reset).
        """
        buttons = self._check_buttons(buttons)
        n, p = self.n_games, self.n_players
        obs = np.empty((n, p, self.obs_dim), dtype=np.float32)
        reward = np.empty((n, p), dtype=np.float32)
        done = np.empty(n, dtype=bool)
        depth = float(self.depth)
        ends = _step_games(buttons, depth, obs, reward, done, self._floats, self._ints, self._words, self.touching,
                           self._end_obs, self._constant_floats, self._constant_ints)
        if ends < 0:
            raise ValueError(BUTTON_VALUES_ERROR)
        return obs, reward, done, self._ended(done, ends, depth)

    def observations(self, games: np.ndarray | slice = slice(None)) -> np.ndarray:
        """Each seat's view [N, P, obs_dim] (:func:`_observe`), of every game or of ``games``."""
        if isinstance(games, slice):
            index = self._all_games()
        else:
            games = np.asarray(games)
            index = np.flatnonzero(games) if games.dtype == bool else games.astype(np.int64).ravel()
        obs = np.empty((index.size, self.n_players, self.obs_dim), dtype=np.float32)
        _observe_games(index, self._floats, self.touching, self._constant_floats, self._constant_ints, obs)
        return obs

    def _all_games(self) -> np.ndarray:
        return np.arange(self.n_games)

    def compiled_buffers(self) -> tuple[np.ndarray, ...]:
        """The buffers :func:`_step_games` takes after its first five arguments, for compiled
        callers that loop over steps themselves (``slimebot.agents.kernels.play``); they
        read an ended game's numbers through :func:`_float_state` and :func:`_int_state`."""
        return (self._floats, self._ints, self._words, self.touching, self._end_obs, self._constant_floats,
                self._constant_ints)

    def _build_constants(self) -> None:
        """The rules as the compiled step reads them (:func:`_constants`): the shaping, each
        seat's dir, start and view, and GameConfig's switches.

        A seat's view: which body it sees in which order, and the mirror-and-scale of each
        number. 1v1: self, ball, opponent (6 numbers each: position, velocity). 2v2: self,
        teammate, ball, two opponents. x and vx are multiplied by the seat's dir, the
        opponents' by -dir (as the reference does); everything is divided by 10.
        """
        c, p, ball = self.config, self.n_players, self.n_players
        if p == 2:
            order = [[0, ball, 1], [1, ball, 0]]
        else:
            order = [[s, s ^ 1, ball, *((2, 3) if s < 2 else (0, 1))] for s in range(p)]
        mirrored = np.array([1.0, 0, 0, 1.0, 0, 0])  # x and vx
        scale = np.empty((p, len(order[0]), 6))
        for seat, bodies in enumerate(order):
            for k, body in enumerate(bodies):
                opponent = body < p and self.team[body] != self.team[seat]
                d = -self.dir[seat] if opponent else self.dir[seat]
                scale[seat, k] = (1.0 - mirrored + mirrored * d) / OBS_SCALE
        self._constant_floats = _sized_buffer(_float_constants, 1, p, np.float64)
        self._constant_ints = _sized_buffer(_int_constants, 1, p, np.int64)
        shaping, dirs, start_pos, view_scale, rules, view_index = _constants(self._constant_floats, self._constant_ints, p)
        s = c.shaping
        shaping[:] = (s.own_region_bonus, s.teammate_region_penalty, s.collision_penalty, s.landing_penalty,
                      s.other_landing_penalty, s.point_reward)
        dirs[:], start_pos[:], view_scale[:], view_index[:] = self.dir, self._start_pos, scale, order
        rules[:] = (c.training, c.reward == "shaped", c.regions == "z", _REGION_LINE_CODE[c.region_line], c.max_steps,
                    c.lives)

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

    # --- around the compiled step ---------------------------------------------------
    def _check_buttons(self, buttons: np.ndarray) -> np.ndarray:
        """Buttons as int8 [N, P, 5]; the compiled step checks the values are 0 or 1."""
        buttons = np.asarray(buttons)
        expected = (self.n_games, self.n_players, N_BUTTONS)
        if buttons.shape != expected:
            raise ValueError(f"buttons must have shape {expected} (games, seats, buttons), got {buttons.shape}")
        if buttons.dtype == np.int8:
            return buttons if buttons.flags.c_contiguous else np.ascontiguousarray(buttons)
        if buttons.dtype != bool and (buttons.max() > 1 or buttons.min() < 0 or
                                      (buttons.dtype.kind == "f" and (buttons % 1).any())):
            raise ValueError(BUTTON_VALUES_ERROR)
        return buttons.astype(np.int8)

    def _reset_games(self, games: np.ndarray) -> None:
        _reset_games(games, float(self.depth), self._floats, self._ints, self._words, self.touching,
                     self._constant_floats, self._constant_ints)

    def _ended(self, done: np.ndarray, ends: int, depth: float) -> EpisodeStats:
        """The :class:`EpisodeStats` of the ``ends`` games the step ended (and reset)."""
        if ends == 0:
            if self._no_ends is None or self._no_ends.depth != depth:
                self._no_ends = EpisodeStats.empty(self.n_players, self.obs_dim, depth)
            return self._no_ends
        games = np.flatnonzero(done)
        counts = self._end_counts[games]
        return EpisodeStats(index=games, length=self._end_t[games], reward=counts[:, 0], score=counts[:, 1],
                            contacts=counts[:, 2].astype(np.int64), region_steps=counts[:, 3].astype(np.int64),
                            depth=depth, final_obs=self._end_obs[games], lives=self._end_lives[games])


def _sized_buffer(carve, n: int, p: int, dtype) -> np.ndarray:
    """A zeroed buffer of the length that ``carve`` (a function below) cuts its arrays from,
    for n games of p seats: carve says how much it used of a scratch buffer long enough."""
    return np.zeros(carve(np.zeros(n * (64 * p + 64), dtype), n, p)[1], dtype)


# --- The arrays of the state and of the rules, cut from one buffer per dtype -------------

@compiled
def _cut(buffer, at, shape):
    """The C-contiguous view of ``shape`` at ``buffer[at:]``, and where the next one starts."""
    size = 1
    for length in shape:
        size *= length
    if len(shape) == 1:  # a reshape costs about as much as a game's phase: only where it shapes
        return buffer[at:at + size], at + size
    return buffer[at:at + size].reshape(shape), at + size


@compiled
def _float_state(buffer, n, p):
    """pos, vel [N, P, 3]; ball_pos, ball_vel [N, 3]; ball_prev_x [N]; ep_reward, ep_score
    [N, P]; end_counts [N, 4, P] (a game that ended: its reward, score, contacts, region
    steps); and the length they use."""
    pos, at = _cut(buffer, 0, (n, p, 3))
    vel, at = _cut(buffer, at, (n, p, 3))
    ball_pos, at = _cut(buffer, at, (n, 3))
    ball_vel, at = _cut(buffer, at, (n, 3))
    ball_prev_x, at = _cut(buffer, at, (n,))
    ep_reward, at = _cut(buffer, at, (n, p))
    ep_score, at = _cut(buffer, at, (n, p))
    end_counts, at = _cut(buffer, at, (n, 4, p))
    return (pos, vel, ball_pos, ball_vel, ball_prev_x, ep_reward, ep_score, end_counts), at


@compiled
def _int_state(buffer, n, p):
    """delay [N]; lives [N, 2] (right side, left side); t [N]; ep_contacts, ep_region [N, P];
    points [N]; end_t [N], end_lives [N, 2] (a game that ended); and the length they use."""
    delay, at = _cut(buffer, 0, (n,))
    lives, at = _cut(buffer, at, (n, 2))
    t, at = _cut(buffer, at, (n,))
    ep_contacts, at = _cut(buffer, at, (n, p))
    ep_region, at = _cut(buffer, at, (n, p))
    points, at = _cut(buffer, at, (n,))
    end_t, at = _cut(buffer, at, (n,))
    end_lives, at = _cut(buffer, at, (n, 2))
    return (delay, lives, t, ep_contacts, ep_region, points, end_t, end_lives), at


@compiled
def _float_constants(buffer, n, p):
    """shaping [6] (:func:`_shaped`); dirs [P]; start_pos [P, 3]; view_scale [P, P + 1, 6]."""
    shaping, at = _cut(buffer, 0, (6,))
    dirs, at = _cut(buffer, at, (p,))
    start_pos, at = _cut(buffer, at, (p, 3))
    view_scale, at = _cut(buffer, at, (p, p + 1, 6))
    return (shaping, dirs, start_pos, view_scale), at


@compiled
def _int_constants(buffer, n, p):
    """rules [6]: training, shaped, regions along z, the region line (:data:`REGION_LINES`'s
    index), max_steps, lives; view_index [P, P + 1] (the bodies each seat sees, in order)."""
    rules, at = _cut(buffer, 0, (6,))
    view_index, at = _cut(buffer, at, (p, p + 1))
    return (rules, view_index), at


@compiled
def _constants(floats, ints, p):
    (shaping, dirs, start_pos, view_scale), _ = _float_constants(floats, 1, p)
    (rules, view_index), _ = _int_constants(ints, 1, p)
    return shaping, dirs, start_pos, view_scale, rules, view_index


# --- The step, one game at a time ------------------------------------------------------
# Compiled (slimebot.envs.jit), one loop over the games; each phase below moves one game.
# Shapes, for N games of P seats: pos, vel [N, P, 3]; ball_pos, ball_vel [N, 3];
# ball_prev_x [N]; delay, t, points [N]; lives [N, 2] (right side, left side); ep_* and
# touching [N, P]; serves, keys [N] (uint64); buttons [N, P, 5] (int8); dirs [P].
# Every expression keeps the order of operations of the numpy core the golden fixture was
# made from (tests/test_envs_golden.py): a multiply by a 0/1 mask stays a multiply (it sets
# the sign of a zero), and sums of three products run (x + z) + (y + 0) as numpy's einsum did.

@compiled
def _step_games(buttons, depth, obs, reward, done, floats, ints, words, touching, end_obs, constant_floats,
                constant_ints):
    """One frame of every game; returns how many games ended (and were reset), -1 for a
    button that is not 0 or 1. Writes obs [N, P, obs_dim], reward [N, P], done [N]; a
    game that ended leaves its episode's numbers in end_* and its final obs in end_obs."""
    n, p = touching.shape[0], touching.shape[1]
    (pos, vel, ball_pos, ball_vel, ball_prev_x, ep_reward, ep_score, end_counts), _ = _float_state(floats, n, p)
    (delay, lives, t, ep_contacts, ep_region, points, end_t, end_lives), _ = _int_state(ints, n, p)
    serves, keys = words[0], words[1]
    shaping, dirs, start_pos, view_scale, rules, view_index = _constants(constant_floats, constant_ints, p)
    for g in range(n):
        for s in range(p):
            for k in range(N_BUTTONS):
                if buttons[g, s, k] != 0 and buttons[g, s, k] != 1:
                    return -1
    training, shaped, regions_z, region_line, max_steps = rules[0] != 0, rules[1] != 0, rules[2] != 0, rules[3], rules[4]
    bumped = np.zeros(p, dtype=np.bool_)
    step_reward = np.zeros(p)
    score = np.zeros(p)
    ends = 0
    for g in range(n):
        _move_players(g, buttons, depth, dirs, pos, vel)
        bumped[:] = False
        if p == 4:
            _separate_teammates(g, depth, dirs, pos, vel, bumped)
        _move_ball(g, depth, ball_pos, ball_vel, ball_prev_x, delay)
        _bounce_off_players(g, pos, vel, ball_pos, ball_vel, ep_contacts, touching)
        _bounce_off_stub(g, ball_pos, ball_vel)
        landed = _bounce_off_walls(g, depth, ball_pos, ball_vel, ball_prev_x)
        _rewards(g, landed, bumped, shaped, regions_z, region_line, shaping, dirs, pos, ball_pos, lives, points,
                 ep_region, step_reward, score)
        if landed != 0:
            _serve(g, depth, training, p, ball_pos, ball_vel, ball_prev_x, delay, points, serves, keys)
        t[g] += 1
        for s in range(p):
            ep_reward[g, s] += step_reward[s]
            ep_score[g, s] += score[s]
            reward[g, s] = np.float32(step_reward[s])
        done[g] = t[g] >= max_steps or min(lives[g, 0], lives[g, 1]) <= 0
        _observe(g, g, view_index, view_scale, pos, vel, ball_pos, ball_vel, obs)
        if done[g]:
            ends += 1
            end_t[g] = t[g]
            for s in range(p):
                end_counts[g, 0, s], end_counts[g, 1, s] = ep_reward[g, s], ep_score[g, s]
                end_counts[g, 2, s], end_counts[g, 3, s] = ep_contacts[g, s], ep_region[g, s]
            end_lives[g, 0], end_lives[g, 1] = lives[g, 0], lives[g, 1]
            end_obs[g] = obs[g]
            _reset_game(g, depth, rules, start_pos, pos, vel, ball_pos, ball_vel, ball_prev_x, delay, lives, t,
                        ep_reward, ep_score, ep_contacts, ep_region, touching, points, serves, keys)
            _observe(g, g, view_index, view_scale, pos, vel, ball_pos, ball_vel, obs)
    return ends


@compiled
def _move_players(g, buttons, depth, dirs, pos, vel):
    """The buttons set each player's speed: forward (towards the net) is -x for the right
    side, so vx = (backward - forward) * speed * dir; right is +z for both sides; a jump
    only from the floor, else gravity. Then every player moves and is clamped."""
    for s in range(pos.shape[1]):
        want_x = (np.float64(buttons[g, s, BACKWARD]) - np.float64(buttons[g, s, FORWARD])) * PLAYER_SPEED_X
        want_y = np.float64(buttons[g, s, JUMP]) * PLAYER_JUMP_SPEED
        want_z = (np.float64(buttons[g, s, RIGHT]) - np.float64(buttons[g, s, LEFT])) * PLAYER_SPEED_Z
        on_floor = pos[g, s, 1] <= NUDGE * DT
        vel[g, s, 1] += GRAVITY * DT
        if on_floor:
            vel[g, s, 1] = want_y
        vel[g, s, 0] = want_x * dirs[s]
        vel[g, s, 2] = want_z
        for k in range(3):
            pos[g, s, k] += vel[g, s, k] * DT
        _clamp_player(g, s, depth, dirs, pos, vel)


@compiled
def _clamp_player(g, s, depth, dirs, pos, vel):
    """Keep a player in its box: on or above the floor, in its own half (0.5 + r <= x * dir
    <= 24 - r), within the depth (|z| <= D/2 - r, or D/2 when D < r; never negative); the
    speed along a clamped axis becomes 0 (a multiply by 0: it keeps the speed's sign)."""
    z = depth / 2 - PLAYER_RADIUS if depth >= PLAYER_RADIUS else depth / 2
    if z < 0.0:
        z = 0.0
    inner, outer = NET_HALF_WIDTH + PLAYER_RADIUS, COURT_HALF_LENGTH - PLAYER_RADIUS
    for k in range(3):
        if k == 0:
            low, high = (inner, outer) if dirs[s] > 0 else (-outer, -inner)
        elif k == 1:
            low, high = 0.0, np.inf
        else:
            low, high = -z, z
        x = pos[g, s, k]
        vel[g, s, k] *= 1.0 if x > low and x < high else 0.0
        x = x if x > low else low  # numpy's maximum and minimum: on a tie (0 and -0) the bound
        pos[g, s, k] = x if x < high else high


@compiled
def _separate_teammates(g, depth, dirs, pos, vel, bumped):
    """Push overlapping teammates apart, 0.04 each per NUDGE step, all the steps at once
    (:data:`TEAMMATE_NUDGE`); marks them in bumped [P]; then clamps the game's players."""
    reach = 2 * PLAYER_RADIUS
    for a in (0, 2):
        b = a + 1
        dx, dy, dz = pos[g, a, 0] - pos[g, b, 0], pos[g, a, 1] - pos[g, b, 1], pos[g, a, 2] - pos[g, b, 2]
        if _dot3(dx, dy, dz, dx, dy, dz) < reach * reach:
            nx, ny, nz, dist = _unit(dx, dy, dz)
            shift = np.ceil((reach - dist) / (2 * TEAMMATE_NUDGE)) * TEAMMATE_NUDGE
            pos[g, a, 0] += nx * shift
            pos[g, a, 1] += ny * shift
            pos[g, a, 2] += nz * shift
            pos[g, b, 0] -= nx * shift
            pos[g, b, 1] -= ny * shift
            pos[g, b, 2] -= nz * shift
            bumped[a] = bumped[b] = True
    if bumped.any():
        for s in range(pos.shape[1]):
            _clamp_player(g, s, depth, dirs, pos, vel)


@compiled
def _move_ball(g, depth, ball_pos, ball_vel, ball_prev_x, delay):
    """Gravity, speed limit and motion, for a ball not waiting to be served (a waiting one
    counts its frames down; its moves are multiplies by 0)."""
    waiting = delay[g] > 0
    if waiting:
        delay[g] -= 1
    live = 0.0 if waiting else 1.0
    ball_vel[g, 1] += GRAVITY * DT * live
    vx, vy, vz = ball_vel[g, 0], ball_vel[g, 1], ball_vel[g, 2]
    speed2 = _dot3(vx, vy, vz, vx, vy, vz)
    if speed2 > BALL_MAX_SPEED * BALL_MAX_SPEED and not waiting:
        slow = BALL_MAX_SPEED / np.sqrt(speed2)
        ball_vel[g, 0] = vx * slow
        ball_vel[g, 1] = vy * slow
        ball_vel[g, 2] = vz * slow * (depth / MAX_DEPTH)  # eq. 8.1: z speed proportional to depth
    if not waiting:
        ball_prev_x[g] = ball_pos[g, 0]
    for k in range(3):
        ball_pos[g, k] += ball_vel[g, k] * (DT * live)


@compiled
def _bounce(g, cx, cy, cz, moving, cvx, cvy, cvz, reach, ball_pos, ball_vel):
    """Push the ball out of a round body at c (moving at cv, when ``moving``) and reflect
    its velocity relative to the body."""
    nx, ny, nz, dist = _unit(ball_pos[g, 0] - cx, ball_pos[g, 1] - cy, ball_pos[g, 2] - cz)
    out = np.ceil((reach - dist) / NUDGE) * NUDGE
    ball_pos[g, 0] += nx * out
    ball_pos[g, 1] += ny * out
    ball_pos[g, 2] += nz * out
    ux, uy, uz = ball_vel[g, 0], ball_vel[g, 1], ball_vel[g, 2]
    if moving:
        ux, uy, uz = ux - cvx, uy - cvy, uz - cvz
    twice = 2.0 * _dot3(ux, uy, uz, nx, ny, nz)
    ux, uy, uz = ux - twice * nx, uy - twice * ny, uz - twice * nz
    if moving:
        ux, uy, uz = ux + cvx, uy + cvy, uz + cvz
    ball_vel[g, 0], ball_vel[g, 1], ball_vel[g, 2] = ux, uy, uz


@compiled
def _bounce_off_players(g, pos, vel, ball_pos, ball_vel, ep_contacts, touching):
    """The ball bounces off each seat in turn (a bounce moves it before the next check);
    a contact counts once, on the first step of a touch."""
    reach = BALL_RADIUS + PLAYER_RADIUS
    for s in range(pos.shape[1]):
        dx, dy, dz = ball_pos[g, 0] - pos[g, s, 0], ball_pos[g, 1] - pos[g, s, 1], ball_pos[g, 2] - pos[g, s, 2]
        touch = _dot3(dx, dy, dz, dx, dy, dz) < reach * reach
        if touch:
            _bounce(g, pos[g, s, 0], pos[g, s, 1], pos[g, s, 2], True, vel[g, s, 0], vel[g, s, 1], vel[g, s, 2], reach,
                    ball_pos, ball_vel)
            if not touching[g, s]:
                ep_contacts[g, s] += 1
        touching[g, s] = touch


@compiled
def _bounce_off_stub(g, ball_pos, ball_vel):
    """The round stub on top of the net, at (0, NET_HEIGHT, ball z), standing still."""
    reach = BALL_RADIUS + STUB_RADIUS
    dx, dy = ball_pos[g, 0], ball_pos[g, 1] - NET_HEIGHT
    if dx * dx + dy * dy < reach * reach:
        _bounce(g, 0.0, NET_HEIGHT, ball_pos[g, 2], False, 0.0, 0.0, 0.0, reach, ball_pos, ball_vel)


@compiled
def _bounce_off_walls(g, depth, ball_pos, ball_vel, ball_prev_x):
    """Side walls, ceiling, net, depth walls; returns the side that lost a point
    (+1: the ball landed on the right side, -1: on the left, 0: no point)."""
    wall = COURT_HALF_LENGTH - BALL_RADIUS
    if ball_pos[g, 0] <= -wall:
        ball_vel[g, 0] *= -FRICTION
        ball_pos[g, 0] = -wall + NUDGE * DT
    if ball_pos[g, 0] >= wall:
        ball_vel[g, 0] *= -FRICTION
        ball_pos[g, 0] = wall - NUDGE * DT
    ceiling = COURT_HEIGHT - BALL_RADIUS
    if ball_pos[g, 1] >= ceiling:
        ball_vel[g, 1] *= -FRICTION
        ball_pos[g, 1] = ceiling - NUDGE * DT
    # the net: a ball crossing its face from outside, low enough, is sent back
    face = NET_HALF_WIDTH + BALL_RADIUS
    low = ball_pos[g, 1] <= NET_HEIGHT
    if low and ball_pos[g, 0] <= face and ball_prev_x[g] > face:
        ball_vel[g, 0] *= -FRICTION
        ball_pos[g, 0] = face + NUDGE * DT
    if low and ball_pos[g, 0] >= -face and ball_prev_x[g] < -face:
        ball_vel[g, 0] *= -FRICTION
        ball_pos[g, 0] = -face - NUDGE * DT
    # depth walls (eq. 8.1: a bounce keeps only D/24 of the z speed)
    z_wall = depth / 2 - BALL_RADIUS
    if depth <= 2 * BALL_RADIUS:
        ball_pos[g, 2] = 0.0
    else:
        for sign in (-1.0, 1.0):
            if ball_pos[g, 2] * sign >= z_wall:
                ball_vel[g, 2] *= -FRICTION * depth / MAX_DEPTH
                ball_pos[g, 2] = sign * (z_wall - NUDGE * DT)
    if ball_pos[g, 1] > BALL_RADIUS:
        return 0
    return -1 if ball_pos[g, 0] <= 0 else 1


@compiled
def _rewards(g, landed, bumped, shaped, regions_z, region_line, shaping, dirs, pos, ball_pos, lives, points,
             ep_region, reward, score):
    """Score the point, take a life; writes the training reward and the unshaped one [P]."""
    right_point = (1.0 if landed == -1 else 0.0) - (1.0 if landed == 1 else 0.0)  # +1: the right side won it
    if landed == -1:
        lives[g, 1] -= 1
    if landed == 1:
        lives[g, 0] -= 1
    if landed != 0:
        points[g] += 1
    p = pos.shape[1]
    for s in range(p):
        score[s] = right_point * dirs[s]  # each seat from its side
        reward[s] = score[s]
    if p == 2:
        return
    for s in range(p):
        in_mate_region = _in_teammate_region(s, pos[g, s, 0], pos[g, s, 2], regions_z, region_line, False)
        if in_mate_region:
            ep_region[g, s] += 1
        if shaped:
            reward[s] = _shaped(s, score[s], in_mate_region, bumped[s], regions_z, region_line, shaping, ball_pos[g])


@compiled
def _in_teammate_region(s, x, z, regions_z, region_line, ball):
    """Whether seat s stands (or the ball, for ``ball``) in the seat's teammate's region.

    Regions split a team's half along x (front: |x| < 12 belongs to the front player,
    teammate-1) or along z (z < 0 belongs to teammate-1, z > 0 to teammate-2; z = 0 as
    ``region_line`` says)."""
    first = s % 2 == 0  # teammate-1 seats
    if not regions_z:
        return (abs(x) < REGION_SPLIT_X) != first
    in_first_region = z <= 0 if ball and region_line == _REFERENCE else z < 0
    mate = in_first_region != first
    return mate and z != 0 if region_line == _SHARED else mate


@compiled
def _shaped(s, score, in_mate_region, bumped, regions_z, region_line, shaping, ball):
    """Section 8.2's additive shaping on top of the points (Fig. 8.18) for seat s;
    shaping = (own region bonus, teammate region penalty, collision penalty, landing
    penalty, other landing penalty, point reward)."""
    reward = -shaping[1] if in_mate_region else shaping[0]
    reward = reward - shaping[2] * (1.0 if bumped and in_mate_region else 0.0)
    reward = reward + shaping[5] * (1.0 if score > 0 else 0.0)  # a point won: to both teammates
    # a point lost: only the teammate whose region the ball landed in is charged
    responsible = not _in_teammate_region(s, ball[0], ball[2], regions_z, region_line, True)
    charge = shaping[3] if responsible else shaping[4]
    return reward - charge * (1.0 if score < 0 else 0.0)


@compiled
def _serve(g, depth, training, p, ball_pos, ball_vel, ball_prev_x, delay, points, serves, keys):
    """Put the ball back at the serve position with a random velocity (the game's next three
    uniforms); it waits 30 frames. 2v2 (the reference): |vz| in [0, 10), its sign
    alternating by point."""
    draw = serves[g] * np.uint64(3)
    serves[g] += np.uint64(1)
    u0 = uniform(keys[g], draw)
    u1 = uniform(keys[g], draw + np.uint64(1))
    u2 = uniform(keys[g], draw + np.uint64(2))
    vx = u0 * 20.0 if training else u0 * 40.0 - 20.0
    vy = 10.0 + u1 * 15.0
    if p == 2:
        vz = (u2 * 20.0 - 10.0) * depth / MAX_DEPTH
    else:
        vz = u2 * 10.0 * (1.0 if points[g] % 2 == 0 else -1.0) * depth / MAX_DEPTH
    ball_pos[g, 0], ball_pos[g, 1], ball_pos[g, 2] = SERVE_POSITION
    ball_vel[g, 0], ball_vel[g, 1], ball_vel[g, 2] = vx, vy, vz
    ball_prev_x[g] = SERVE_POSITION[0]
    delay[g] = SERVE_DELAY_FRAMES


@compiled
def _reset_game(g, depth, rules, start_pos, pos, vel, ball_pos, ball_vel, ball_prev_x, delay, lives, t,
                ep_reward, ep_score, ep_contacts, ep_region, touching, points, serves, keys):
    """A new episode in game g: players at their start, full lives, counters at 0, a serve."""
    for s in range(pos.shape[1]):
        for k in range(3):
            pos[g, s, k] = start_pos[s, k]
            vel[g, s, k] = 0.0
        ep_reward[g, s] = ep_score[g, s] = 0.0
        ep_contacts[g, s] = ep_region[g, s] = 0
        touching[g, s] = False
    lives[g, 0] = lives[g, 1] = rules[5]
    t[g] = points[g] = 0
    _serve(g, depth, rules[0] != 0, pos.shape[1], ball_pos, ball_vel, ball_prev_x, delay, points, serves, keys)


@compiled
def _reset_games(games, depth, floats, ints, words, touching, constant_floats, constant_ints):
    n, p = touching.shape[0], touching.shape[1]
    (pos, vel, ball_pos, ball_vel, ball_prev_x, ep_reward, ep_score, _), _ = _float_state(floats, n, p)
    (delay, lives, t, ep_contacts, ep_region, points, _, _), _ = _int_state(ints, n, p)
    serves, keys = words[0], words[1]
    _, _, start_pos, _, rules, _ = _constants(constant_floats, constant_ints, p)
    for g in games:
        _reset_game(g, depth, rules, start_pos, pos, vel, ball_pos, ball_vel, ball_prev_x, delay, lives, t,
                    ep_reward, ep_score, ep_contacts, ep_region, touching, points, serves, keys)


@compiled
def _observe(g, row, view_index, view_scale, pos, vel, ball_pos, ball_vel, obs):
    """Game g's observations into obs[row] [P, obs_dim]: for each seat the bodies of
    view_index [P, bodies], position and velocity, times view_scale [P, bodies, 6] (the
    mirror and the division by 10), in float32 (as numpy multiplied them)."""
    p = pos.shape[1]
    for s in range(p):
        for k in range(view_index.shape[1]):
            body = view_index[s, k]
            for j in range(3):
                at, speed = (pos[g, body, j], vel[g, body, j]) if body < p else (ball_pos[g, j], ball_vel[g, j])
                obs[row, s, 6 * k + j] = np.float32(at) * np.float32(view_scale[s, k, j])
                obs[row, s, 6 * k + 3 + j] = np.float32(speed) * np.float32(view_scale[s, k, 3 + j])


@compiled
def _observe_games(games, floats, touching, constant_floats, constant_ints, obs):
    n, p = touching.shape[0], touching.shape[1]
    (pos, vel, ball_pos, ball_vel, _, _, _, _), _ = _float_state(floats, n, p)
    _, _, _, view_scale, _, view_index = _constants(constant_floats, constant_ints, p)
    for row in range(games.size):
        _observe(games[row], row, view_index, view_scale, pos, vel, ball_pos, ball_vel, obs)


@compiled
def _dot3(ax, ay, az, bx, by, bz):
    """a . b summed as numpy's einsum sums three products: (x + z) + (y + 0)."""
    return (ax * bx + az * bz) + (ay * by + 0.0)


@compiled
def _unit(dx, dy, dz):
    """The unit vector and length of d; a zero d points straight up (length 0)."""
    dist = np.sqrt(_dot3(dx, dy, dz, dx, dy, dz))
    if dist < 1e-12:
        return 0.0, 1.0, 0.0, 0.0
    return dx / dist, dy / dist, dz / dist, dist


# --- The serve's random numbers: counter-based, one stream per game --------------------
# A serve needs three uniforms. Drawing them from one np.random.Generator per game would
# tie the games to the order they are stepped in; a counter-based generator instead
# computes uniform(key, draw) from the game's key and the draw's number alone, so N games
# stepped together draw exactly what N single games would. The hash is SplitMix64 (Steele,
# Lea and Flood, 2014), applied twice: once to the game's seed to make its key, once to
# key + draw * golden. (Here beside the step: numba's cache of a compiled function is
# renewed when its own file changes, not when a function it calls in another file does.)
_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_MIX1 = np.uint64(0xBF58476D1CE4E5B9)
_MIX2 = np.uint64(0x94D049BB133111EB)
# uint64 shifts: a uint64 mixed with a signed integer would be promoted to float64
_S30, _S27, _S31, _S11 = (np.uint64(s) for s in (30, 27, 31, 11))
_UNIT = 1.0 / 9007199254740992.0  # 2**-53


@compiled
def splitmix64(x):
    """The SplitMix64 finaliser of ``x + golden`` (uint64 in, uint64 out; wraps on overflow)."""
    z = x + _GOLDEN
    z = (z ^ (z >> _S30)) * _MIX1
    z = (z ^ (z >> _S27)) * _MIX2
    return z ^ (z >> _S31)


@compiled
def uniform(key, draw):
    """Draw number ``draw`` of the stream ``key``: a uniform in [0, 1) with 53 random bits."""
    return np.float64(splitmix64(key + draw * _GOLDEN) >> _S11) * _UNIT


@compiled
def _keys(seeds):
    keys = np.empty(seeds.size, dtype=np.uint64)
    for i in range(seeds.size):
        keys[i] = splitmix64(seeds[i])
    return keys


def stream_keys(seeds: np.ndarray) -> np.ndarray:
    """The key of each game's stream, from its integer seed (uint64 [n])."""
    return _keys(np.asarray(seeds).astype(np.uint64).ravel())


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
