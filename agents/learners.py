"""The learner seam: every stable-baselines3 call the trainer makes, behind one small interface.

A job has one learning agent (1v1: ``learner``) or two (2v2: ``teammate-1``,
``teammate-2``). The job (:mod:`slimebot.agents.job`), the rollout
(:mod:`slimebot.agents.rollout`), the evaluation (:mod:`slimebot.agents.evaluation`), the
champion store and the live view speak to each through :class:`Learner` (a protocol of
two attributes, a property and fourteen methods) and never touch stable-baselines3
themselves: what an algorithm is (its model, buffer, update, logger, saved files) stays in
this module, so that a second one is written here and nowhere else in the trainer.
:class:`PPOLearner` is the one implementation today.

:class:`PPOLearner` wraps a full stable-baselines3 PPO (policy, optimizer, rollout
buffer, logger) whose buffer the job fills itself from the batched games, then updates
with ``PPO.train()``. The PPO never owns an env: several learners share the same games in
lockstep, which SB3's ``collect_rollouts`` cannot do, and resuming bit for bit needs the
games' state in the job's hands. The update is SB3's ``PPO.train`` computed by
:class:`slimebot.agents.fast_ppo.FastUpdate` (the same loss, samples and optimizer, in a few
large tensor operations) where the policy allows, and the policy's forward pass is
:func:`slimebot.agents.fast_policy.sampler`'s: those two modules are this learner's own
parts (SB3's update and forward pass rewritten) and no other module of the package imports them.

The opposing seats are played by an :class:`Opponent`: random buttons before the first
champion, then the champion's frozen policies (:meth:`Learner.frozen_policy`), each one
forward pass over all games.

A second algorithm (SB3's A2C, say) is a second class here that implements
:class:`Learner`, built by :func:`make_learners` when the job's config names it
(``docs/design.md``, "The learner seam").
"""

from __future__ import annotations

import io
import sys
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, ContextManager, Mapping, NamedTuple, Protocol, Sequence

import numpy as np
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.logger import KVWriter, Logger
from stable_baselines3.common.policies import ActorCriticPolicy

from slimebot.agents import fast_ppo
from slimebot.agents.kernels import update as kernel_update
from slimebot.agents.config import ACTIVATIONS, JobConfig
from slimebot.agents.fast_policy import sampler
from slimebot.agents.kernels.networks import Networks, supports as kernels_support
from slimebot.envs.actions import random_buttons, write_buttons
from slimebot.envs.adapter_common import action_space, observation_space
from slimebot.envs.core import stream_keys
from slimebot.runlog.format import AGENT_NAMES

# Argument validation of torch.distributions costs more than the sampling itself at these
# batch sizes; the values are SB3's own, so checking them on every step buys nothing.
torch.distributions.Distribution.set_default_validate_args(False)


def _leave_dynamo_unimported() -> None:
    """Mark ``torch.optim.Optimizer``'s methods as already kept out of ``torch.compile``.

    torch wraps them (``add_param_group``, ``zero_grad``, ``state_dict``, ``load_state_dict``)
    with ``torch._compile._disable_dynamo``, which imports ``torch._dynamo`` at the first call
    only to keep them out of ``torch.compile``'s tracing: about 2 s of CPU on a 2-core EPYC, a
    quarter of the start of every worker and every Dask job's process, paid by each new PPO.
    Nothing here runs ``torch.compile``, so each wrapper is handed the function itself as its
    excluded form (the attribute it caches that in) and dynamo is never imported. Under a
    user's own ``torch.compile`` dynamo would trace these methods instead of skipping them:
    slower to compile, the same arithmetic. A torch that caches under another name ignores
    the mark and imports dynamo as before (``tests/test_agents_learners.py`` would say so).
    """
    if "torch._dynamo" in sys.modules:   # imported already: nothing to save, nothing to change
        return
    for attribute in vars(torch.optim.Optimizer).values():
        wrapped, code = getattr(attribute, "__wrapped__", None), getattr(attribute, "__code__", None)
        if wrapped is not None and code is not None and code.co_filename == torch._compile.__file__:
            setattr(wrapped, "__dynamo_disable", wrapped)


_leave_dynamo_unimported()

# The compiled learner's sampling streams (counter-based, slimebot.agents.kernels.play) get
# seeds far from the games' (seed * TRAIN_SEED_STRIDE + i) and the evaluations'.
STREAM_SEED_OFFSET = 1 << 62


def sampling_stream(seed: int, index: int) -> np.ndarray:
    """A fresh counter-based stream [key, next draw] (uint64), stream ``index`` of a job seeded ``seed``."""
    return np.array([stream_keys(np.array([STREAM_SEED_OFFSET + 8 * seed + index]))[0], 0], dtype=np.uint64)


# SB3 logger keys that depend on the wall clock: logged under the payload's "wall" key.
WALL_KEYS = ("time/fps", "time/time_elapsed")

# A frozen policy: an opponent's seat (a champion), inference only. SB3's policy class is
# what a champion's file holds; the job keeps its ``state_dict()`` in checkpoints.
FrozenPolicy = ActorCriticPolicy
# A log output: called with the values one update logged, the outputs each key is kept
# from (SB3's ``exclude``, e.g. ``("tensorboard",)``) and the step (slimebot.agents.live's).
LogOutput = Callable[[dict[str, Any], dict[str, Any], int], None]


class Sampled(NamedTuple):
    """One step's sampled actions for all games, with what the buffer keeps beside them.

    The arrays may be the sampler's own (:mod:`slimebot.agents.fast_policy`): the learner's
    next :meth:`Learner.act` overwrites them, so :meth:`Learner.store` copies them."""

    actions: np.ndarray  # [N, ...] as the policy returns them (write_buttons makes buttons)
    values: torch.Tensor  # [N, 1] the critic's values
    log_probs: torch.Tensor  # [N] the actions' log-probabilities


class RolloutArrays(NamedTuple):
    """One learner's part of a compiled rollout, shaped as SB3's RolloutBuffer holds it:
    [T, N, ...] (T steps of N games)."""

    observations: np.ndarray
    actions: np.ndarray
    rewards: np.ndarray
    episode_starts: np.ndarray
    values: np.ndarray
    log_probs: np.ndarray
    advantages: np.ndarray
    returns: np.ndarray


@dataclass
class Update:
    """What one update logged: ``values`` go into ``/ppo/update``, ``wall`` under its ``"wall"`` key."""

    values: dict[str, Any]
    wall: dict[str, Any]


class Learner(Protocol):
    """One learning agent, as the job, the rollout and the evaluation use it.

    A rollout calls :meth:`start_rollout`, then per step :meth:`act`, :meth:`bootstrap`
    (games cut by the time limit) and :meth:`store`, then :meth:`end_rollout`; the job
    then calls :meth:`train`. The order matters for resuming bit for bit: every random
    draw (actions, minibatches) comes from the generators the job seeds and checkpoints.
    """

    name: str  # runlog.format.AGENT_NAMES: learner, or teammate-1 / teammate-2
    seat: int  # the seat it plays in every game (0, and 1 in 2v2)
    # The policy's networks for the compiled rollout and evaluation (kept current with every
    # update and load), or None where the kernels do not serve the policy: then the torch path.
    networks: Networks | None
    stream: np.ndarray  # the compiled path's sampling stream [key, next draw] (uint64, checkpointed)

    @property
    def gamma(self) -> float:
        """The discount (the compiled rollout computes the returns and advantages)."""

    @property
    def gae_lambda(self) -> float:
        """GAE's lambda."""

    def start_rollout(self) -> None:
        """Empty the rollout buffer and put the policy in inference mode."""

    def act(self, obs: np.ndarray) -> Sampled:
        """Sample actions for all games from this seat's observations [N, obs_dim]."""

    def bootstrap(self, final_obs: np.ndarray) -> np.ndarray:
        """What a time-limit cut adds to the last reward: gamma times the final observations' values."""

    def store(self, obs: np.ndarray, sampled: Sampled, reward: np.ndarray, episode_starts: np.ndarray) -> None:
        """Add one step of all games to the rollout buffer."""

    def end_rollout(self, last_obs: np.ndarray, dones: np.ndarray) -> None:
        """Compute the returns and advantages of the filled buffer (bootstrapped from ``last_obs``)."""

    def store_rollout(self, rollout: "RolloutArrays") -> None:
        """Fill the rollout buffer at once from a compiled rollout (returns and advantages computed)."""

    def train(self, steps_done: int, total_steps: int, records: Mapping[str, Any] | None = None) -> Update:
        """One update on the filled buffer, after logging ``records`` (the job's own values)."""

    @property
    def trains_beside_others(self) -> bool:
        """Whether :meth:`train` may run in a thread beside other learners' once :meth:`draw_update`
        has made its draws: the compiled update (it releases the GIL) without target_kl."""

    def draw_update(self) -> None:
        """Make the next :meth:`train`'s draws from numpy's global generator now (where
        :attr:`trains_beside_others`): learners drawing in turn, then training together, draw
        as they would training one after another."""

    def start_evaluation(self) -> None:
        """Put the policy in inference mode (before :meth:`sample`)."""

    def sample(self, obs: np.ndarray) -> np.ndarray:
        """Sample actions for all games (the actor alone: evaluation); the next call may overwrite them."""

    def frozen_policy(self, state: dict[str, Any] | None = None) -> FrozenPolicy:
        """An inference-only copy of the policy (a champion), with ``state`` loaded into it if given."""

    @property
    def steps_done(self) -> int:
        """The environment steps the model counts (saved with it)."""

    @steps_done.setter
    def steps_done(self, steps: int) -> None: ...

    def save(self, path: Path) -> None:
        """Write the model file (a ``.zip`` that stable-baselines3 loads)."""

    def load_policy(self, model_zip: Path) -> None:
        """Load a saved model's policy parameters (of the same architecture) into this learner."""

    def add_log_output(self, write: LogOutput) -> None:
        """Also send every update's logged values to ``write``."""

    def get_state(self) -> dict[str, Any]:
        """What a checkpoint needs of this learner (picklable; the buffer is refilled each rollout)."""

    def set_state(self, state: dict[str, Any]) -> None:
        """Restore what :meth:`get_state` returned."""


class _CaptureFormat(KVWriter):
    """An SB3 logger output that keeps the last dumped values (for ``/ppo/update``)."""

    def __init__(self) -> None:
        self.values: dict[str, Any] = {}

    def write(self, key_values: dict[str, Any], key_excluded: dict[str, Any], step: int = 0) -> None:
        self.values = {k: _plain(v) for k, v in key_values.items()}


class _CallOutput(KVWriter):
    """An SB3 logger output that hands each dump to a :data:`LogOutput` function."""

    def __init__(self, write: LogOutput) -> None:
        self.write_fn = write

    def write(self, key_values: dict[str, Any], key_excluded: dict[str, Any], step: int = 0) -> None:
        self.write_fn(key_values, key_excluded, step)

    def close(self) -> None:
        """Nothing to close: the function's owner closes what it writes to (``TensorBoardStream.close``)."""


def _plain(v: Any) -> Any:
    """A JSON-able Python value from the numpy/torch scalars SB3 records."""
    if isinstance(v, (np.generic, np.ndarray)):
        return v.item() if np.ndim(v) == 0 else np.asarray(v).tolist()
    if isinstance(v, torch.Tensor):
        return v.item() if v.ndim == 0 else v.tolist()
    return v


def _policy_kwargs(raw: dict[str, Any]) -> dict[str, Any]:
    """The TOML policy_kwargs as SB3 wants them (activation names to torch classes).

    The optimizer is SB3's (Adam, eps 1e-5) in its fused form: the same algorithm in one
    kernel per step instead of one per parameter, a fifth off every PPO update on CPU.
    """
    kwargs = {"optimizer_kwargs": {"eps": 1e-5, "fused": True}, **raw}
    if "activation_fn" in kwargs:
        kwargs["activation_fn"] = getattr(torch.nn, ACTIVATIONS[kwargs["activation_fn"]])
    return kwargs


@dataclass
class PPOLearner:
    """A :class:`Learner` on stable-baselines3's PPO: its name, its seat, the PPO and that PPO's logger capture.

    ``ppo`` is SB3's own object, for tests and tools that look inside it; the rest of the
    trainer goes through the :class:`Learner` methods.
    """

    name: str
    seat: int
    ppo: PPO
    capture: _CaptureFormat = field(default_factory=_CaptureFormat, repr=False)
    normalize_advantage_over_rollout: bool = False  # PPO1's normalization (ppo.normalize_advantage_over)
    stream: np.ndarray = field(default_factory=lambda: sampling_stream(0, 0))

    def __post_init__(self) -> None:
        self.sampler = sampler(self.ppo.policy)  # policy(obs), minus SB3's per-call overhead
        # ppo.train() compiled (the same bits on every CPU), else in torch minus SB3's
        # per-minibatch overhead, else SB3's own
        if kernel_update.supports(self.ppo):
            self.update: kernel_update.CompiledUpdate | fast_ppo.FastUpdate | None = kernel_update.CompiledUpdate(self.ppo)
        else:
            self.update = fast_ppo.FastUpdate(self.ppo) if fast_ppo.supports(self.ppo) else None
        self.networks = Networks.of(self.ppo.policy) if kernels_support(self.ppo.policy) else None

    @property
    def policy(self) -> ActorCriticPolicy:
        return self.ppo.policy

    @property
    def gamma(self) -> float:
        return float(self.ppo.gamma)

    @property
    def gae_lambda(self) -> float:
        return float(self.ppo.gae_lambda)

    # --- the rollout ----------------------------------------------------------------
    def start_rollout(self) -> None:
        self.ppo.policy.set_training_mode(False)
        self.ppo.rollout_buffer.reset()

    def act(self, obs: np.ndarray) -> Sampled:
        actions, values, log_probs = self.sampler.forward(torch.from_numpy(obs))
        return Sampled(actions.numpy(), values, log_probs)

    def value(self, obs: np.ndarray) -> torch.Tensor:
        """The critic's values [N] of observations [N, obs_dim]."""
        with torch.inference_mode():
            return self.ppo.policy.predict_values(torch.as_tensor(obs)).flatten()

    def bootstrap(self, final_obs: np.ndarray) -> np.ndarray:
        return self.ppo.gamma * self.value(final_obs).numpy()

    def store(self, obs: np.ndarray, sampled: Sampled, reward: np.ndarray, episode_starts: np.ndarray) -> None:
        self.ppo.rollout_buffer.add(obs, sampled.actions, reward, episode_starts, sampled.values, sampled.log_probs)

    def end_rollout(self, last_obs: np.ndarray, dones: np.ndarray) -> None:
        last_values = self.value(last_obs)
        self.ppo.rollout_buffer.compute_returns_and_advantage(last_values=last_values, dones=dones)

    def store_rollout(self, rollout: RolloutArrays) -> None:
        buffer = self.ppo.rollout_buffer
        buffer.reset()
        for name, values in rollout._asdict().items():
            getattr(buffer, name)[...] = values.reshape(getattr(buffer, name).shape)
        buffer.pos, buffer.full = buffer.buffer_size, True

    # --- the update -----------------------------------------------------------------
    def train(self, steps_done: int, total_steps: int, records: Mapping[str, Any] | None = None) -> Update:
        """One PPO update on the filled buffer; returns what the SB3 logger dumped.

        ``records`` are logged first (``rollout/ep_len_mean`` and the others the job
        keeps), then the update sets SB3's step count and progress as ``learn`` would.
        """
        for key, value in (records or {}).items():
            self.ppo.logger.record(key, value)
        self.ppo.num_timesteps = steps_done
        self.ppo._current_progress_remaining = max(0.0, 1.0 - steps_done / total_steps)
        if self.normalize_advantage_over_rollout:
            # Once over the whole rollout, as PPO1 does, after the returns (advantages +
            # values) were taken; SB3's own per-minibatch step is off for this learner.
            buffer = self.ppo.rollout_buffer
            buffer.advantages = (buffer.advantages - buffer.advantages.mean()) / (buffer.advantages.std() + 1e-8)
        if self.update is not None:
            self.update.train()
        else:
            self.ppo.train()
        self._refresh_networks()
        self.ppo.logger.record("time/total_timesteps", steps_done)
        self.ppo.logger.dump(step=steps_done)
        values = dict(self.capture.values)
        wall = {k: values.pop(k) for k in WALL_KEYS if k in values}
        return Update(values=values, wall=wall)

    @property
    def trains_beside_others(self) -> bool:
        return isinstance(self.update, kernel_update.CompiledUpdate) and self.ppo.target_kl is None

    def draw_update(self) -> None:
        assert isinstance(self.update, kernel_update.CompiledUpdate), "draw_update needs trains_beside_others"
        self.update.draw()

    # --- evaluation and self-play ---------------------------------------------------
    def start_evaluation(self) -> None:
        self.ppo.policy.set_training_mode(False)

    def sample(self, obs: np.ndarray) -> np.ndarray:
        return self.sampler.sample(torch.from_numpy(obs)).numpy()

    def frozen_policy(self, state: dict[str, Any] | None = None) -> FrozenPolicy:
        frozen = _frozen_copy(self.ppo.policy)
        if state is not None:
            frozen.load_state_dict(state)
        return frozen

    # --- files and checkpoints ------------------------------------------------------
    @property
    def steps_done(self) -> int:
        return int(self.ppo.num_timesteps)

    @steps_done.setter
    def steps_done(self, steps: int) -> None:
        self.ppo.num_timesteps = steps

    def save(self, path: Path) -> None:
        self.ppo.save(path)

    def load_policy(self, model_zip: Path) -> None:
        with zipfile.ZipFile(model_zip) as archive:
            state = torch.load(io.BytesIO(archive.read("policy.pth")), map_location="cpu", weights_only=True)
        self.ppo.policy.load_state_dict(state)
        self._refresh_networks()

    def _refresh_networks(self) -> None:
        if self.networks is not None:
            self.networks.refresh(self.ppo.policy)

    def add_log_output(self, write: LogOutput) -> None:
        self.ppo.logger.output_formats.append(_CallOutput(write))

    def get_state(self) -> dict[str, Any]:
        logger = self.ppo.logger
        return {
            "policy": self.ppo.policy.state_dict(),
            "optimizer": self.ppo.policy.optimizer.state_dict(),
            "n_updates": self.ppo._n_updates,
            "num_timesteps": self.ppo.num_timesteps,
            "logger": {"name_to_value": dict(logger.name_to_value), "name_to_count": dict(logger.name_to_count),
                       "name_to_excluded": dict(logger.name_to_excluded)},
            "stream": self.stream.copy(),
        }

    def set_state(self, state: dict[str, Any]) -> None:
        self.ppo.policy.load_state_dict(state["policy"])
        self.ppo.policy.optimizer.load_state_dict(state["optimizer"])
        self.ppo._n_updates = int(state["n_updates"])
        self.ppo.num_timesteps = int(state["num_timesteps"])
        logger = self.ppo.logger
        for name in ("name_to_value", "name_to_count", "name_to_excluded"):
            getattr(logger, name).clear()
            getattr(logger, name).update(state["logger"][name])
        self.stream[:] = state["stream"]
        self._refresh_networks()


def make_learners(config: JobConfig, obs_dim: int) -> list[PPOLearner]:
    """The job's learning agents, seated 0 (and 1 in 2v2) on the right side.

    Call with the global torch and numpy generators seeded: each PPO's initial weights
    come from them, so the two teammates start different.
    """
    learners = []
    over_rollout = config.ppo.normalize_advantage_over == "rollout"
    kwargs = {k: v for k, v in config.ppo.kwargs.items() if k != "policy_kwargs"}
    if over_rollout:
        kwargs["normalize_advantage"] = False  # the learner normalizes the whole rollout instead
    for seat, name in enumerate(AGENT_NAMES[config.mode]):
        ppo = PPO(
            "MlpPolicy", None,  # type: ignore[arg-type]  # no env: SB3 allows it before _setup_model; its annotation does not
            policy_kwargs=_policy_kwargs(config.ppo.kwargs.get("policy_kwargs", {})),
            device="cpu", seed=None, _init_setup_model=False, **kwargs,
        )
        # What PPO would take from an env, the envs' own spaces: PPO.load(..., env=) compares
        # them, so a saved model loads with gym.make(ENV_ID) or SlimeVolleyVecEnv. Then the
        # model is built as PPO.load builds it.
        ppo.observation_space = observation_space(obs_dim)
        ppo.action_space = action_space(config.env.action_space)
        ppo.n_envs = config.env.n_games
        ppo._setup_model()
        capture = _CaptureFormat()
        ppo.set_logger(Logger(folder=None, output_formats=[capture]))
        learners.append(PPOLearner(name=name, seat=seat, ppo=ppo, capture=capture,
                                   normalize_advantage_over_rollout=over_rollout,
                                   stream=sampling_stream(config.seed, seat)))
    return learners


def load_learner(path: Path | str, name: str, seat: int) -> PPOLearner:
    """A saved model (a job's ``final/`` or a champion's ``.zip``) as a learner, to evaluate it
    (``slimebot eval``: :meth:`Learner.sample`, :meth:`Learner.frozen_policy`)."""
    return PPOLearner(name=name, seat=seat, ppo=PPO.load(path, device="cpu"))


def _frozen_copy(policy: ActorCriticPolicy) -> ActorCriticPolicy:
    """An inference-only copy of a policy (a champion): no gradients, no optimizer.

    Built as SB3's ``load`` builds a policy, from its constructor parameters, under a
    forked torch generator so that the throw-away initial weights draw nothing from the
    job's random stream; then the weights are copied in.
    """
    with torch.random.fork_rng(devices=[]):
        frozen = type(policy)(**policy._get_constructor_parameters())
    frozen.load_state_dict(policy.state_dict())
    frozen.optimizer = None  # type: ignore[assignment]  # a frozen policy is never trained: no Adam state to carry
    frozen.set_training_mode(False)
    for p in frozen.parameters():
        p.requires_grad_(False)
    return frozen


def inference() -> ContextManager[None]:
    """The context a rollout's or an evaluation's loop runs in: torch's inference mode, entered
    once for the loop instead of in each forward pass (a few microseconds each, two or more
    a step). The learners' and the opponent's calls run in it either way."""
    return torch.inference_mode()


class Opponent:
    """Plays the opposing seats of every game: random buttons, or the champion's policies.

    ``policies`` is None before the first champion; otherwise one frozen policy per
    opposing seat, in seat order (the copy of teammate-k plays the opposing team's k-th
    seat). Each policy costs one forward pass over all games per step.
    """

    def __init__(self, action_space_name: str, rng: np.random.Generator, policies: Sequence[FrozenPolicy] | None = None,
                 stream: np.ndarray | None = None):
        self.action_space_name = action_space_name
        self.rng = rng  # the torch path's random buttons
        self.stream = sampling_stream(0, 7) if stream is None else stream  # the compiled path's draws
        self.policies = policies

    @property
    def policies(self) -> list[FrozenPolicy] | None:
        return self._policies

    @policies.setter
    def policies(self, policies: Sequence[FrozenPolicy] | None) -> None:
        self._policies = list(policies) if policies is not None else None
        self._samplers = None if self._policies is None else [sampler(p) for p in self._policies]
        # the champions' networks for the compiled path (None if random, or a policy it does not serve)
        self.networks = None
        if self._policies is not None and all(kernels_support(p) for p in self._policies):
            self.networks = [Networks.of(p) for p in self._policies]

    @property
    def compiled(self) -> bool:
        """Whether the compiled path can play these seats (random buttons, or champions it serves)."""
        return self._policies is None or self.networks is not None

    def play(self, obs: np.ndarray, seats: Sequence[int], buttons: np.ndarray) -> None:
        """Write the buttons [N, seat, 5] of ``seats`` (the opposing seats, in order) into
        ``buttons`` [N, P, 5], from the games' observations [N, P, obs_dim]."""
        if self._samplers is None:
            buttons[:, seats] = random_buttons(self.rng, (obs.shape[0], len(seats)))
            return
        for policy, seat in zip(self._samplers, seats):
            write_buttons(policy.sample(torch.from_numpy(obs[:, seat])).numpy(), self.action_space_name, buttons[:, seat])
