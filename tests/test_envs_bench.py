"""``slimebot bench env``: the command runs and its --json output has the contract's shape."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path


def _bench(*args: str) -> subprocess.CompletedProcess:
    command = [sys.executable, "-m", "slimebot.orchestrator.cli", "bench", "env", "--repeats", "1", "--seconds", "0.01", *args]
    return subprocess.run(command, capture_output=True, text=True, timeout=120)


def test_bench_env_json_is_one_object_with_every_size():
    done = _bench("--json")
    assert done.returncode == 0, done.stderr
    result = json.loads(done.stdout)  # exactly one JSON object on stdout
    for mode in ("env_steps_per_s", "2v2"):
        assert set(result[mode]) == {"1", "64", "256", "1024"}
        assert all(rate > 0 for rate in result[mode].values())
    # the gymnasium vector env (one batched core) beside gymnasium's SyncVectorEnv of one-game envs
    assert set(result["gymnasium"]) == {"vector_entry_point", "sync"}
    for figures in result["gymnasium"].values():
        assert set(figures) == {"64", "256"} and all(rate > 0 for rate in figures.values())


def test_bench_env_table_and_bad_input():
    done = _bench()
    assert done.returncode == 0, done.stderr
    assert "1v1" in done.stdout and "2v2" in done.stdout and "1024" in done.stdout
    assert "vector_entry_point" in done.stdout and "sync" in done.stdout
    bad = subprocess.run([sys.executable, "-m", "slimebot.orchestrator.cli", "bench", "env", "--repeats", "0"],
                         capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2 and "--repeats must be >= 1" in bad.stderr


FAKE_REFERENCE = '''
import gym
import numpy as np
from gym import spaces
from gym.utils import seeding
from gym.envs.registration import register
import cv2


class VolleyBotEnv(gym.Env):
    """A stand-in for the author's env: its imports and its step's shape, 40-step episodes."""

    def __init__(self, training=False, update=False):
        self.action_space = spaces.MultiBinary(5)
        self.t = 0

    def reset(self):
        self.t = 0
        return np.zeros(18)

    def step(self, action):
        self.t += 1
        return np.zeros(18), 0.0, self.t >= 40, {}
'''


def test_bench_env_against_the_reference_and_an_old_checkout(tmp_path):
    (tmp_path / "environments").mkdir()
    (tmp_path / "environments" / "volleybot.py").write_text(FAKE_REFERENCE)
    old = Path(__file__).resolve().parents[1]  # this checkout stands in for an old one
    done = _bench("--json", "--reference", str(tmp_path), "--old", str(old))
    assert done.returncode == 0, done.stderr
    result = json.loads(done.stdout)
    assert set(result["one_game"]) == {"gym_make", "reference"} and all(r > 0 for r in result["one_game"].values())
    assert set(result["old"]["env_steps_per_s"]) == {"1", "64", "256"} and result["old"]["gym_make"] > 0
    table = _bench("--reference", str(tmp_path))
    assert table.returncode == 0 and "the author's volleybot.py" in table.stdout
    missing = _bench("--reference", str(tmp_path / "nowhere"))
    assert missing.returncode == 2 and "no volleybot.py there" in missing.stderr
