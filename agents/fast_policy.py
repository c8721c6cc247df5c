"""Sampling from a stable-baselines3 MLP policy without the per-call overhead of its modules.

At the batch sizes of a few games, ``ActorCriticPolicy.forward`` spends most of its time
in Python: a dozen module calls and a ``torch.distributions`` object per step. For the
policies a job builds (``MlpPolicy``: a flatten extractor, separate policy and value
MLPs, ``MultiBinary`` actions) :class:`FastSampler` runs the same tensor operations in
the same order straight on the policy's own parameters, so it returns bit for bit what
``policy(obs)`` and ``policy.get_distribution(obs).get_actions()`` return, and draws the
same random numbers, about three times faster. The parameters are shared, not copied:
every optimizer step and ``load_state_dict`` is seen at once.

Any other policy shape (discrete actions, gSDE, custom extractors) uses SB3's own calls.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn
from stable_baselines3.common.distributions import BernoulliDistribution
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
    """Whether :class:`FastSampler` reproduces this policy exactly."""
    return (
        isinstance(policy.action_dist, BernoulliDistribution)
        and not policy.use_sde
        and policy.share_features_extractor
        and isinstance(policy.features_extractor, FlattenExtractor)
        and isinstance(policy.mlp_extractor, MlpExtractor)
        and all(isinstance(m, nn.Linear) or not list(m.parameters()) for m in
                [*policy.mlp_extractor.policy_net, *policy.mlp_extractor.value_net])
    )


class FastSampler:
    """``policy(obs)`` and the actor's sampling, for a policy that :func:`supports` it."""

    def __init__(self, policy: ActorCriticPolicy):
        if not supports(policy):
            raise ValueError("FastSampler reproduces MlpPolicy with MultiBinary actions only")
        self.policy_layers = _layers(policy.mlp_extractor.policy_net)
        self.value_layers = _layers(policy.mlp_extractor.value_net)
        self.action_net = (policy.action_net.weight, policy.action_net.bias)
        self.value_net = (policy.value_net.weight, policy.value_net.bias)

    def forward(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """(actions, values [N, 1], log-probs [N]) as ``ActorCriticPolicy.forward``."""
        obs = obs.float()
        logits = F.linear(_run(self.policy_layers, obs), *self.action_net)
        values = F.linear(_run(self.value_layers, obs), *self.value_net)
        actions = torch.bernoulli(torch.sigmoid(logits))  # Bernoulli(logits).sample()
        log_probs = -F.binary_cross_entropy_with_logits(logits, actions, reduction="none").sum(dim=1)
        return actions, values, log_probs

    def sample(self, obs: torch.Tensor) -> torch.Tensor:
        """Actions as ``policy.get_distribution(obs).get_actions()`` (the actor alone)."""
        logits = F.linear(_run(self.policy_layers, obs.float()), *self.action_net)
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
