"""tools/compare_arms.py: two arms of the depth-0 cell, by the log-rank test the claims use."""

from __future__ import annotations

import importlib.util
import subprocess
import sys
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parent.parent
TOOL = REPO / "tools" / "compare_arms.py"
FIXTURE = REPO / "tests" / "fixtures" / "claims-smoke"


def load_tool():
    spec = importlib.util.spec_from_file_location("compare_arms", TOOL)
    module = importlib.util.module_from_spec(spec)
    sys.modules["compare_arms"] = module   # its dataclasses look their module up there
    spec.loader.exec_module(module)
    return module


def arm(tool, name, steps, observed=True):
    steps = np.asarray(steps, float)
    return tool.Arm(name, list(range(len(steps))), steps, np.full(len(steps), observed))


def test_the_faster_arm_is_named_only_where_the_test_separates_them():
    tool = load_tool()
    rng = np.random.default_rng(0)
    early = arm(tool, "early", rng.uniform(1e6, 2e6, 10))
    late = arm(tool, "late", rng.uniform(8e6, 12e6, 10))
    assert tool.compare(early, late).faster == "early"
    assert tool.compare(late, early).faster == "early"
    assert tool.compare(early, late).p < 0.05
    # the same times: nothing tells them apart
    same = tool.compare(early, arm(tool, "again", early.steps))
    assert same.faster is None and same.p > 0.9
    # censored seeds (never got there by 20M) are slower than any that got there
    never = arm(tool, "never", np.full(10, 20e6), observed=False)
    assert tool.compare(never, late).faster == "late"


def test_the_command_reads_a_sweep_s_depth_0_seeds_as_the_claims_do():
    done = subprocess.run([sys.executable, str(TOOL), "--a", str(FIXTURE), "--b", str(FIXTURE)],
                          capture_output=True, text=True, cwd=REPO, timeout=120)
    assert done.returncode == 0, done.stderr[-2000:]
    lines = done.stdout.splitlines()
    # the fixture's two depth-0 seeds: seed 0 reaches 2500 at 802,816 steps, seed 8 stops short
    assert "1 of 2 seeds got there" in lines[1] and "seed 0 0.803M" in lines[1] and "(did not)" in lines[1]
    assert lines[-1] == "claims-smoke and claims-smoke cannot be told apart (log-rank p = 1)"
