"""The compiled rollout and evaluation: the same networks as SB3's, the same distributions, the same models."""

from __future__ import annotations

import hashlib

import numpy as np
import pytest
import torch
from gymnasium import spaces
from stable_baselines3 import PPO

from slimebot.agents.config import JobConfig
from slimebot.agents.job import TrainingJob
from slimebot.agents.kernels import mlp, play
from slimebot.agents.kernels.networks import Networks, supports
from slimebot.agents.learners import sampling_stream
from slimebot.runlog.format import JOB, read_log_dir
from scipy import stats


def _policy(obs_dim: int, action_space: spaces.Space, activation: str = "Tanh", seed: int = 0):
    torch.manual_seed(seed)
    ppo = PPO("MlpPolicy", None, _init_setup_model=False, device="cpu",
              policy_kwargs={"activation_fn": getattr(torch.nn, activation)})
    ppo.observation_space = spaces.Box(-np.inf, np.inf, (obs_dim,), np.float32)
    ppo.action_space, ppo.n_envs = action_space, 1
    ppo._setup_model()
    return ppo.policy


SHAPES = [(18, spaces.Discrete(18), "Tanh"), (30, spaces.Discrete(18), "ReLU"),
          (18, spaces.MultiBinary(5), "ReLU"), (30, spaces.MultiBinary(5), "Tanh")]


@pytest.mark.parametrize("obs_dim, action_space, activation", SHAPES)
def test_the_compiled_networks_compute_sb3_s_to_float32_rounding(obs_dim, action_space, activation):
    policy = _policy(obs_dim, action_space, activation)
    nets = Networks.of(policy)
    obs = np.random.default_rng(1).normal(0, 2, (100, obs_dim)).astype(np.float32)
    hidden = np.empty((3, 100, 64), dtype=np.float32)
    logits = np.empty((100, nets.actor_dims[-1]), dtype=np.float32)
    values = np.empty((100, 1), dtype=np.float32)
    mlp.forward(obs, nets.actor, nets.actor_dims, nets.act, hidden, logits)
    mlp.forward(obs, nets.critic, nets.critic_dims, nets.act, hidden, values)
    with torch.no_grad():
        x = torch.from_numpy(obs)
        expected_logits = policy.action_net(policy.mlp_extractor.forward_actor(x)).numpy()
        expected_values = policy.predict_values(x).numpy()
    np.testing.assert_allclose(logits, expected_logits, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(values, expected_values, rtol=1e-5, atol=1e-6)


def _draws(logits: np.ndarray, discrete: bool, n: int):
    """n draws of one head's output, as a rollout draws them (its numbers, then each draw)."""
    rng = sampling_stream(3, 0)
    log_p, probs, scratch, _ = play.sampling_scratch(1, logits.size)
    play.log_softmax_rows(logits[None], 1, log_p, probs, scratch)
    actions = np.empty((n, 1 if discrete else logits.size), dtype=np.float32)
    log_probs = np.empty(n, dtype=np.float32)
    for i in range(n):
        log_probs[i] = play.draw_row(logits, log_p[0], probs[0], discrete, rng, actions[i])
    return actions, log_probs


def _row_alone(logits: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """One row's log-softmax and probabilities, written as one loop per action in plain
    Python over the scalar functions (the definition the block's passes must keep)."""
    from slimebot.agents.kernels.numerics import exp, exp_neg, log

    top = max(float(v) for v in logits)
    lse = top + log(sum(exp_neg(top - float(v)) for v in logits))
    log_p = np.array([np.float32(float(v) - lse) for v in logits], dtype=np.float32)
    return log_p, np.array([np.float32(exp(float(v))) for v in log_p], dtype=np.float32)


def test_a_block_of_rows_gives_each_row_its_bits_alone():
    """log_softmax_rows runs the e^ of every row and action as one block: each row's
    log-probabilities and probabilities are bit for bit those of the row alone."""
    logits = np.random.default_rng(4).normal(0, 4, (37, 18)).astype(np.float32)
    logits[3] = 0.0  # ties, and a uniform row
    logits[5, :2] = 60.0  # one action far above the rest: e^-(l - max) below float32
    log_p, probs, scratch, _ = play.sampling_scratch(40, 18)
    play.log_softmax_rows(logits, 37, log_p, probs, scratch)
    for i, row in enumerate(logits):
        alone_log_p, alone_probs = _row_alone(row)
        np.testing.assert_array_equal(log_p[i].view(np.int32), alone_log_p.view(np.int32))
        np.testing.assert_array_equal(probs[i].view(np.int32), alone_probs.view(np.int32))


def test_discrete_draws_follow_sb3_s_categorical_and_give_its_log_probs():
    policy = _policy(18, spaces.Discrete(18))
    logits = np.random.default_rng(2).normal(0, 1.5, 18).astype(np.float32)
    actions, log_probs = _draws(logits, True, 60_000)
    dist = policy.action_dist.proba_distribution(torch.from_numpy(logits)[None])
    probs = dist.distribution.probs[0].numpy().astype(np.float64)
    counts = np.bincount(actions[:, 0].astype(np.int64), minlength=18)
    assert stats.chisquare(counts, probs / probs.sum() * counts.sum()).pvalue > 1e-4  # the same distribution
    expected = dist.log_prob(torch.from_numpy(actions[:, 0])[None].T.squeeze(1).long()).numpy()
    np.testing.assert_allclose(log_probs, expected, rtol=1e-5, atol=1e-6)


def test_multibinary_draws_follow_sb3_s_bernoulli_and_give_its_log_probs():
    policy = _policy(18, spaces.MultiBinary(5))
    logits = np.array([-2.0, -0.3, 0.0, 0.7, 3.0], dtype=np.float32)
    actions, log_probs = _draws(logits, False, 40_000)
    p = 1 / (1 + np.exp(-logits.astype(np.float64)))
    for k in range(5):  # each button a Bernoulli(sigmoid(logit)), within 4.5 standard errors
        assert abs(actions[:, k].mean() - p[k]) < 4.5 * np.sqrt(p[k] * (1 - p[k]) / len(actions))
    dist = policy.action_dist.proba_distribution(torch.from_numpy(logits)[None].repeat(len(actions), 1))
    np.testing.assert_allclose(log_probs, dist.log_prob(torch.from_numpy(actions)).numpy(), rtol=1e-5, atol=1e-6)


def test_a_stream_draws_the_same_numbers_from_the_same_state():
    logits = np.linspace(-1, 1, 18).astype(np.float32)
    first, _ = _draws(logits, True, 500)
    again, _ = _draws(logits, True, 500)
    np.testing.assert_array_equal(first, again)


def test_a_compiled_job_s_model_plays_the_same_deterministic_actions_in_sb3(smoke_jobs):
    out, proc, _ = smoke_jobs["1v1"]
    assert proc.returncode == 0, proc.stderr
    jobs = [r.payload for r in read_log_dir(out / "log") if r.topic == JOB]
    assert jobs and all(j["compute"]["rollout"] == "compiled" for j in jobs)  # the /job record says which path ran
    model = PPO.load(out / "final" / "learner.zip", device="cpu")
    obs = np.random.default_rng(5).normal(0, 1, (500, model.observation_space.shape[0])).astype(np.float32)
    nets = Networks.of(model.policy)
    compiled = np.empty((500, 1), dtype=np.float32)
    play.act_deterministic(obs, nets.actor, nets.actor_dims, nets.act, nets.discrete, compiled)
    sb3, _ = model.predict(obs, deterministic=True)
    np.testing.assert_array_equal(compiled[:, 0].astype(np.int64), sb3)


def test_a_policy_the_kernels_do_not_serve_runs_on_torch(tmp_path):
    config = JobConfig.from_dict({"name": "elu", "total_steps": 512, "curriculum": {"eval_every": 512, "eval_episodes": 2},
                                  "ppo": {"preset": "parallel", "n_steps": 32, "batch_size": 64,
                                          "policy_kwargs": {"activation_fn": "elu"}}})
    job = TrainingJob(config, tmp_path, "elu")
    assert not supports(job.learners[0].ppo.policy)
    assert job.compute_paths() == {"rollout": "torch", "evaluation": "torch", "update": "torch", "update_threads": "1"}
    job.run()
    jobs = [r.payload for r in read_log_dir(tmp_path / "log") if r.topic == JOB]
    assert jobs[0]["compute"]["rollout"] == "torch"


# (mode, discrete, a random opponent, depth): every path of the evaluation's play
EVALUATIONS = [("1v1", True, True, 0.0), ("1v1", True, False, 12.0), ("1v1", False, False, 24.0),
               ("2v2", True, False, 4.0), ("2v2", False, True, 0.0)]
# pinned with 0.7.0's evaluation, which ran every game's policies to the last game's end
EVALUATION_DIGEST = "65da612d4e7a90fd"


def test_an_evaluation_gives_the_bits_of_playing_every_game():
    """play.evaluate runs the policies of the games still playing only; its outcomes (and so the
    curriculum's and the champions' decisions) are those of 0.7.0, which played every game's
    policies to the end. Networks drawn from numpy, so the digest holds on any machine."""
    from slimebot.agents.rollout import DISCRETE_TO_BUTTONS
    from slimebot.envs.core import OBS_DIM, GameConfig, SlimeVolleyCore
    from slimebot.envs.curriculum import DepthCurriculum

    digest = hashlib.sha256()
    for mode, discrete, random_opponent, depth in EVALUATIONS:
        n_learners = 1 if mode == "1v1" else 2
        dims = np.array([OBS_DIM[mode], 64, 64, 18 if discrete else 5], dtype=np.int64)
        rng = np.random.default_rng(7)
        actors, champions = ((rng.standard_normal((n_learners, mlp.size_of(dims))) * 0.3).astype(np.float32)
                             for _ in range(2))
        core = SlimeVolleyCore(37, GameConfig(mode=mode), DepthCurriculum(init_depth=depth, stuck=True), seed=12345)
        lengths, scores, contacts = np.zeros(37, np.int64), np.zeros(37), np.zeros((37, n_learners))
        streams = np.stack([sampling_stream(12345, k) for k in range(n_learners)])
        play.evaluate(depth, core.reset(), *core.compiled_buffers(), actors, dims, mlp.TANH, discrete, champions,
                      random_opponent, streams, sampling_stream(12345, 7), DISCRETE_TO_BUTTONS, lengths, scores,
                      contacts)
        assert lengths.min() < lengths.max()  # games end at different steps: the case at stake
        for array in (lengths, scores, contacts, streams):
            digest.update(np.ascontiguousarray(array).tobytes())
    assert digest.hexdigest()[:16] == EVALUATION_DIGEST
