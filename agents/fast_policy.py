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

Any other policy shape (gSDE, custom extractors, other action spaces) uses SB3's own calls.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn
from stable_baselines3.common.distributions import BernoulliDistribution, CategoricalDistribution
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.common.torch_layers import FlattenExtractor, MlpExtractor


def _layers(seq: nn.Sequential) -> list:
    """(weight, bias) for each Linear, the module itself for each activation."""
    return [(m.weight, m.bias) if isinstance(m, nn.Linear) else m for m in seq]


def _run(layers: list, h: torch.Tensor) -> torch.Tensor:
    for layer in layers:
        h = F.linear(h, *layer) if isinstance(layer, tuple) else layer.forward(h)
    return h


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


def categorical_sample(probs: torch.Tensor) -> torch.Tensor:
    """One action per row of ``probs`` [N, A]: the first whose cumulative probability exceeds
    a uniform draw (one ``torch.rand`` per row, from torch's global generator)."""
    cdf = probs.cumsum(dim=1)
    u = torch.rand(probs.shape[0], 1, dtype=probs.dtype)
    # The last cumulative sum may round below 1; a draw above it takes the last action.
    return torch.searchsorted(cdf, u, right=True).clamp_(max=probs.shape[1] - 1).squeeze(1)


class FastSampler:
    """``policy(obs)`` and the actor's sampling, for a policy that :func:`supports` it."""

    def __init__(self, policy: ActorCriticPolicy):
        if not supports(policy):
            raise ValueError("FastSampler runs MlpPolicy with MultiBinary or Discrete actions only")
        self.discrete = isinstance(policy.action_dist, CategoricalDistribution)
        self.policy_layers = _layers(policy.mlp_extractor.policy_net)
        self.value_layers = _layers(policy.mlp_extractor.value_net)
        self.action_net = (policy.action_net.weight, policy.action_net.bias)
        self.value_net = (policy.value_net.weight, policy.value_net.bias)

    def forward(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """(actions, values [N, 1], log-probs [N]) as ``ActorCriticPolicy.forward``."""
        obs = obs.float()
        logits = F.linear(_run(self.policy_layers, obs), *self.action_net)
        values = F.linear(_run(self.value_layers, obs), *self.value_net)
        if self.discrete:
            log_p = torch.log_softmax(logits, dim=1)
            actions = categorical_sample(log_p.exp())
            return actions, values, log_p.gather(1, actions.unsqueeze(1)).squeeze(1)
        actions = torch.bernoulli(torch.sigmoid(logits))  # Bernoulli(logits).sample()
        log_probs = -F.binary_cross_entropy_with_logits(logits, actions, reduction="none").sum(dim=1)
        return actions, values, log_probs

    def sample(self, obs: torch.Tensor) -> torch.Tensor:
        """Actions from ``policy.get_distribution(obs)`` (the actor alone)."""
        logits = F.linear(_run(self.policy_layers, obs.float()), *self.action_net)
        if self.discrete:
            return categorical_sample(torch.softmax(logits, dim=1))
        return torch.bernoulli(torch.sigmoid(logits))


def sampler(policy: ActorCriticPolicy):
    """A FastSampler if the policy allows, else an object with the same two methods on SB3's calls."""
    return FastSampler(policy) if supports(policy) else _SB3Sampler(policy)


class _SB3Sampler:
    def __init__(self, policy: ActorCriticPolicy):
        self.policy = policy

    def forward(self, obs: torch.Tensor):
        return self.policy(obs)

    def sample(self, obs: torch.Tensor) -> torch.Tensor:
        return self.policy.get_distribution(obs).get_actions()
