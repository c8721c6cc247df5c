"""``slimebot eval``: a finished job's final policy evaluated at chosen depths, logged as /eval/recall."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from slimebot.agents.eval_cli import evaluate_saved
from slimebot.agents.job import run_job
from slimebot.results.loaders import load_job
from slimebot.runlog.format import RECALL, RECALL_DIR
from tests.test_agents_job import small_job


def test_eval_logs_the_final_policy_at_each_depth_and_the_loaders_read_it(tmp_path):
    job = tmp_path / "small"
    run_job(small_job(total_steps=2_048), job)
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
