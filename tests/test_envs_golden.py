"""The game's bits do not move: the core reproduces the golden trajectories of
``tests/fixtures/env-golden.json`` exactly (made by ``tools/env_golden_fixture.py`` from the
numpy core of commit f8f4cc5; committed experiment results depend on these bits)."""

from __future__ import annotations

import importlib.util
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

TOOL = Path(__file__).resolve().parents[1] / "tools" / "env_golden_fixture.py"
_spec = importlib.util.spec_from_file_location("env_golden_fixture", TOOL)
golden = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(golden)
WANT = json.loads(golden.FIXTURE.read_text())


def test_the_fixture_covers_every_case():
    assert WANT["every"] == golden.EVERY and sorted(WANT["cases"]) == sorted(golden.CASES)


@pytest.mark.parametrize("name", sorted(golden.CASES))
def test_the_core_reproduces_the_golden_trajectory(name):
    got, want = golden.play(name), WANT["cases"][name]
    first = next((i for i, (a, b) in enumerate(zip(got, want)) if a != b), None)
    assert first is None, f"{name}: the bits part between steps {first * golden.EVERY + 1} and {(first + 1) * golden.EVERY}"
    assert len(got) == len(want)


def test_the_same_functions_run_as_plain_python_play_the_same_bits():
    """NUMBA_DISABLE_JIT=1 runs the phases as the Python they are written in: the compiled
    step adds nothing of its own (no contraction into FMA, no reordering)."""
    code = ("import importlib.util, json, sys\n"
            f"spec = importlib.util.spec_from_file_location('golden', {str(TOOL)!r})\n"
            "golden = importlib.util.module_from_spec(spec); spec.loader.exec_module(golden)\n"
            "want = json.loads(golden.FIXTURE.read_text())['cases']\n"
            "sys.exit(any(golden.play(name) != want[name] for name in ('1v1-d7.3-n1', '2v2-d24-n1')))\n")
    env = dict(os.environ, NUMBA_DISABLE_JIT="1")
    done = subprocess.run([sys.executable, "-W", "ignore", "-c", code], env=env, capture_output=True, text=True,
                          timeout=120)
    assert done.returncode == 0, done.stderr[-2000:]
