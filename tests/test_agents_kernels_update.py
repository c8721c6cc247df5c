"""The compiled PPO update computes SB3's ``PPO.train``, leaves Adam's state for SB3 to go on
from, and gives the same bits every time (and, by its numeric rules, on every CPU).

Two learners are built alike (make_learners, the same torch seed) and their buffers filled
with the same rollout (the policy's own actions, values and log-probs on random
observations of the mode's size, random rewards and episode starts); one is updated by
``PPO.train``, the other by :class:`slimebot.agents.kernels.update.CompiledUpdate`, from the
same numpy state (the minibatch order), for two updates (the second from a stepped Adam state).
"""

from __future__ import annotations

import hashlib

import numpy as np
import pytest
import torch
from stable_baselines3 import PPO

from slimebot.agents.config import JobConfig
from slimebot.agents.kernels import mlp
from slimebot.agents.kernels.update import CompiledUpdate, _forward, supports
from slimebot.agents.learners import make_learners
from slimebot.envs.core import OBS_DIM

N_GAMES, N_STEPS = 8, 64
# Float32 rounding: the products sum in another order than MKL's, the head and loss run in
# float64, and Adam divides by sqrt(v), which magnifies rounding where gradients are small.
# Measured after two updates, the worst tensor: 2e-7 to 1.2e-6 of its norm and up to 7.6e-6
# of its largest value (FastUpdate, sharing torch's forward pass, 1.5e-7 to 5e-7 and 2.9e-6),
# except 1v1-multibinary-clipped's first update: a first-layer bias 4.8e-6 of its norm and
# 1.3e-5 of its largest value (FastUpdate: 1.5e-7), not yet explained.
# The parameters after whole updates, relative to the tensor's norm. SB3's own result moves
# with torch's thread count (MKL splits its sums by thread): the 1v1-multibinary-clipped
# case's first-layer bias is 1.25e-5 from the compiled one on one thread and under 1e-5 on
# two; its largest element 2.1e-5 (action_net.weight: 3.4e-5 after the second update), about
# ten times SB3's own one-to-two-thread difference. The compiled head and loss run in float64
# (torch's in float32), and Adam's first steps, lr * g / (|g| + eps), magnify a rounding-level
# difference in a near-zero gradient: hence 2e-5 and 5e-5, on one torch thread, as jobs run.
NORM_RTOL = 2e-5
MAX_RTOL = 5e-5  # ... their largest element's difference, relative to the tensor's largest value

CASES = {
    # 1v1, 18 actions, no value clipping, no entropy bonus, minibatches of 512
    "fast": {"mode": "1v1", "ppo": {"preset": "fast"}},
    # the thesis's recipe: minibatches of 64 (96 here: the last one short), PPO2's value clipping
    "thesis": {"mode": "1v1", "ppo": {"preset": "parallel", "batch_size": 96}},
    # 2v2 observations, the entropy bonus; MultiBinary(5) buttons
    "2v2-multibinary": {"mode": "2v2", "env": {"action_space": "multibinary"}, "ppo": {"preset": "fast", "batch_size": 128}},
    "2v2-discrete": {"mode": "2v2", "ppo": {"preset": "parallel", "batch_size": 128}},
    "1v1-multibinary-clipped": {"mode": "1v1", "env": {"action_space": "multibinary"},
                                "ppo": {"preset": "parallel", "batch_size": 128, "ent_coef": 0.01}},
    # no advantage normalisation, ReLU, uneven layers, a larger learning rate
    "relu-unnormalized": {"mode": "1v1", "ppo": {"preset": "fast", "batch_size": 128, "normalize_advantage": False,
                                                 "learning_rate": 3e-3,
                                                 "policy_kwargs": {"net_arch": {"pi": [32, 16], "vf": [24]},
                                                                   "activation_fn": "relu"}}},
    # early stopping at target_kl, within the second update's first epochs
    "target-kl": {"mode": "1v1", "ppo": {"preset": "fast", "batch_size": 64, "learning_rate": 3e-4, "target_kl": 0.0002}},
}


def _config(case: dict) -> JobConfig:
    d = {"name": "compiled-update", "total_steps": 10**6, **case}
    d["env"] = {**d.get("env", {}), "n_games": N_GAMES}
    d["ppo"] = {**d["ppo"], "n_steps": N_STEPS}
    return JobConfig.from_dict(d)


def _learners(case: dict, count: int = 2):
    torch.set_num_threads(1)  # SB3's reference as a job computes it (its sums depend on the threads)
    config = _config(case)
    learners = []
    for _ in range(count):
        torch.manual_seed(0)
        learners.append(make_learners(config, OBS_DIM[config.mode])[0])
    return learners


def _fill(learners, seed: int) -> None:
    """The same rollout into every learner's buffer, sampled by the first learner's policy."""
    rng = np.random.default_rng(seed)
    policy = learners[0].policy
    obs_dim = policy.observation_space.shape[0]
    for learner in learners:
        learner.ppo.rollout_buffer.reset()
    for _ in range(N_STEPS):
        obs = rng.normal(size=(N_GAMES, obs_dim)).astype(np.float32) * 2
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


def _assert_close(sb3, compiled, context: str) -> None:
    for (name, a), b in zip(sb3.policy.named_parameters(), compiled.policy.parameters()):
        assert (a - b).norm().item() <= NORM_RTOL * a.norm().item(), f"{context}: {name} differs"
        assert (a - b).abs().max().item() <= MAX_RTOL * a.abs().max().item(), f"{context}: {name} differs"


@pytest.mark.parametrize("case", list(CASES))
def test_compiled_update_matches_sb3_train(case):
    sb3, compiled = _learners(CASES[case])
    assert supports(compiled.ppo)
    update = CompiledUpdate(compiled.ppo)
    for rollout in range(2):
        _fill([sb3, compiled], seed=rollout)
        np.random.seed(100 + rollout)
        sb3.ppo.train()
        after_sb3 = np.random.get_state()[1].copy()
        np.random.seed(100 + rollout)
        update.train()
        assert np.array_equal(np.random.get_state()[1], after_sb3), "the minibatch order's draws differ"

        _assert_close(sb3, compiled, f"update {rollout}")
        logged_sb3, logged = dict(sb3.ppo.logger.name_to_value), dict(compiled.ppo.logger.name_to_value)
        assert logged_sb3.keys() == logged.keys()
        for key in logged_sb3:
            if key in ("train/n_updates", "train/clip_range", "train/clip_range_vf", "train/learning_rate",
                       "train/explained_variance"):
                assert logged[key] == logged_sb3[key], key
            else:
                assert logged[key] == pytest.approx(logged_sb3[key], rel=1e-5, abs=1e-7), key
        assert sb3.ppo._n_updates == compiled.ppo._n_updates


def test_target_kl_stops_early():
    """The target_kl case stops before its last epoch (else the test above tests nothing of it)."""
    (learner,) = _learners(CASES["target-kl"], count=1)
    update = CompiledUpdate(learner.ppo)
    for rollout in range(2):
        _fill([learner], seed=rollout)
        update.train()
    assert learner.ppo._n_updates < 2 * learner.ppo.n_epochs


def test_sb3_continues_from_the_written_adam_state():
    """After a compiled update, PPO.train goes on from the parameters and Adam state it wrote
    as from its own; the optimizer's state_dict loads into a fresh optimizer."""
    sb3, compiled = _learners(CASES["thesis"])
    for rollout, sb3_only in ((0, False), (1, True)):
        _fill([sb3, compiled], seed=rollout)
        np.random.seed(rollout)
        sb3.ppo.train()
        np.random.seed(rollout)
        compiled.ppo.train() if sb3_only else CompiledUpdate(compiled.ppo).train()
        _assert_close(sb3, compiled, f"update {rollout}")

    optimizer = compiled.policy.optimizer
    reference = sb3.policy.optimizer.state_dict()["state"]
    state = optimizer.state_dict()
    for k, s in state["state"].items():
        assert s["step"].dtype == reference[k]["step"].dtype and s["step"].shape == ()
        assert s["step"].item() == reference[k]["step"].item() == 2 * 512 // 96 * 4 + 2 * 4
        for name in ("exp_avg", "exp_avg_sq"):
            assert s[name].dtype == torch.float32 and s[name].shape == reference[k][name].shape
    (fresh,) = _learners(CASES["thesis"], count=1)
    fresh.policy.optimizer.load_state_dict(state)
    for p, q in zip(compiled.policy.parameters(), fresh.policy.parameters()):
        for name in ("step", "exp_avg", "exp_avg_sq"):
            assert torch.equal(optimizer.state[p][name], fresh.policy.optimizer.state[q][name])


def _seeded_learner():
    """A learner whose parameters and buffer come from numpy's seeded generator alone (no
    torch initialisation, no torch forward pass): the same inputs on every CPU."""
    (learner,) = _learners(CASES["thesis"], count=1)
    rng = np.random.default_rng(7)
    with torch.no_grad():
        for p in learner.policy.parameters():
            p.copy_(torch.from_numpy((rng.normal(size=p.shape) * 0.3).astype(np.float32)))
    buffer = learner.ppo.rollout_buffer
    obs_dim = learner.policy.observation_space.shape[0]
    for _ in range(N_STEPS):
        buffer.add(rng.normal(size=(N_GAMES, obs_dim)).astype(np.float32),
                   rng.integers(0, 18, size=(N_GAMES, 1)), rng.normal(size=N_GAMES).astype(np.float32),
                   (rng.random(N_GAMES) < 0.05).astype(np.float32),
                   torch.from_numpy(rng.normal(size=N_GAMES).astype(np.float32)),
                   torch.from_numpy((-np.log(18) + rng.normal(size=N_GAMES) * 0.1).astype(np.float32)))
    buffer.compute_returns_and_advantage(last_values=torch.zeros(N_GAMES), dones=np.zeros(N_GAMES, np.float32))
    return learner


def _digest(learner) -> str:
    h = hashlib.sha256()
    for p in learner.policy.parameters():
        h.update(p.detach().numpy().tobytes())
        for name in ("exp_avg", "exp_avg_sq"):
            h.update(learner.policy.optimizer.state[p][name].numpy().tobytes())
    return h.hexdigest()


# The parameters and Adam's state after one update of _seeded_learner's inputs. Every
# operation of the kernel is one IEEE-754 operation in a fixed order (no fast-math, no FMA
# contraction, no BLAS, transcendentals from +-*/), so this digest is the same on every
# x86-64 CPU, whatever its vector width; a change to it is a change to the update's bits.
GOLDEN_DIGEST = "05f8ee16520987d543528ee355a01dab683439143b45534a0319797d73cb9d92"


def test_same_bits_every_time_and_golden():
    digests = []
    for _ in range(2):
        learner = _seeded_learner()
        np.random.seed(3)
        CompiledUpdate(learner.ppo).train()
        digests.append(_digest(learner))
    assert digests[0] == digests[1]
    assert digests[0] == GOLDEN_DIGEST


def test_forward_is_mlp_forward_bit_for_bit():
    """The update's forward pass gives mlp.forward's bits (the rollout's): ReLU and tanh actors."""
    for case, act in (("relu-unnormalized", mlp.RELU), ("thesis", mlp.TANH)):
        (learner,) = _learners(CASES[case], count=1)
        layers = mlp.linear_layers(learner.policy.mlp_extractor.policy_net, learner.policy.action_net)
        dims, params = mlp.dims_of(layers), mlp.pack(layers)
        x = np.random.default_rng(0).normal(size=(37, dims[0])).astype(np.float32)
        hidden = np.zeros((len(dims) - 2, 37, dims.max()), np.float32)
        expected = np.zeros((37, dims[-1]), np.float32)
        mlp.forward(x, params, dims, act, hidden, expected)
        acts = np.zeros((len(dims), 40, dims.max()), np.float32)
        acts[0, :37, :dims[0]] = x
        _forward(acts, params, 0, dims, act, 37)
        assert np.array_equal(acts[-1, :37, :dims[-1]], expected)


def test_unsupported_policies():
    (elu,) = _learners({"mode": "1v1", "ppo": {"preset": "fast", "policy_kwargs": {"activation_fn": "elu"}}}, count=1)
    assert not supports(elu.ppo)
    with pytest.raises(ValueError, match="tanh or ReLU"):
        CompiledUpdate(elu.ppo)
    from gymnasium import spaces
    sde = PPO("MlpPolicy", None, use_sde=True, device="cpu", _init_setup_model=False)
    sde.observation_space = spaces.Box(-1, 1, (18,), np.float32)
    sde.action_space = spaces.Box(-1, 1, (3,), np.float32)
    sde.n_envs = 1
    sde._setup_model()
    assert not supports(sde)
