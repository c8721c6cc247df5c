"""The job config: presets, round trip, and bad input failing at the door with a clear message."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from agents.config import PRESETS, JobConfig


def test_presets_set_the_documented_update():
    thesis = JobConfig.from_dict({"name": "t", "ppo": {"preset": "thesis"}})
    assert (thesis.env.n_games, thesis.ppo.kwargs["n_steps"], thesis.ppo.kwargs["batch_size"], thesis.ppo.kwargs["n_epochs"]) == (1, 4096, 64, 4)
    assert thesis.ppo.kwargs["learning_rate"] == 3e-4 and thesis.ppo.kwargs["ent_coef"] == 0.0
    assert thesis.ppo.kwargs["clip_range_vf"] == 0.2 and thesis.ppo.kwargs["vf_coef"] == 0.25
    parallel = JobConfig.from_dict({"name": "p", "ppo": {"preset": "parallel"}})
    assert parallel.steps_per_rollout == 4096 and parallel.env.n_games == 16
    assert set(PRESETS) == {"thesis", "parallel", "fast"}


def test_mode_defaults_2v2_recipe():
    c = JobConfig.from_dict({"name": "t", "mode": "2v2", "ppo": {"preset": "fast"}})
    assert c.ppo.kwargs["ent_coef"] == 0.01 and c.ppo.kwargs["vf_coef"] == 0.5 and c.ppo.kwargs["max_grad_norm"] == 0.5
    # thesis and parallel: PPO2's value loss (its vf_coef 0.5 on half the squared error), clipped
    thesis = JobConfig.from_dict({"name": "t", "mode": "2v2"})
    assert (thesis.ppo.kwargs["vf_coef"], thesis.ppo.kwargs["clip_range_vf"], thesis.ppo.kwargs["ent_coef"]) == (0.25, 0.2, 0.01)
    assert c.curriculum.eval_episodes == 30 and c.selfplay.champion_threshold == 0.0
    one = JobConfig.from_dict({"name": "t"})
    assert one.curriculum.eval_episodes == 100 and one.selfplay.champion_threshold == 0.5


def test_to_dict_round_trips_and_overrides_apply():
    c = JobConfig.from_dict({"name": "t", "mode": "2v2", "env": {"reward": "shaped", "shaping": {"own_region_bonus": 0.01}},
                             "ppo": {"preset": "fast", "n_epochs": 3}})
    assert JobConfig.from_dict(c.to_dict()) == c
    d = c.with_overrides({"curriculum.delta": 800, "env.eta": 4, "seed": 7})
    assert (d.curriculum.delta, d.env.eta, d.seed) == (800.0, 4.0, 7)
    assert d.env.shaping.own_region_bonus == 0.01 and d.ppo.kwargs["n_epochs"] == 3


def test_load_names_the_file(tmp_path):
    f = tmp_path / "myjob.toml"
    f.write_text('mode = "1v1"\n[env]\neta = 30\n')
    with pytest.raises(ValueError, match=r"myjob\.toml: key 'env\.eta' = 30.0 is out of range \(0, 24\]"):
        JobConfig.load(f)
    with pytest.raises(FileNotFoundError, match="missing.toml does not exist"):
        JobConfig.load(tmp_path / "missing.toml")
    f.write_text('mode = "1v1"\n[env]\neta = 3\n')
    assert JobConfig.load(f).name == "myjob"


@pytest.mark.parametrize("d, message", [
    ({"totl_steps": 5}, r"key 'totl_steps' is unknown; did you mean 'total_steps'\?"),
    ({"env": {"init_dept": 1}}, r"key 'env.init_dept' is unknown; did you mean 'init_depth'\?"),
    ({"ppo": {"batch_sise": 64}}, r"key 'ppo.batch_sise' is unknown; did you mean 'batch_size'\?"),
    ({"curriculum": {"delta": 0}}, r"key 'curriculum.delta' = 0.0 is out of range \(0, 3000\]"),
    ({"curriculum": {"delta": 3001}}, r"key 'curriculum.delta' = 3001.0 is out of range \(0, 3000\]"),
    ({"env": {"eta": 0}}, r"key 'env.eta' = 0.0 is out of range \(0, 24\]"),
    ({"env": {"eta": 24.5}}, r"key 'env.eta' = 24.5 is out of range"),
    ({"env": {"init_depth": -1}}, r"key 'env.init_depth' = -1.0 is out of range \[0, 24\]"),
    ({"env": {"init_depth": 25}}, r"key 'env.init_depth' = 25.0 is out of range \[0, 24\]"),
    ({"total_steps": 0}, r"key 'total_steps' = 0 is out of range"),
    ({"total_steps": -10}, r"key 'total_steps' = -10 is out of range"),
    ({"checkpoint_every": 0}, r"key 'checkpoint_every' = 0 is out of range"),
    ({"curriculum": {"eval_every": 0}}, r"key 'curriculum.eval_every' = 0 is out of range"),
    ({"curriculum": {"eval_episodes": 0}}, r"key 'curriculum.eval_episodes' = 0 is out of range"),
    ({"env": {"n_games": 0}}, r"key 'env.n_games' = 0 is out of range"),
    ({"ppo": {"n_steps": 0}}, r"key 'ppo.n_steps' = 0 is out of range"),
    ({"total_steps": "many"}, r"key 'total_steps' must be an integer, got 'many'"),
    ({"mode": "3v3"}, r"key 'mode' = '3v3' is not allowed \(allowed: '1v1', '2v2'\)"),
    ({"ppo": {"preset": "quick"}}, r"key 'ppo.preset' = 'quick' is not allowed \(allowed: 'thesis', 'parallel', 'fast'\)"),
    ({"env": {"action_space": "box"}}, r"key 'env.action_space' = 'box' is not allowed"),
    ({"env": {"reward": "shaped"}}, r"key 'env.reward' = 'shaped' is a 2v2 setting"),
    ({"turn_based": {"enabled": True}}, r"key 'turn_based.enabled' is a 2v2 setting"),
    ({"ppo": {"batch_size": 8192}}, r"key 'ppo.batch_size' = 8192 exceeds the rollout's 4096 samples"),
    ({"env": {"shaping": {"bonus": 1}}}, r"key 'env.shaping.bonus' is unknown"),
    ({"env": 3}, r"key 'env' must be a table"),
    ({"ppo": {"normalize_advantage_over": "batch"}}, r"key 'ppo.normalize_advantage_over' = 'batch' is not allowed"),
    ({"ppo": {"normalize_advantage_over": "rollout", "normalize_advantage": False}},
     r"key 'ppo.normalize_advantage_over' = 'rollout' normalizes advantages, but ppo.normalize_advantage is false"),
])
def test_bad_input_is_a_clear_error(d, message):
    with pytest.raises(ValueError, match=message):
        JobConfig.from_dict({"name": "bad", **d}, source="bad.toml")


def test_cli_rejects_bad_job_before_any_work(tmp_path):
    job = tmp_path / "typo.toml"
    job.write_text("[curriculum]\ndelat = 500\n")
    out = tmp_path / "out"
    proc = subprocess.run([sys.executable, "-m", "orchestrator.cli", "train", str(job), "--out", str(out)],
                          capture_output=True, text=True)
    assert proc.returncode == 2
    assert "typo.toml: key 'curriculum.delat' is unknown; did you mean 'delta'?" in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1
    assert not out.exists()


def test_rollout_advantage_normalization_is_ppo1_s():
    """``normalize_advantage_over = "rollout"``: SB3's per-minibatch step is off, and the
    update sees the whole rollout's advantages at zero mean and unit std (returns untouched)."""
    import numpy as np

    from agents.learners import make_learners

    ppo = {"preset": "parallel", "n_steps": 8, "batch_size": 32, "n_epochs": 1, "normalize_advantage_over": "rollout"}
    config = JobConfig.from_dict({"name": "t", "ppo": ppo})
    assert JobConfig.from_dict(config.to_dict()) == config
    (learner,) = make_learners(config, obs_dim=18)
    assert learner.ppo.normalize_advantage is False
    buffer = learner.ppo.rollout_buffer
    rng = np.random.default_rng(0)
    buffer.advantages = rng.normal(3.0, 5.0, size=buffer.advantages.shape).astype(np.float32)
    buffer.returns = rng.normal(size=buffer.returns.shape).astype(np.float32)
    returns = buffer.returns.copy()
    buffer.full = True
    seen = {}
    learner.ppo.train = lambda: seen.update(advantages=buffer.advantages.copy(), returns=buffer.returns.copy())
    learner.train(steps_done=128, total_steps=1024)
    assert abs(seen["advantages"].mean()) < 1e-6 and abs(seen["advantages"].std() - 1.0) < 1e-4
    assert np.array_equal(seen["returns"], returns)
    default = make_learners(JobConfig.from_dict({"name": "t", "ppo": {**ppo, "normalize_advantage_over": "minibatch"}}), 18)[0]
    assert default.ppo.normalize_advantage is True and not default.normalize_advantage_over_rollout


@pytest.mark.parametrize("job_file", sorted((Path(__file__).resolve().parent.parent / "sweeps" / "jobs").glob("*.toml")),
                         ids=lambda p: p.stem)
def test_shipped_job_files_are_valid(job_file):
    config = JobConfig.load(job_file)
    assert config.name == job_file.stem and JobConfig.from_dict(config.to_dict()) == config
