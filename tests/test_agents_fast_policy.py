"""The fast sampler returns what the SB3 policy returns: MultiBinary bit for bit, drawing the same
randomness; Discrete the same values and the same distribution, drawn by its inverse CDF."""

from __future__ import annotations

import pytest
import torch
from gymnasium import spaces
from stable_baselines3.common.policies import ActorCriticPolicy

import numpy as np

from slimebot.agents.fast_policy import FastSampler, categorical_sample, sampler, supports
from slimebot.envs.adapter_common import observation_space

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


@pytest.mark.parametrize("policy_kwargs", [{}, {"net_arch": {"pi": [32, 16], "vf": [8]}, "activation_fn": torch.nn.ReLU}])
def test_discrete_values_and_log_probs_are_sb3s(policy_kwargs):
    policy = ActorCriticPolicy(OBS, spaces.Discrete(18), lambda _: 3e-4, **policy_kwargs)
    fast = FastSampler(policy)
    obs = torch.randn(64, 30) * 3
    with torch.inference_mode():
        torch.manual_seed(7)
        actions, values, log_probs = fast.forward(obs)
        expected_values, expected_log_probs, _ = policy.evaluate_actions(obs, actions)
        assert torch.equal(values, expected_values)
        assert torch.allclose(log_probs, expected_log_probs, rtol=1e-6, atol=1e-6)  # log_softmax vs logits - logsumexp
        assert actions.dtype == torch.int64 and actions.shape == (64,)
        torch.manual_seed(7)
        torch.rand(64, 1)  # one uniform per game, nothing else
        after = torch.rand(3)
        torch.manual_seed(7)
        fast.sample(obs)
        assert torch.equal(torch.rand(3), after)


def test_categorical_sample_follows_the_probabilities():
    """200,000 draws of a fixed distribution (seeded): the frequencies within 4 standard errors."""
    probs = torch.tensor([0.5, 0.25, 0.125, 0.0, 0.0625, 0.0625])
    torch.manual_seed(0)
    draws = categorical_sample(probs.expand(200_000, -1).contiguous())
    freq = np.bincount(draws.numpy(), minlength=len(probs)) / len(draws)
    p = probs.numpy()
    assert np.all(np.abs(freq - p) <= 4 * np.sqrt(p * (1 - p) / len(draws)))
    assert freq[3] == 0.0  # an action of probability 0 is never drawn


def test_categorical_sample_a_uniform_above_the_last_cumulative_sum_takes_the_last_action():
    probs = torch.full((10_000, 3), 0.3)  # rows that round below 1 in the extreme: they end at 0.9
    torch.manual_seed(0)
    draws = categorical_sample(probs)
    assert draws.min().item() >= 0 and draws.max().item() == 2
    assert abs((draws == 2).float().mean().item() - 0.4) < 0.02  # 0.3 plus the 0.1 above the last sum


def test_other_policies_fall_back_to_sb3():
    policy = ActorCriticPolicy(OBS, spaces.Box(-1.0, 1.0, (3,)), lambda _: 3e-4)
    assert not supports(policy)
    with pytest.raises(ValueError):
        FastSampler(policy)
    with torch.inference_mode():
        torch.manual_seed(3)
        expected = policy(torch.zeros(2, 30))
        torch.manual_seed(3)
        got = sampler(policy).forward(torch.zeros(2, 30))
    assert all(torch.equal(e, g) for e, g in zip(expected, got))


@pytest.mark.parametrize("space", [spaces.Discrete(18), spaces.MultiBinary(5)])
def test_reused_outputs_give_the_bits_of_a_fresh_sampler(space):
    """A sampler that has served other batch sizes and both methods gives, call for call, what
    a new one gives (whose first call allocates); a result is overwritten only by the same
    method's next call with as many rows."""
    policy = ActorCriticPolicy(OBS, space, lambda _: 3e-4)
    used, obs = FastSampler(policy), torch.randn(64, 30) * 3
    torch.manual_seed(1)
    for n in (64, 7, 100, 64):
        used.forward(obs[:n] if n <= 64 else torch.randn(n, 30))
        used.sample(obs[:n] if n <= 64 else torch.randn(n, 30))
    torch.manual_seed(2)
    got_forward = [t.clone() for t in used.forward(obs)]
    sampled = used.sample(obs)
    got_sample = sampled.clone()
    used.forward(obs)  # the other method with as many rows, and the same method with
    used.sample(obs[:7])  # other rows, leave it alone
    assert torch.equal(sampled, got_sample)
    torch.manual_seed(2)
    fresh = FastSampler(policy)
    assert all(torch.equal(g, e) for g, e in zip(got_forward, fresh.forward(obs)))
    assert torch.equal(got_sample, FastSampler(policy).sample(obs))
