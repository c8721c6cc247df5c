"""The job config: presets, round trip, and bad input failing at the door with a clear message."""

from __future__ import annotations

import copy
import subprocess
import sys
import re
import tomllib
from dataclasses import fields, is_dataclass
from pathlib import Path
from typing import Any, get_type_hints

import pytest

from slimebot.agents.config import PPO_KEYWORDS, PRESETS, JobConfig, PPOSettings
from slimebot.runlog.config_keys import MOVED_KEYS, set_dotted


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
    d = c.with_overrides({"curriculum.delta": 800, "curriculum.eta": 4, "seed": 7})
    assert (d.curriculum.delta, d.curriculum.eta, d.seed) == (800.0, 4.0, 7)
    assert d.env.shaping.own_region_bonus == 0.01 and d.ppo.kwargs["n_epochs"] == 3


def test_load_names_the_file(tmp_path):
    f = tmp_path / "myjob.toml"
    f.write_text('mode = "1v1"\n[curriculum]\neta = 30\n')
    with pytest.raises(ValueError, match=r"myjob\.toml: key 'curriculum\.eta' = 30.0 is out of range \(0, 24\]"):
        JobConfig.load(f)
    with pytest.raises(FileNotFoundError, match="missing.toml does not exist"):
        JobConfig.load(tmp_path / "missing.toml")
    f.write_text('mode = "1v1"\n[curriculum]\neta = 3\n')
    assert JobConfig.load(f).name == "myjob"


@pytest.mark.parametrize("d, message", [
    ({"totl_steps": 5}, r"key 'totl_steps' is unknown; did you mean 'total_steps'\?"),
    ({"curriculum": {"init_dept": 1}}, r"key 'curriculum.init_dept' is unknown; did you mean 'init_depth'\?"),
    ({"ppo": {"batch_sise": 64}}, r"key 'ppo.batch_sise' is unknown; did you mean 'batch_size'\?"),
    ({"curriculum": {"delta": 0}}, r"key 'curriculum.delta' = 0.0 is out of range \(0, 3000\]"),
    ({"curriculum": {"delta": 3001}}, r"key 'curriculum.delta' = 3001.0 is out of range \(0, 3000\]"),
    ({"curriculum": {"eta": 0}}, r"key 'curriculum.eta' = 0.0 is out of range \(0, 24\]"),
    ({"curriculum": {"eta": 24.5}}, r"key 'curriculum.eta' = 24.5 is out of range"),
    ({"curriculum": {"init_depth": -1}}, r"key 'curriculum.init_depth' = -1.0 is out of range \[0, 24\]"),
    ({"curriculum": {"init_depth": 25}}, r"key 'curriculum.init_depth' = 25.0 is out of range \[0, 24\]"),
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
    proc = subprocess.run([sys.executable, "-m", "slimebot.orchestrator.cli", "train", str(job), "--out", str(out)],
                          capture_output=True, text=True)
    assert proc.returncode == 2
    assert "typo.toml: key 'curriculum.delat' is unknown; did you mean 'delta'?" in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1
    assert not out.exists()


def test_rollout_advantage_normalization_is_ppo1_s():
    """``normalize_advantage_over = "rollout"``: SB3's per-minibatch step is off, and the
    update sees the whole rollout's advantages at zero mean and unit std (returns untouched)."""
    import numpy as np

    from slimebot.agents.learners import make_learners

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
    # the update the learner runs (slimebot.agents.fast_ppo's, as for every MLP policy), made to show what it sees
    learner.update.train = lambda: seen.update(advantages=buffer.advantages.copy(), returns=buffer.returns.copy())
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


@pytest.mark.parametrize("old, new", sorted(MOVED_KEYS.items()))
def test_a_moved_key_is_refused_naming_its_new_place(old, new):
    table, key = old.split(".")
    with pytest.raises(ValueError, match=rf"job\.toml: key '{old}' has moved: write it as '{new}'"):
        JobConfig.from_dict({"name": "t", table: {key: 1.0 if key == "eta" else True}}, source="job.toml")


def test_a_resolved_config_crosses_without_being_resolved_again():
    config = JobConfig.from_dict({"name": "t", "mode": "2v2", "curriculum": {"eta": 4.0}, "ppo": {"preset": "fast"}})
    d = config.to_dict()
    assert JobConfig.from_resolved(d) == config
    # A resolved config is complete: a missing or an extra key is not silently defaulted.
    missing = copy.deepcopy(d)
    del missing["curriculum"]["delta"]
    with pytest.raises(ValueError, match="key 'curriculum.delta' is missing"):
        JobConfig.from_resolved(missing)
    extra = copy.deepcopy(d)
    extra["env"]["colour"] = "red"
    with pytest.raises(ValueError, match="key 'env.colour' is unknown"):
        JobConfig.from_resolved(extra)
    # Values are checked by the dataclasses they build (the curriculum its ranges) ...
    bad = copy.deepcopy(d)
    bad["curriculum"]["eta"] = 30.0
    with pytest.raises(ValueError, match=r"eta = 30.0 is out of range \(0, 24\]"):
        JobConfig.from_resolved(bad)
    # ... and a resolved config written before the keys moved reads in the new layout.
    before = copy.deepcopy(d)
    before["env"].update({k: before["curriculum"].pop(k) for k in ("init_depth", "incremental", "stuck", "eta")})
    assert JobConfig.from_resolved(before) == config


def test_the_docstring_example_is_the_defaults():
    """The module docstring's job file shows every default of a 1v1 thesis job."""
    import slimebot.agents.config

    text = slimebot.agents.config.__doc__.split("A job file, with every default of a 1v1 job of the ``thesis`` preset::")[1]
    example = "\n".join(line[4:] for line in text.splitlines() if line.startswith("    "))
    example = example.replace("# n_games = 16", "n_games = 1")
    written = JobConfig.from_dict(tomllib.loads(example)).to_dict()
    assert written == JobConfig.from_dict({"name": "smoke-1v1"}).to_dict()


def _tables(cls: type = JobConfig, prefix: str = "") -> list[tuple[str, type]]:
    """Every table of a job config: its dotted prefix and its settings dataclass."""
    hints = get_type_hints(cls)
    nested = [_tables(hints[f.name], f"{prefix}{f.name}.") for f in fields(cls) if is_dataclass(hints[f.name])]
    return [(prefix, cls)] + [table for tables in nested for table in tables]


def _settings() -> list[tuple[str, Any]]:
    """Every field of a settings dataclass a job file sets, dotted, with the field
    (PPOSettings.kwargs aside: its keys are stable-baselines3's)."""
    return [(prefix + f.name, f) for prefix, cls in _tables() for f in fields(cls)
            if not is_dataclass(get_type_hints(cls)[f.name]) and (cls, f.name) != (PPOSettings, "kwargs")]


@pytest.mark.parametrize("mode", ["1v1", "2v2"])
def test_every_declared_field_is_a_key_and_its_declared_range_is_checked(mode):
    """The validator takes each field of the dataclasses and checks the range or choices it
    declares (agents.config.setting; envs.core.SHAPING_RANGE): none is listed by hand."""
    resolved = JobConfig.from_dict({"name": "t", "mode": mode}).to_dict()
    for dotted, f in _settings():
        raw = {"name": "t", "mode": mode}
        value = resolved
        for part in dotted.split("."):
            value = value[part]
        set_dotted(raw, dotted, value)  # every field written out at its resolved value: the same job
        assert JobConfig.from_dict(raw).to_dict() == resolved, dotted
        meta = f.metadata
        wrong = []
        if meta.get("choices") is not None:
            wrong.append(("no such choice", "is not allowed"))
        if meta.get("low") is not None:
            wrong.append((meta["low"] if meta.get("low_open") else meta["low"] - 1, "is out of range"))
        if meta.get("high") is not None:
            wrong.append((meta["high"] if meta.get("high_open") else meta["high"] + 1, "is out of range"))
        for bad, problem in wrong:
            raw = {"name": "t", "mode": mode}
            set_dotted(raw, dotted, bad)
            with pytest.raises(ValueError, match=rf"key '{re.escape(dotted)}' = .* {problem}"):
                JobConfig.from_dict(raw)
    assert len(_settings()) > 30  # the walk above found the tables' fields


@pytest.mark.parametrize("prefix, cls", _tables(), ids=lambda x: x if isinstance(x, str) else "")
def test_an_unknown_key_is_refused_naming_the_fields(prefix, cls):
    allowed = [f.name for f in fields(cls) if (cls, f.name) != (PPOSettings, "kwargs")]
    if cls is PPOSettings:
        allowed += list(PPO_KEYWORDS)
    raw: dict[str, Any] = {"name": "t"}
    set_dotted(raw, prefix + "no_such_key", 1)
    with pytest.raises(ValueError, match=re.escape(f"key '{prefix}no_such_key' is unknown (allowed: {', '.join(allowed)})")):
        JobConfig.from_dict(raw)


def test_command_line_overrides_set_any_job_key_and_are_validated_as_the_file_is(tmp_path):
    from slimebot.runlog.config_keys import parse_overrides

    overrides = parse_overrides(["ppo.learning_rate=3e-4", "seed=4", "env.reward=shaped", "mode=2v2",
                                 "ppo.policy_kwargs.net_arch=[32, 32]", 'name="lr-check"'])
    assert overrides == {"ppo.learning_rate": 3e-4, "seed": 4, "env.reward": "shaped", "mode": "2v2",
                         "ppo.policy_kwargs.net_arch": [32, 32], "name": "lr-check"}
    job = tmp_path / "job.toml"
    job.write_text('mode = "1v1"\n[curriculum]\ndelta = 500\n')
    config = JobConfig.load(job, overrides)
    assert (config.ppo.kwargs["learning_rate"], config.seed, config.env.reward, config.mode) == (3e-4, 4, "shaped", "2v2")
    assert config.curriculum.eval_episodes == 30  # set before the one validation: the mode's defaults follow
    with pytest.raises(ValueError, match=r"job.toml with ppo.learning_rate='fast': key 'ppo.learning_rate' must be a number"):
        JobConfig.load(job, parse_overrides(["ppo.learning_rate=fast"]))
    with pytest.raises(ValueError, match=r"key 'curriculum.delat' is unknown; did you mean 'delta'\?"):
        JobConfig.load(job, parse_overrides(["curriculum.delat=800"]))
    for bad in ("seed", "=4", "ppo..lr=1"):
        with pytest.raises(ValueError, match=r"must be KEY=VALUE with a dotted job key, e.g. ppo.learning_rate=3e-4"):
            parse_overrides([bad])
    with pytest.raises(ValueError, match="seed is given twice"):
        parse_overrides(["seed=1", "seed=2"])


def test_train_takes_overrides_on_the_command_line_and_refuses_a_bad_one_before_any_work(tmp_path):
    out = tmp_path / "out"
    proc = subprocess.run([sys.executable, "-m", "slimebot.orchestrator.cli", "train", "sweeps/jobs/smoke-1v1.toml",
                           "ppo.learning_rate=3e-4", "curriculum.eta=30", "--out", str(out)],
                          capture_output=True, text=True, cwd=Path(__file__).resolve().parents[1])
    assert proc.returncode == 2 and len(proc.stderr.strip().splitlines()) == 1, proc.stderr
    assert "smoke-1v1.toml with ppo.learning_rate=0.0003, curriculum.eta=30: key 'curriculum.eta'" in proc.stderr
    assert not out.exists()


def test_sweep_overrides_set_every_job_and_not_a_grid_axis(tmp_path):
    from slimebot.orchestrator.sweep import read_sweep_file

    sweep = tmp_path / "s.toml"
    sweep.write_text('[base]\nmode = "1v1"\ntotal_steps = 4096\n[grid]\nseed = [0, 1]\n[[jobs]]\nname = "extra"\n')
    jobs = read_sweep_file(sweep, {"ppo.learning_rate": 1e-3, "total_steps": 8192}).jobs
    assert len(jobs) == 3 and all(j.config["ppo"]["learning_rate"] == 1e-3 and j.config["total_steps"] == 8192
                                  for j in jobs)
    assert [j.id for j in jobs] != [j.id for j in read_sweep_file(sweep).jobs]  # other jobs: other ids
    with pytest.raises(ValueError, match=r"s.toml: seed is an axis of its \[grid\]"):
        read_sweep_file(sweep, {"seed": 4})
    with pytest.raises(ValueError, match=r"s.toml with ppo.n_steps='x', job .*: key 'ppo.n_steps' must be an integer"):
        read_sweep_file(sweep, {"ppo.n_steps": "x"})


def test_the_job_file_in_docs_training_shows_the_defaults():
    """docs/training.md's job file writes every key out: each value there is the default."""
    text = (Path(__file__).resolve().parents[1] / "docs" / "training.md").read_text()
    block = text.split("## The job file", 1)[1].split("```toml\n", 1)[1].split("```", 1)[0]
    shown = tomllib.loads(block)
    assert JobConfig.from_dict(shown).to_dict() == JobConfig.from_dict({"name": shown["name"]}).to_dict()
