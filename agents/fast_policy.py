"""Sampling from a stable-baselines3 MLP policy without the per-call overhead of its modules.

At the batch sizes of a few games, ``ActorCriticPolicy.forward`` spends most of its time
in Python: a dozen module calls and a ``torch.distributions`` object per step. For the
policies a job builds (``MlpPolicy``: a flatten extractor, separate policy and value
MLPs, ``MultiBinary`` or ``Discrete`` actions) :class:`FastSampler` runs the same layers
straight on the policy's own parameters. The parameters are shared, not copied: every
optimizer step and ``load_state_dict`` is seen at once.

- ``MultiBinary``: the same tensor operations in the same order, so it returns bit for
  bit what ``policy(obs)`` and ``policy.get_distribution(obs).get_actions()`` return and
  draws the same random numbers, about three times faster.
- ``Discrete``: the same values bit for bit, and actions from the same categorical
  distribution, but drawn by inverting its cumulative distribution at one uniform per
  game (:func:`categorical_sample`) instead of ``torch.multinomial``, which costs several
  times more at these sizes (42 against 7 us for 64 games of 18 actions); the log-probs
  are ``log_softmax`` (SB3: ``logits - logsumexp``, equal up to float rounding). So a
  job's discrete actions are not SB3's draws, only draws from SB3's distribution.

Each call writes its results into tensors the sampler keeps, one set per batch size and
method (:class:`_Outputs`), instead of allocating new ones: a training job asks for the
same shapes every step (a rollout's N games, an evaluation's 100), and at these sizes an
allocation costs as much as the arithmetic. The operations are the ones ``F.linear`` and
the activations call (``addmm``, ``tanh_``, ``_softmax``), so the bits are the same as
allocating (``tests/test_agents_fast_policy.py``). The price is a contract: **what a call
returns is overwritten by the next call of the same method with as many rows**; copy it
first to keep it (the rollout buffer and ``write_buttons`` copy).

Any other policy shape (gSDE, custom extractors, other action spaces) uses SB3's own calls.
"""

from __future__ import annotations

import functools
from typing import Callable

import torch
import torch.nn.functional as F
from torch import nn
from stable_baselines3.common.distributions import BernoulliDistribution, CategoricalDistribution
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.common.torch_layers import FlattenExtractor, MlpExtractor

# The out= forms of torch.softmax and torch.log_softmax (which have none): the ATen ops they call.
_softmax_out = torch.ops.aten._softmax.out
_log_softmax_out = torch.ops.aten._log_softmax.out
# Activations with an in-place form of the same kernel; any other runs its module (allocating).
_IN_PLACE: dict[type, Callable[[torch.Tensor], torch.Tensor]] = {
    nn.Tanh: torch.Tensor.tanh_, nn.ReLU: torch.Tensor.relu_, nn.Sigmoid: torch.Tensor.sigmoid_,
}


class _Linear:
    """One ``nn.Linear`` as ``addmm(bias, h, weight.t())``: what ``F.linear`` computes for 2-D inputs."""

    def __init__(self, module: nn.Linear):
        self.weight_t = module.weight.t()  # a view: optimizer steps are seen
        self.bias = module.bias
        self.width = module.out_features

    def __call__(self, h: torch.Tensor, out: torch.Tensor) -> torch.Tensor:
        if self.bias is None:
            return torch.mm(h, self.weight_t, out=out)
        return torch.addmm(self.bias, h, self.weight_t, out=out)


class _MLP:
    """A ``nn.Sequential`` of Linear layers and parameter-free activations, then a head (Linear).

    ``name`` names its outputs in an :class:`_Outputs` (``actor0``, ``actor2``, ...)."""

    def __init__(self, seq: nn.Module, head: nn.Module, name: str):
        # each step a _Linear, or an activation as a function of h (in place where it can be)
        self.steps = [_Linear(m) if isinstance(m, nn.Linear) else _IN_PLACE.get(type(m), m.forward)
                      for m in [*seq.children(), head]]
        self.names = [f"{name}{k}" for k in range(len(self.steps))]

    def __call__(self, h: torch.Tensor, outputs: "_Outputs") -> torch.Tensor:
        for step, name in zip(self.steps, self.names):
            h = step(h, outputs.get(name, (h.shape[0], step.width))) if isinstance(step, _Linear) else step(h)
        return h


class _Outputs:
    """The tensors one method writes its results into, for one batch size."""

    def __init__(self) -> None:
        self.tensors: dict[str, torch.Tensor] = {}

    def get(self, name: str, shape: tuple[int, ...], dtype: torch.dtype = torch.float32) -> torch.Tensor:
        tensor = self.tensors.get(name)
        if tensor is None:
            tensor = self.tensors[name] = torch.empty(shape, dtype=dtype)
        return tensor


def _in_inference_mode(method):
    """Run ``method`` in torch's inference mode, entering it only if the caller has not: a
    rollout or an evaluation enters it once for its whole loop
    (:func:`slimebot.agents.learners.inference`), saving a few microseconds a call."""
    @functools.wraps(method)
    def wrapper(*args, **kwargs):
        if torch.is_inference_mode_enabled():
            return method(*args, **kwargs)
        with torch.inference_mode():
            return method(*args, **kwargs)
    return wrapper


def supports(policy: ActorCriticPolicy) -> bool:
    """Whether :class:`FastSampler` runs this policy (an MLP policy of a job's shape)."""
    return (
        isinstance(policy.action_dist, (BernoulliDistribution, CategoricalDistribution))
        and not policy.use_sde
        and policy.share_features_extractor
        and isinstance(policy.features_extractor, FlattenExtractor)
        and isinstance(policy.mlp_extractor, MlpExtractor)
        and all(isinstance(m, nn.Linear) or not list(m.parameters()) for m in
                [*policy.mlp_extractor.policy_net, *policy.mlp_extractor.value_net])
    )


def categorical_sample(probs: torch.Tensor, outputs: _Outputs | None = None) -> torch.Tensor:
    """One action per row of ``probs`` [N, A]: the first whose cumulative probability exceeds
    a uniform draw (one ``torch.rand`` per row, from torch's global generator).

    Returns a view [N] of an int64 tensor in ``outputs`` (new tensors without)."""
    outputs = outputs or _Outputs()
    n, a = probs.shape
    cdf = torch.cumsum(probs, dim=1, out=outputs.get("cdf", (n, a)))
    u = outputs.get("u", (n, 1), probs.dtype).uniform_()  # torch.rand(n, 1)
    index = torch.searchsorted(cdf, u, right=True, out=outputs.get("index", (n, 1), torch.int64))
    # The last cumulative sum may round below 1; a draw above it takes the last action.
    return index.clamp_(max=a - 1).squeeze(1)


class FastSampler:
    """``policy(obs)`` and the actor's sampling, for a policy that :func:`supports` it.

    Both methods run in inference mode and return tensors that the next call of the same
    method with as many rows overwrites (the module's docstring says why)."""

    def __init__(self, policy: ActorCriticPolicy):
        if not supports(policy):
            raise ValueError("FastSampler runs MlpPolicy with MultiBinary or Discrete actions only")
        self.discrete = isinstance(policy.action_dist, CategoricalDistribution)
        self.actor = _MLP(policy.mlp_extractor.policy_net, policy.action_net, "actor")
        self.critic = _MLP(policy.mlp_extractor.value_net, policy.value_net, "critic")
        self._outputs: dict[tuple[str, int], _Outputs] = {}

    def _outputs_for(self, method: str, n: int) -> _Outputs:
        outputs = self._outputs.get((method, n))
        if outputs is None:
            outputs = self._outputs[(method, n)] = _Outputs()
        return outputs

    @_in_inference_mode
    def forward(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """(actions, values [N, 1], log-probs [N]) as ``ActorCriticPolicy.forward``."""
        obs = obs.float()
        n = obs.shape[0]
        outputs = self._outputs_for("forward", n)
        logits = self.actor(obs, outputs)
        values = self.critic(obs, outputs)
        if self.discrete:
            log_p = _log_softmax_out(logits, 1, False, out=outputs.get("log_p", logits.shape))
            probs = torch.exp(log_p, out=outputs.get("probs", logits.shape))
            actions = categorical_sample(probs, outputs)
            log_probs = torch.gather(log_p, 1, actions.unsqueeze(1), out=outputs.get("log_prob", (n, 1)))
            return actions, values, log_probs.squeeze(1)
        probs = torch.sigmoid(logits, out=outputs.get("probs", logits.shape))
        actions = torch.bernoulli(probs, out=outputs.get("actions", logits.shape))  # Bernoulli(logits).sample()
        log_probs = -F.binary_cross_entropy_with_logits(logits, actions, reduction="none").sum(dim=1)
        return actions, values, log_probs

    @_in_inference_mode
    def sample(self, obs: torch.Tensor) -> torch.Tensor:
        """Actions from ``policy.get_distribution(obs)`` (the actor alone)."""
        obs = obs.float()
        outputs = self._outputs_for("sample", obs.shape[0])
        logits = self.actor(obs, outputs)
        if self.discrete:
            return categorical_sample(_softmax_out(logits, 1, False, out=outputs.get("probs", logits.shape)), outputs)
        probs = torch.sigmoid(logits, out=outputs.get("probs", logits.shape))
        return torch.bernoulli(probs, out=outputs.get("actions", logits.shape))


def sampler(policy: ActorCriticPolicy):
    """A FastSampler if the policy allows, else an object with the same two methods on SB3's calls."""
    return FastSampler(policy) if supports(policy) else _SB3Sampler(policy)


class _SB3Sampler:
    def __init__(self, policy: ActorCriticPolicy):
        self.policy = policy

    @_in_inference_mode
    def forward(self, obs: torch.Tensor):
        return self.policy(obs)

    @_in_inference_mode
    def sample(self, obs: torch.Tensor) -> torch.Tensor:
        return self.policy.get_distribution(obs).get_actions()
