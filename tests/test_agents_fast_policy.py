"""The fast sampler returns bit for bit what the SB3 policy returns, and draws the same randomness."""

from __future__ import annotations

import pytest
import torch
from gymnasium import spaces
from stable_baselines3.common.policies import ActorCriticPolicy

from agents.fast_policy import FastSampler, sampler, supports
from envs.spaces import observation_space

OBS = observation_space(30)  # the learners' (2v2) space


@pytest.mark.parametrize("policy_kwargs", [{}, {"net_arch": {"pi": [32, 16], "vf": [8]}, "activation_fn": torch.nn.ReLU}])
def test_matches_sb3_forward_and_actor(policy_kwargs):
    policy = ActorCriticPolicy(OBS, spaces.MultiBinary(5), lambda _: 3e-4, **policy_kwargs)
    fast = FastSampler(policy)
    obs = torch.randn(64, 30) * 3
    with torch.inference_mode():
        torch.manual_seed(7)
        expected = policy(obs)
        torch.manual_seed(7)
        got = fast.forward(obs)
        for e, g in zip(expected, got):
            assert torch.equal(e, g)
        torch.manual_seed(8)
        expected_actions = policy.get_distribution(obs).get_actions()
        expected_next = torch.rand(3)  # what the generator gives after SB3's draw
        torch.manual_seed(8)
        assert torch.equal(fast.sample(obs), expected_actions)
        assert torch.equal(torch.rand(3), expected_next)  # the same amount of randomness was drawn


def test_sees_parameter_updates():
    policy = ActorCriticPolicy(OBS, spaces.MultiBinary(5), lambda _: 3e-4)
    fast = FastSampler(policy)
    with torch.no_grad():
        policy.action_net.bias.add_(100.0)  # every button pressed
    assert fast.sample(torch.zeros(4, 30)).eq(1).all()


def test_other_policies_fall_back_to_sb3():
    policy = ActorCriticPolicy(OBS, spaces.Discrete(18), lambda _: 3e-4)
    assert not supports(policy)
    with pytest.raises(ValueError):
        FastSampler(policy)
    with torch.inference_mode():
        torch.manual_seed(3)
        expected = policy(torch.zeros(2, 30))
        torch.manual_seed(3)
        got = sampler(policy).forward(torch.zeros(2, 30))
    assert all(torch.equal(e, g) for e, g in zip(expected, got))
