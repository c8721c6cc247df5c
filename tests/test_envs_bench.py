"""``slimebot bench env``: the command runs and its --json output has the contract's shape."""

from __future__ import annotations

import json
import subprocess
import sys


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
