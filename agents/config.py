"""The job config: one TOML file per training job, loaded into dataclasses and validated here.

Everything a job does is a function of its :class:`JobConfig`. :meth:`JobConfig.from_dict`
is the single place where input is checked: an unknown or misspelt key, a value of the
wrong type or out of range is a :class:`slimebot.runlog.errors.UserInputError` naming the source
file, the dotted key and what is allowed, before any work starts. Defaults that depend on
the mode or on the PPO preset are resolved there too, so :meth:`JobConfig.to_dict` writes
the full, resolved config (what ran, exactly). That dict is the one form a job travels in
(through the sweep queue, into checkpoints and ``job.toml``); where it arrives,
:meth:`JobConfig.from_resolved` checks that it is complete and rebuilds the dataclasses
without resolving anything again.

A job file, with every default of a 1v1 job of the ``thesis`` preset::

    name = "smoke-1v1"
    mode = "1v1"              # "1v1" | "2v2"
    seed = 0
    total_steps = 20_000_000
    checkpoint_every = 500_000
    torch_threads = 1         # part of the job's identity: 1 and 2 threads give other bits
    portable_floats = false   # true: the same bits on any x86-64 CPU with AVX2, slower
                              # (agents.portable_floats)
    tensorboard = false       # true: stream scalars to <job>/tensorboard/ (pip install slimebot[tensorboard])
    stop_at_eval_length = 0.0 # > 0: the job ends at its first evaluation with a mean length this
                              # long (its question answered); 0: it runs total_steps

    [env]                     # the game
    training = true
    action_space = "discrete" # the thesis's 18 actions; "multibinary": its trainer's MultiBinary(5)
    # n_games = 16            # games stepped together; default: the preset's
    reward = "common"         # 2v2: "common" | "shaped"
    region_axis = "auto"      # 2v2 regions: "x" (front/back), "z" (left/right); auto: x
                              # when the depth stays 0 (stuck at 0), else z
    region_line = "shared"    # z regions: who owns z = 0 (all of a court with no depth):
                              # "shared", "thesis" (teammate-2), "reference" (docs/environment.md)

    [env.shaping]             # 2v2 shaped reward (envs.core.ShapingConfig), thesis 2D defaults
    own_region_bonus = 0.001
    teammate_region_penalty = 0.01
    collision_penalty = 0.05
    landing_penalty = 2.0
    other_landing_penalty = 0.0
    point_reward = 1.0

    [curriculum]              # Algorithm 6.3 (envs.curriculum.Curriculum) and the evaluation that drives it
    init_depth = 0.0          # the initial task
    incremental = true        # false: the full depth 24 from the start
    stuck = false             # true: the depth never grows (stationary training)
    eta = 1.0                 # the depth an increment adds
    delta = 1500.0            # the mean evaluation length that triggers an increment
    eval_every = 100_000
    eval_episodes = 100       # default 100 (1v1), 30 (2v2)

    [selfplay]
    champion_threshold = 0.5  # default 0.5 (1v1), 0.0 (2v2)

    [ppo]
    preset = "thesis"         # "thesis" | "parallel" | "fast"
    # any stable-baselines3 PPO keyword overrides the preset, e.g. batch_size = 128
    normalize_advantage_over = "minibatch"  # "minibatch" (SB3, PPO2) | "rollout" (PPO1)

    [turn_based]              # 2v2 only: one teammate frozen while the other trains
    enabled = false
    swap_every = 10           # PPO updates before the roles swap
"""

from __future__ import annotations

import functools
import math
from dataclasses import MISSING, Field, asdict, dataclass, field, fields, is_dataclass
from pathlib import Path
from collections.abc import Hashable
from typing import Any, TypeVar, cast, get_type_hints

from slimebot.envs.actions import ACTION_SPACES, DEFAULT_ACTION_SPACE
from slimebot.envs.core import REGION_AXES, REGION_LINES, REWARDS, ShapingConfig
from slimebot.envs.curriculum import Curriculum, CurriculumError
from slimebot.runlog.config_keys import apply_overrides, moved_keys_in, read_toml, steps_run, upgrade_moved_keys
from slimebot.runlog.errors import UserInputError, closest
from slimebot.runlog.format import JOB_TOML
from slimebot.runlog.game import HORIZON_1V1, MAX_EPISODE_STEPS, MODES

#: env.region_axis: the game's axes, or "auto" (JobConfig.region_axis picks one)
REGION_AXIS_CHOICES = ("auto", *REGION_AXES)
# A job plays the 18 actions the thesis describes (section 7.4.1, Table 7.1), the adapters'
# default too; its trainer's MultiBinary(5) left random play at depth 0 less often at the
# thesis's recipe (docs/learning-checks.md).
JOB_ACTION_SPACE = DEFAULT_ACTION_SPACE

# The defaults that follow the mode (the rest are the dataclasses' own): 2v2 evaluates
# fewer episodes (two learners play each), and a 2v2 team becomes champion by any win.
MODE_DEFAULTS: dict[str, dict[str, Any]] = {
    "1v1": {"curriculum.eval_episodes": 100, "selfplay.champion_threshold": 0.5},
    "2v2": {"curriculum.eval_episodes": 30, "selfplay.champion_threshold": 0.0},
}

# --- PPO presets ------------------------------------------------------------------------
# Each preset fixes how samples are collected (games stepped together, steps per game per
# rollout) and how each rollout is used (minibatch size, epochs). The rest of the recipe
# (learning rate, gamma, GAE lambda, clip range) is the thesis's in all three.
RECIPE: dict[str, Any] = {
    "learning_rate": 3e-4,
    "gamma": 0.99,
    "gae_lambda": 0.95,
    "clip_range": 0.2,
    "ent_coef": 0.0,
    "vf_coef": 0.5,
    "max_grad_norm": 0.5,
}
# 2v2: each teammate's PPO adds exploration (docs/experiments.md, "Training recipe").
MODE_RECIPE: dict[str, dict[str, Any]] = {"1v1": {}, "2v2": {"ent_coef": 0.01, "vf_coef": 0.5, "max_grad_norm": 0.5}}

# The thesis's trainer ran stable-baselines PPO2, whose defaults clip the value function
# like the policy (cliprange_vf = cliprange = 0.2) and halve the squared error before its
# vf_coef (0.5): in SB3's terms, clip_range_vf 0.2 and vf_coef 0.25. (PPO2 takes the larger
# of the clipped and unclipped errors; SB3 clips the prediction; docs/learning-checks.md
# has what the difference measured.)
PPO2_VALUE_LOSS: dict[str, Any] = {"clip_range_vf": 0.2, "vf_coef": 0.25}

PRESETS: dict[str, dict[str, Any]] = {
    # The reference trainer exactly: one game, 4096-step rollouts, 64 minibatches of 64, 4 epochs.
    "thesis": {"n_games": 1, "n_steps": 4096, "batch_size": 64, "n_epochs": 4, **PPO2_VALUE_LOSS},
    # The same update (4096 samples, minibatches of 64, 4 epochs) from 16 games at once.
    "parallel": {"n_games": 16, "n_steps": 256, "batch_size": 64, "n_epochs": 4, **PPO2_VALUE_LOSS},
    # Wall-clock first: 64 games x 128 steps = 8192 samples per rollout, 16 minibatches of
    # 512, 4 epochs: 64 gradient steps per rollout instead of 256 per 4096 samples, and
    # a forward pass per step that serves 64 games. Eight times fewer gradient steps per
    # sample, hence the larger learning rate (docs/learning-checks.md).
    "fast": {"n_games": 64, "n_steps": 128, "batch_size": 512, "n_epochs": 4, "learning_rate": 1e-3},
}

# PPO keywords a job may set. The job itself owns the environment, seeding, device and
# logging, so those keywords are not settable; schedules are not expressible in TOML.
PPO_KEYWORDS: dict[str, tuple[type, ...]] = {
    "learning_rate": (float,),
    "n_steps": (int,),
    "batch_size": (int,),
    "n_epochs": (int,),
    "gamma": (float,),
    "gae_lambda": (float,),
    "clip_range": (float,),
    "clip_range_vf": (float,),
    "normalize_advantage": (bool,),
    "ent_coef": (float,),
    "vf_coef": (float,),
    "max_grad_norm": (float,),
    "use_sde": (bool,),
    "sde_sample_freq": (int,),
    "target_kl": (float,),
    "policy_kwargs": (dict,),
}
# policy_kwargs.activation_fn: the TOML name -> the torch.nn class the learner builds.
ACTIVATIONS: dict[str, str] = {"tanh": "Tanh", "relu": "ReLU", "elu": "ELU", "leaky_relu": "LeakyReLU",
                               "gelu": "GELU", "silu": "SiLU"}
# Where advantages are normalized (to zero mean, unit std): in each minibatch, as SB3 and
# PPO2 do, or once over the whole rollout, as PPO1 (an earlier script of the thesis) does.
ADVANTAGE_SCOPES = ("minibatch", "rollout")


# --- the settings ----------------------------------------------------------------------------
# A field's type is its first check (bool, int, float, str; a dataclass is a table of its
# own). A field with a range or a list of choices declares them with its default through
# :func:`setting`; the validator reads both from the field (dataclasses.fields) and lists no
# key by hand. envs' dataclasses, which cannot import this module, put the same keywords in
# a plain metadata dict (envs.core.SHAPING_RANGE).


def setting(default: Any, *, low: float | None = None, high: float | None = None, low_open: bool = False,
            high_open: bool = False, choices: tuple[Any, ...] | None = None) -> Any:
    """A field with its default and the values a job config accepts: ``[low, high]`` (a
    bound left out is unbounded; ``low_open``/``high_open`` exclude it) or one of ``choices``.

    The keywords are kept in the field's metadata as they are and handed to
    :meth:`_Validator.value`, which checks them.
    """
    return field(default=default, metadata={"low": low, "high": high, "low_open": low_open, "high_open": high_open,
                                            "choices": choices})


@dataclass(frozen=True)
class EnvSettings:
    training: bool = True
    action_space: str = setting(JOB_ACTION_SPACE, choices=ACTION_SPACES)
    n_games: int = setting(1, low=1, high=4096)  # resolved from the preset
    reward: str = setting("common", choices=REWARDS)  # 2v2 only: "common" | "shaped"
    # 2v2 shaping: "x" (front/back), "z" (left/right), or auto
    region_axis: str = setting("auto", choices=REGION_AXIS_CHOICES)
    region_line: str = setting("shared", choices=REGION_LINES)  # z regions: who owns z = 0
    shaping: ShapingConfig = field(default_factory=ShapingConfig)  # 2v2 shaped reward's constants


@dataclass(frozen=True)
class CurriculumSettings(Curriculum):
    """Algorithm 6.3 (:class:`slimebot.envs.curriculum.Curriculum`: init_depth, incremental, stuck,
    eta, delta) and the evaluation whose mean episode length it decides on."""

    eval_every: int = setting(100_000, low=0, low_open=True)
    eval_episodes: int = setting(100, low=1, high=10_000)  # resolved from the mode (MODE_DEFAULTS)


@dataclass(frozen=True)
class SelfPlaySettings:
    champion_threshold: float = setting(0.5, low=-10.0, high=10.0)  # resolved from the mode (MODE_DEFAULTS)


@dataclass(frozen=True)
class PPOSettings:
    """A preset plus overrides; :attr:`kwargs` are the stable-baselines3 PPO keywords."""

    preset: str = setting("thesis", choices=tuple(PRESETS))
    kwargs: dict[str, Any] = field(default_factory=dict)
    # "rollout": the learner turns SB3's per-minibatch normalization off and normalizes
    # each rollout's advantages itself (agents.learners.PPOLearner.train); see ADVANTAGE_SCOPES.
    normalize_advantage_over: str = setting("minibatch", choices=ADVANTAGE_SCOPES)

    @property
    def rollout_steps(self) -> int:
        """Steps per game per rollout (PPO's ``n_steps``)."""
        return int(self.kwargs["n_steps"])


@dataclass(frozen=True)
class TurnBasedSettings:
    enabled: bool = False
    swap_every: int = setting(10, low=1, high=10**9)


@dataclass(frozen=True)
class JobConfig:
    name: str  # a job file without one is named after the file
    mode: str = setting("1v1", choices=MODES)
    seed: int = setting(0, low=0, high=2**31 - 1)
    total_steps: int = setting(HORIZON_1V1, low=0, low_open=True)
    checkpoint_every: int = setting(500_000, low=0, low_open=True)
    torch_threads: int = setting(1, low=1, high=256)
    portable_floats: bool = False
    tensorboard: bool = False  # live scalars for TensorBoard (agents.live); changes no step's outcome
    # > 0: end at the first evaluation of that mean length (agents.job)
    stop_at_eval_length: float = setting(0.0, low=0.0, high=MAX_EPISODE_STEPS)
    env: EnvSettings = field(default_factory=EnvSettings)
    curriculum: CurriculumSettings = field(default_factory=CurriculumSettings)
    selfplay: SelfPlaySettings = field(default_factory=SelfPlaySettings)
    ppo: PPOSettings = field(default_factory=PPOSettings)
    turn_based: TurnBasedSettings = field(default_factory=TurnBasedSettings)

    @property
    def region_axis(self) -> str:
        """The 2v2 regions' axis; ``auto``: along x when the court stays flat (stuck at depth
        0), else along z."""
        if self.env.region_axis != "auto":
            return self.env.region_axis
        c = self.curriculum
        return "x" if c.incremental and c.stuck and c.init_depth == 0.0 else "z"

    @property
    def steps_per_rollout(self) -> int:
        """Game steps per rollout, summed over the games."""
        return self.env.n_games * self.ppo.rollout_steps

    @property
    def planned_steps(self) -> int:
        """The steps the job runs: whole rollouts, ``total_steps`` rounded up to one (it
        ends sooner only at ``stop_at_eval_length``)."""
        return steps_run(self.total_steps, self.steps_per_rollout)

    # --- loading --------------------------------------------------------------------------
    @classmethod
    def load(cls, path: Path | str, overrides: dict[str, Any] | None = None) -> "JobConfig":
        """A job file, with dotted ``overrides`` (the command line's ``KEY=VALUE``,
        :func:`~slimebot.runlog.config_keys.parse_overrides`) set in it before the one
        validation, as if the file held them."""
        path = Path(path)
        data = read_toml(path, "job file")
        data.setdefault("name", path.stem)
        source = str(path)
        if overrides:
            source += f" with {', '.join(f'{k}={v!r}' for k, v in overrides.items())}"
            try:
                data = apply_overrides(data, overrides)
            except UserInputError as err:
                raise UserInputError(f"{source}: {err}") from None
        return cls.from_dict(data, source=source)

    @classmethod
    def from_dict(cls, d: dict[str, Any], source: str = "<job config>") -> "JobConfig":
        """Validate ``d`` (a parsed job TOML) into a config; ``source`` names it in errors."""
        return _Validator(source).job(d)

    @classmethod
    def from_resolved(cls, d: dict[str, Any], source: str = "<resolved job config>") -> "JobConfig":
        """The config a :meth:`to_dict` wrote, rebuilt without resolving it again: every key
        must be there and nothing else (a ``ValueError`` naming the first difference)."""
        d = upgrade_moved_keys(d)
        ppo = dict(_table_of(d, "ppo", source))
        settings = PPOSettings(preset=ppo.pop("preset", None), normalize_advantage_over=ppo.pop("normalize_advantage_over", None),
                               kwargs=ppo)
        config = _rebuild(cls, {**d, "ppo": settings}, source, "")
        if config.to_dict() != d:
            raise UserInputError(f"{source}: not a resolved job config (JobConfig.to_dict() writes it differently)")
        return config

    @classmethod
    def of_job(cls, job_dir: Path | str) -> "JobConfig":
        """The config a job folder ran under: its resolved ``job.toml``."""
        path = Path(job_dir) / JOB_TOML
        return cls.from_resolved(read_toml(path, JOB_TOML), source=str(path))

    def to_dict(self) -> dict[str, Any]:
        """The resolved config as plain TOML-able values (the inverse of :meth:`from_dict`)."""
        d = asdict(self)
        d["ppo"] = {"preset": self.ppo.preset, "normalize_advantage_over": self.ppo.normalize_advantage_over,
                    **self.ppo.kwargs}
        return d

    def with_overrides(self, overrides: dict[str, Any], source: str = "<overrides>") -> "JobConfig":
        """A copy with dotted keys (``"curriculum.delta"``) replaced, validated again.

        The copy starts from the resolved config: defaults that follow the mode or the
        preset are already explicit, so overriding ``mode`` or ``ppo.preset`` here does not
        change them. To vary those, apply the keys to the raw TOML dict before
        :meth:`from_dict`.
        """
        try:
            d = apply_overrides(self.to_dict(), overrides)
        except UserInputError as err:
            raise UserInputError(f"{source}: {err}") from err
        return JobConfig.from_dict(d, source=source)


def _table_of(d: dict[str, Any], key: str, source: str) -> dict[str, Any]:
    if not isinstance(d.get(key), dict):
        raise UserInputError(f"{source}: not a resolved job config (no [{key}] table)")
    return d[key]


@functools.cache
def _typed_fields(cls: Any) -> dict[str, tuple[Field, Any]]:
    """``cls``'s fields by name, each with its type (resolved: the annotations are strings,
    ``from __future__ import annotations``)."""
    hints = get_type_hints(cls)
    return {f.name: (f, hints[f.name]) for f in fields(cls)}


def _rebuild(cls: type, d: dict[str, Any], source: str, prefix: str) -> Any:
    """``cls`` (a dataclass) from exactly its fields, nested dataclasses from their tables."""
    typed = _typed_fields(cls)
    if set(d) != set(typed):
        odd = sorted(set(d) ^ set(typed))
        raise UserInputError(f"{source}: not a resolved job config (key {prefix + odd[0]!r} "
                             f"{'is unknown' if odd[0] in d else 'is missing'})")
    values = {}
    for name, (_, kind) in typed.items():
        value = d[name]
        nested = is_dataclass(kind) and isinstance(value, dict)
        values[name] = _rebuild(kind, value, source, f"{prefix}{name}.") if nested else value
    return cls(**values)


# --- validation ------------------------------------------------------------------------------


_Settings = TypeVar("_Settings")


class _Validator:
    """Checks one job dict; every error names the source, the dotted key and what is allowed.

    The keys, types, ranges and choices come from the settings dataclasses' fields
    (:func:`setting`); by hand are only the rules a single field cannot state: the defaults
    that follow the mode or the preset, the checks across fields, the moved keys and the
    stable-baselines3 keywords of ``[ppo]``.
    """

    def __init__(self, source: str):
        self.source = source

    def fail(self, key: str, problem: str) -> UserInputError:
        return UserInputError(f"{self.source}: key {key!r} {problem}")

    def table(self, d: Any, name: str) -> dict[str, Any]:
        if d is None:
            return {}
        if not isinstance(d, dict):
            raise self.fail(name, f"must be a table, got {type(d).__name__}")
        return d

    def check_keys(self, d: dict[str, Any], allowed: list[str], prefix: str) -> None:
        for key in d:
            if key not in allowed:
                hint = closest(key, allowed)
                did_you_mean = f"; did you mean {hint!r}?" if hint else ""
                raise self.fail(prefix + key, f"is unknown{did_you_mean} (allowed: {', '.join(allowed)})")

    def value(self, d: dict[str, Any], key: str, prefix: str, default: Any, kind: type, *, low=None, high=None,
              low_open=False, high_open=False, choices: tuple | None = None) -> Any:
        """``d[key]`` (or ``default``), checked for type, range and choices."""
        full = prefix + key
        v = d.get(key, default)
        if kind is float:
            if isinstance(v, bool) or not isinstance(v, (int, float)):
                raise self.fail(full, f"must be a number, got {v!r}")
            v = float(v)
            if math.isnan(v):
                raise self.fail(full, "must be a number, got nan")
        elif kind is int:
            if isinstance(v, bool) or not isinstance(v, int):
                raise self.fail(full, f"must be an integer, got {v!r}")
        elif not isinstance(v, kind):
            raise self.fail(full, f"must be a {kind.__name__}, got {v!r}")
        if choices is not None and v not in choices:
            raise self.fail(full, f"= {v!r} is not allowed (allowed: {', '.join(map(repr, choices))})")
        if low is not None and (v <= low if low_open else v < low) or high is not None and (v >= high if high_open else v > high):
            lo = "(" if low_open else "["
            hi = ")" if high_open or high is None else "]"
            raise self.fail(full, f"= {v!r} is out of range {lo}{_fmt(low)}, {_fmt(high)}{hi}")
        return v

    def field_value(self, cls: type, name: str, d: dict[str, Any], prefix: str, defaults: dict[str, Any]) -> Any:
        """Field ``name`` of ``cls`` from its table ``d``, checked against the field's type and
        the range or choices it declares. Its default is the dataclass's, unless ``defaults``
        (dotted keys) resolves it otherwise."""
        f, kind = _typed_fields(cls)[name]
        key = prefix + name
        if key in defaults:
            default = defaults[key]
        elif f.default is MISSING and f.default_factory is not MISSING:
            default = f.default_factory()
        else:
            default = f.default
        return self.value(d, name, prefix, default, kind, **f.metadata)

    def settings(self, cls: type[_Settings], d: dict[str, Any], prefix: str, defaults: dict[str, Any],
                 given: dict[str, Any] | None = None) -> _Settings:
        """``cls`` (a settings dataclass) from its table ``d``: every key one of its fields,
        every field checked (:meth:`field_value`) or, a dataclass itself, built from its own table.
        ``given`` holds the fields already validated by hand."""
        typed = _typed_fields(cast(Hashable, cls))  # a class: hashable (typing's type[T] does not say so)
        self.check_keys(d, list(typed), prefix)
        given = given or {}
        values: dict[str, Any] = {}
        for name, (_, kind) in typed.items():
            if name in given:
                values[name] = given[name]
            elif isinstance(kind, type) and is_dataclass(kind):
                values[name] = self.settings(kind, self.table(d.get(name), prefix + name), f"{prefix}{name}.", defaults)
            else:
                values[name] = self.field_value(cls, name, d, prefix, defaults)
        try:
            return cls(**values)
        except CurriculumError as err:
            # Curriculum checks its own ranges (envs.curriculum), for any caller, not just a
            # job config: its error names the field, which here becomes the dotted key.
            raise self.fail(prefix + err.key, err.problem) from None

    def job(self, d: dict[str, Any]) -> JobConfig:
        d = self.table(d, "<top level>")
        self.check_moved(d)
        self.check_keys(d, list(_typed_fields(JobConfig)), "")  # before the mode's value, as always
        # By hand, first: the mode and the PPO preset decide other fields' defaults (the
        # mode's MODE_DEFAULTS, the preset's n_games), and a job without a name is named
        # after its file. [ppo] and [env] are then checked before the other fields, as
        # they always were, so that a job with several mistakes is told the same first one.
        defaults: dict[str, Any] = {"name": Path(self.source).stem}
        mode = self.field_value(JobConfig, "mode", d, "", defaults)
        defaults.update(MODE_DEFAULTS[mode])
        name = self.field_value(JobConfig, "name", d, "", defaults)
        if not name:
            raise self.fail("name", "must not be empty")
        ppo = self.ppo(self.table(d.get("ppo"), "ppo"), mode)
        defaults["env.n_games"] = PRESETS[ppo.preset]["n_games"]
        env = self.settings(EnvSettings, self.table(d.get("env"), "env"), "env.", defaults)
        config = self.settings(JobConfig, d, "", defaults, given={"name": name, "mode": mode, "env": env, "ppo": ppo})
        # By hand: the rules across fields.
        if config.turn_based.enabled and mode != "2v2":
            raise self.fail("turn_based.enabled", "is a 2v2 setting (teammates take turns); this job's mode is 1v1")
        if mode == "1v1" and env.reward != "common":
            raise self.fail("env.reward", f"= {env.reward!r} is a 2v2 setting; a 1v1 job plays the common reward")
        rollout = config.steps_per_rollout
        if ppo.kwargs["batch_size"] > rollout:
            raise self.fail("ppo.batch_size", f"= {ppo.kwargs['batch_size']} exceeds the rollout's "
                            f"{rollout} samples (env.n_games x ppo.n_steps)")
        return config

    def check_moved(self, d: dict[str, Any]) -> None:
        moved = moved_keys_in(d)
        if moved:
            old, new = moved[0]
            raise self.fail(old, f"has moved: write it as {new!r} (the [{new.split('.')[0]}] table)")

    def ppo(self, d: dict[str, Any], mode: str) -> PPOSettings:
        """[ppo] by hand: beside PPOSettings' own two fields it takes stable-baselines3's
        keywords (PPO_KEYWORDS), laid over the recipe and the preset into ``kwargs``; their
        ranges are SB3's, not settings of this project's."""
        p = "ppo."
        if "tensorboard_log" in d:  # SB3's keyword; the job's learners keep their own loggers
            raise self.fail(p + "tensorboard_log", "is not taken here: set tensorboard = true at the top of the job "
                            "(each job streams to <job>/tensorboard/; tensorboard --logdir RESULTS shows them all)")
        self.check_keys(d, [name for name in _typed_fields(PPOSettings) if name != "kwargs"] + list(PPO_KEYWORDS), p)
        preset = self.field_value(PPOSettings, "preset", d, p, {})
        base = {k: v for k, v in PRESETS[preset].items() if k != "n_games"}
        kwargs: dict[str, Any] = {**RECIPE, **MODE_RECIPE[mode], **base}
        for key, kinds in PPO_KEYWORDS.items():
            if key not in d:
                continue
            kind = kinds[0]
            if key == "policy_kwargs":
                kwargs[key] = self.policy_kwargs(self.table(d[key], p + key))
            elif key in ("n_steps", "batch_size", "n_epochs"):
                kwargs[key] = self.value(d, key, p, None, int, low=1, high=10**7)
            elif key == "sde_sample_freq":
                kwargs[key] = self.value(d, key, p, None, int, low=-1)
            elif kind is float:
                kwargs[key] = self.value(d, key, p, None, float, low=0.0)
            else:
                kwargs[key] = self.value(d, key, p, None, kind)
        scope = self.field_value(PPOSettings, "normalize_advantage_over", d, p, {})
        if kwargs["batch_size"] < 2 and kwargs.get("normalize_advantage", True) and scope == "minibatch":
            raise self.fail("ppo.batch_size", "must be at least 2 when advantages are normalized per minibatch")
        for key in ("gamma", "gae_lambda"):
            if not 0.0 <= kwargs[key] <= 1.0:
                raise self.fail(p + key, f"= {kwargs[key]!r} is out of range [0, 1]")
        if scope == "rollout" and not kwargs.get("normalize_advantage", True):
            raise self.fail(p + "normalize_advantage_over", "= 'rollout' normalizes advantages, "
                            "but ppo.normalize_advantage is false")
        return PPOSettings(preset=preset, kwargs=kwargs, normalize_advantage_over=scope)

    def policy_kwargs(self, d: dict[str, Any]) -> dict[str, Any]:
        p = "ppo.policy_kwargs."
        self.check_keys(d, ["net_arch", "activation_fn", "ortho_init"], p)
        out: dict[str, Any] = {}
        if "net_arch" in d:
            arch = d["net_arch"]
            ok_list = lambda xs: isinstance(xs, list) and all(isinstance(x, int) and not isinstance(x, bool) and x > 0 for x in xs)
            if not (ok_list(arch) or isinstance(arch, dict) and set(arch) <= {"pi", "vf"} and all(ok_list(v) for v in arch.values())):
                raise self.fail(p + "net_arch", f"must be a list of layer sizes or a table {{pi = [...], vf = [...]}}, got {arch!r}")
            out["net_arch"] = arch
        if "activation_fn" in d:
            out["activation_fn"] = self.value(d, "activation_fn", p, None, str, choices=tuple(ACTIVATIONS))
        if "ortho_init" in d:
            out["ortho_init"] = self.value(d, "ortho_init", p, None, bool)
        return out


def _fmt(x: Any) -> str:
    if x is None:
        return "inf"
    return f"{x:g}" if isinstance(x, float) else str(x)


