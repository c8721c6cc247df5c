"""The fast PPO update computes SB3's ``PPO.train``: the same parameters after whole updates, the same logs.

Two learners are built alike from the same seed and their buffers filled with the same
rollout (the policy's own actions, values and log-probs on random observations, random
rewards and episode starts); one is updated by ``PPO.train``, the other by
:class:`slimebot.agents.fast_ppo.FastUpdate`, each from the same numpy state (the minibatch order),
for two updates (the second starts from a stepped Adam state).
"""

from __future__ import annotations

import numpy as np
import pytest
import torch

from slimebot.agents.config import JobConfig
from slimebot.agents.fast_ppo import FastUpdate, supports
from slimebot.agents.learners import make_learners

N_GAMES, N_STEPS, OBS_DIM = 8, 64, 12
# Float32 rounding: the hand-written gradient sums in another order than autograd's (3e-7 of
# the gradient's norm measured), and Adam divides by sqrt(v), which magnifies rounding where
# gradients are small. Measured after two updates: 2e-7 to 1.4e-6 of each tensor's norm
# (the largest: minibatches of 64, stopped by target_kl), the largest element's difference
# up to 5.1e-6 of the tensor's largest value. (SB3's own update with Adam unfused instead of
# fused differs from the fused one by up to 5.4e-7 of the norm.)
GRAD_RTOL = 1e-6  # the gradient of one minibatch, relative to its norm, per tensor
NORM_RTOL = 2e-6  # the parameters after whole updates, relative to the tensor's norm
MAX_RTOL = 1e-5  # ... their largest element's difference, relative to the tensor's largest value

CASES = {
    # the fast preset's recipe: 18 actions, no value clipping, no entropy bonus
    "fast": {"mode": "1v1", "ppo": {"preset": "fast"}},
    # the thesis/parallel recipe: minibatches of 64 (the last one short), PPO2's value clipping
    "thesis": {"mode": "1v1", "ppo": {"preset": "parallel", "batch_size": 96}},
    # 2v2: the entropy bonus; MultiBinary buttons
    "2v2-multibinary": {"mode": "2v2", "env": {"action_space": "multibinary"}, "ppo": {"preset": "fast", "batch_size": 128}},
    "2v2-discrete": {"mode": "2v2", "ppo": {"preset": "parallel", "batch_size": 128}},
    # no advantage normalisation, another network (ReLU, uneven layers), a larger learning rate
    "relu-unnormalized": {"mode": "1v1", "ppo": {"preset": "fast", "batch_size": 128, "normalize_advantage": False,
                                                 "learning_rate": 3e-3,
                                                 "policy_kwargs": {"net_arch": {"pi": [32, 16], "vf": [24]},
                                                                   "activation_fn": "relu"}}},
    # early stopping at target_kl, within the second update's first epochs
    "target-kl": {"mode": "1v1", "ppo": {"preset": "fast", "batch_size": 64, "learning_rate": 3e-4, "target_kl": 0.0002}},
}


def _learner_pair(case: dict):
    d = {"name": "fast-ppo", "total_steps": 10**6, **case}
    d["env"] = {**d.get("env", {}), "n_games": N_GAMES}
    d["ppo"] = {**d["ppo"], "n_steps": N_STEPS}
    config = JobConfig.from_dict(d)
    pair = []
    for _ in range(2):
        torch.manual_seed(0)
        pair.append(make_learners(config, OBS_DIM)[0])
    return pair


def _fill(learners, seed: int) -> None:
    """The same rollout into every learner's buffer, sampled by the first learner's policy."""
    rng = np.random.default_rng(seed)
    policy = learners[0].policy
    for learner in learners:
        learner.ppo.rollout_buffer.reset()
    for _ in range(N_STEPS):
        obs = rng.normal(size=(N_GAMES, OBS_DIM)).astype(np.float32) * 2
        with torch.no_grad():
            actions, values, log_probs = policy(torch.as_tensor(obs))
        rewards = rng.normal(size=N_GAMES).astype(np.float32)
        starts = (rng.random(N_GAMES) < 0.05).astype(np.float32)
        for learner in learners:
            learner.ppo.rollout_buffer.add(obs, actions.numpy(), rewards, starts, values, log_probs)
    last_values = torch.as_tensor(rng.normal(size=N_GAMES).astype(np.float32))
    for learner in learners:
        learner.ppo.rollout_buffer.compute_returns_and_advantage(last_values=last_values,
                                                                 dones=np.zeros(N_GAMES, np.float32))


def _logged(learner) -> dict:
    return dict(learner.ppo.logger.name_to_value)


@pytest.mark.parametrize("case", list(CASES))
def test_fast_update_matches_sb3_train(case):
    sb3, fast = _learner_pair(CASES[case])
    assert supports(fast.ppo)
    update = FastUpdate(fast.ppo)
    for rollout in range(2):
        _fill([sb3, fast], seed=rollout)
        np.random.seed(100 + rollout)
        sb3.ppo.train()
        np.random.seed(100 + rollout)
        update.train()

        for (name, a), b in zip(sb3.policy.named_parameters(), fast.policy.parameters()):
            assert (a - b).norm().item() <= NORM_RTOL * a.norm().item(), f"update {rollout}: {name} differs"
            assert (a - b).abs().max().item() <= MAX_RTOL * a.abs().max().item(), f"update {rollout}: {name} differs"
        logged_sb3, logged_fast = _logged(sb3), _logged(fast)
        assert logged_sb3.keys() == logged_fast.keys()
        for key in logged_sb3:
            exact = key in ("train/n_updates", "train/clip_range", "train/clip_range_vf", "train/learning_rate",
                            "train/explained_variance")
            if exact:
                assert logged_fast[key] == logged_sb3[key], key
            else:
                assert logged_fast[key] == pytest.approx(logged_sb3[key], rel=1e-5, abs=1e-7), key
        assert sb3.ppo._n_updates == fast.ppo._n_updates


@pytest.mark.parametrize("case", list(CASES))
def test_gradient_matches_autograd(case):
    """One minibatch of the whole buffer, no optimizer step: the gradient SB3's backward leaves."""
    sb3, fast = _learner_pair(CASES[case])
    update = FastUpdate(fast.ppo)
    sb3.policy.optimizer.step = update._optimizer_step = lambda *args: None
    for learner in (sb3, fast):
        learner.ppo.n_epochs, learner.ppo.batch_size = 1, N_GAMES * N_STEPS
    _fill([sb3, fast], seed=0)
    np.random.seed(1)
    sb3.ppo.train()
    np.random.seed(1)
    update.train()
    for (name, a), b in zip(sb3.policy.named_parameters(), fast.policy.parameters()):
        assert (a.grad - b.grad).norm().item() <= GRAD_RTOL * a.grad.norm().item(), f"d loss / d {name} differs"


def test_draws_the_minibatch_order_as_sb3():
    """The update leaves numpy's global generator where PPO.train leaves it (the job's stream)."""
    sb3, fast = _learner_pair(CASES["fast"])
    _fill([sb3, fast], seed=0)
    np.random.seed(5)
    sb3.ppo.train()
    after_sb3 = np.random.get_state()[1].copy()
    np.random.seed(5)
    FastUpdate(fast.ppo).train()
    assert np.array_equal(np.random.get_state()[1], after_sb3)


def test_direct_adam_kernel_is_adam_step():
    """The fused kernel called directly leaves the parameters and Adam's state as ``Adam.step`` does, bit for bit."""
    direct, stepped = _learner_pair(CASES["thesis"])
    updates = FastUpdate(direct.ppo), FastUpdate(stepped.ppo)
    updates[1]._optimizer_step = stepped.policy.optimizer.step  # Adam's own step at every minibatch
    for rollout in range(2):
        _fill([direct, stepped], seed=rollout)
        for update in updates:
            np.random.seed(rollout)
            update.train()
        for a, b in zip(direct.policy.parameters(), stepped.policy.parameters()):
            assert torch.equal(a, b)
        state_a, state_b = direct.policy.optimizer.state_dict(), stepped.policy.optimizer.state_dict()
        for k in state_a["state"]:
            for name in ("step", "exp_avg", "exp_avg_sq"):
                assert torch.equal(state_a["state"][k][name], state_b["state"][k][name])
