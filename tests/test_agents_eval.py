"""``slimebot eval``: a finished job's final policy evaluated at chosen depths, logged as /eval/recall."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys

import numpy as np
import pytest

from slimebot.agents.config import JobConfig
from slimebot.agents.eval_cli import evaluate_saved
from slimebot.agents.job import run_job
from slimebot.agents.portable_floats import cpu_supports_portable_floats
from slimebot.results.loaders import load_job
from slimebot.runlog.format import JOB_TOML, RECALL, RECALL_DIR, read_log_dir
from tests.test_agents_job import small_job


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    """A finished small job (one rollout), trained once; each test evaluates a copy of it."""
    job = tmp_path_factory.mktemp("trained") / "small"
    run_job(small_job(total_steps=2_048), job)
    return job


def test_eval_logs_the_final_policy_at_each_depth_and_the_loaders_read_it(trained, tmp_path):
    job = tmp_path / "small"
    shutil.copytree(trained, job)
    first = evaluate_saved(job, [0.0, 24.0], episodes=3)
    assert [p["depth"] for p in first] == [0.0, 24.0] and all(p["n_episodes"] == 3 for p in first)
    assert all(p["step"] == 2_048 for p in first)
    again = evaluate_saved(job, [0.0, 24.0], episodes=3)                 # the same games: the same numbers
    assert [{**p, "wall": None} for p in again] == [{**p, "wall": None} for p in first]
    assert len(list((job / RECALL_DIR).glob("segment-*.mcap"))) == 2      # one segment per run
    table = load_job(job).tables[RECALL]
    assert list(table["depth"]) == [0.0, 24.0] * 2
    assert np.allclose(table["mean_length"][:2], [p["mean_length"] for p in first])


def test_eval_refuses_an_unfinished_job_and_bad_depths(tmp_path):
    with pytest.raises(FileNotFoundError, match="final model"):
        evaluate_saved(tmp_path, [0.0])
    proc = subprocess.run([sys.executable, "-m", "slimebot.orchestrator.cli", "eval", "--help"], capture_output=True, text=True)
    assert proc.returncode == 0 and "--depths" in proc.stdout


def test_eval_of_a_portable_job_runs_with_portable_floats(trained, tmp_path):
    """Its recall numbers are then the same on any x86-64 CPU with AVX2; a process whose
    torch loaded without the settings is refused, naming them."""
    job = tmp_path / "small"
    shutil.copytree(trained, job)
    toml = job / JOB_TOML
    toml.write_text(toml.read_text().replace("portable_floats = false", "portable_floats = true"))
    assert JobConfig.of_job(job).portable_floats
    with pytest.raises(ValueError, match="portable_floats"):   # this test process's torch is not pinned
        evaluate_saved(job, [0.0], episodes=1)
    supported, why = cpu_supports_portable_floats()
    if not supported:
        pytest.skip(why)
    proc = subprocess.run([sys.executable, "-m", "slimebot.orchestrator.cli", "eval", str(job), "--depths", "0", "--episodes", "1"],
                          capture_output=True, text=True, env={**os.environ, "ATEN_CPU_CAPABILITY": ""})
    assert proc.returncode == 0, proc.stderr
    [record] = [r.payload for r in read_log_dir(job / RECALL_DIR, [RECALL])]
    floats = record["wall"]["floats"]
    assert floats["portable"] == "yes" and floats["torch_kernels"] == "AVX2" and floats["torch_threads"] == "1"
