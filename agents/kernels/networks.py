"""A stable-baselines3 policy's two networks packed for the kernels, and which policies the kernels serve."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from stable_baselines3.common.distributions import CategoricalDistribution
from stable_baselines3.common.policies import ActorCriticPolicy
from torch import nn

from slimebot.agents.fast_policy import supports as sampler_supports
from slimebot.agents.kernels import mlp


def supports(policy: ActorCriticPolicy) -> bool:
    """Whether the kernels run this policy: an MLP policy of a job's shape (separate actor and
    critic, a flatten extractor, Discrete or MultiBinary actions, no gSDE) with tanh or ReLU layers."""
    if not sampler_supports(policy):
        return False
    layers = [*policy.mlp_extractor.policy_net, *policy.mlp_extractor.value_net]
    return all(isinstance(m, nn.Linear) or type(m) in mlp.ACTIVATION_CODES for m in layers) and \
        len({type(m) for m in layers if not isinstance(m, nn.Linear)}) <= 1


@dataclass
class Networks:
    """The actor (to the action head) and the critic (to the value) as flat float32 arrays."""

    actor: np.ndarray
    actor_dims: np.ndarray
    critic: np.ndarray
    critic_dims: np.ndarray
    act: int  # mlp.TANH or mlp.RELU
    discrete: bool  # Discrete actions (else MultiBinary)

    @classmethod
    def of(cls, policy: ActorCriticPolicy) -> "Networks":
        if not supports(policy):
            raise ValueError("the compiled learner runs MlpPolicy with tanh or ReLU layers and Discrete or "
                             "MultiBinary actions only")
        actor, critic = _layers(policy)
        extractor = policy.mlp_extractor
        hidden = extractor.policy_net if len(extractor.policy_net) else extractor.value_net
        return cls(mlp.pack(actor), mlp.dims_of(actor), mlp.pack(critic), mlp.dims_of(critic),
                   mlp.activation_code(hidden), isinstance(policy.action_dist, CategoricalDistribution))

    def refresh(self, policy: ActorCriticPolicy) -> None:
        """Copy the policy's current parameters in (after an update or a load)."""
        actor, critic = _layers(policy)
        mlp.pack(actor, out=self.actor)
        mlp.pack(critic, out=self.critic)


def _layers(policy: ActorCriticPolicy) -> tuple[list[nn.Linear], list[nn.Linear]]:
    extractor = policy.mlp_extractor
    return (mlp.linear_layers(extractor.policy_net, policy.action_net),
            mlp.linear_layers(extractor.value_net, policy.value_net))
