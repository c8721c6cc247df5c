"""What the whole session shares: the game's step and the compiled learner's kernels
compiled once (or loaded from numba's cache) before any test starts worker processes, so
that they all load the cached machine code rather than each compiling it on a fresh
checkout (slimebot.envs.jit, slimebot.agents.kernels); and the two
smoke jobs, trained once for the session; and ``hold``, which holds the jobs of the
processes a test starts at chosen steps (``tests/hold/sitecustomize.py``)."""

from __future__ import annotations

import importlib.util
import subprocess
import sys
import time
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]

SMOKE_JOB_FILES = {"1v1": REPO / "sweeps" / "jobs" / "smoke-1v1.toml", "2v2": REPO / "sweeps" / "jobs" / "smoke-2v2.toml"}
_MEASURED = ("import resource, sys; from slimebot.orchestrator.cli import main; rc = main(sys.argv[1:]); "
             "print('peak-rss-kb', resource.getrusage(resource.RUSAGE_SELF).ru_maxrss, file=sys.stderr); sys.exit(rc)")


def pytest_sessionstart(session) -> None:
    import numpy as np

    from slimebot.envs.core import SlimeVolleyCore

    core = SlimeVolleyCore(1)
    core.step(np.zeros((1, core.n_players, 5), dtype=np.int8))
    core.observations()
    _compile_the_learner()


def _compile_the_learner() -> None:
    """One tiny rollout, update and evaluation on the compiled path: every kernel's one signature."""
    import tempfile

    from slimebot.agents.config import JobConfig
    from slimebot.agents.evaluation import evaluate
    from slimebot.agents.job import TrainingJob
    from slimebot.agents.rollout import collect_rollout

    config = JobConfig.from_dict({"name": "warm-up", "env": {"n_games": 2},
                                  "ppo": {"preset": "parallel", "n_steps": 16, "batch_size": 16, "n_epochs": 1}})
    with tempfile.TemporaryDirectory() as folder:
        job = TrainingJob(config, Path(folder), "warm-up")
        (learner,) = job.learners
        collect_rollout(job.games, job.learners, job.opponent, 16, config.env.action_space, 0)
        learner.train(32, 1_000, {})
        evaluate(job.learners, job.opponent, job.game_config, 0.0, 2, 1, config.env.action_space)


def start_measuring_memory(job_file: Path, out: Path, *extra: str) -> subprocess.Popen:
    """``slimebot train`` in a child process that prints its peak resident memory last."""
    return subprocess.Popen([sys.executable, "-c", _MEASURED, "train", str(job_file), "--out", str(out), *extra],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def measured(process: subprocess.Popen, timeout: float = 120) -> tuple[subprocess.CompletedProcess, int]:
    """The finished process and its peak resident memory (kB; -1 if it printed none)."""
    try:
        out, err = process.communicate(timeout=timeout)
    finally:
        process.kill()  # only still running if it timed out
    proc = subprocess.CompletedProcess(process.args, process.returncode, out, err)
    peak = [int(line.split()[1]) for line in err.splitlines() if line.startswith("peak-rss-kb")]
    return proc, peak[0] if peak else -1


@pytest.fixture(scope="session")
def smoke_jobs(tmp_path_factory) -> dict[str, tuple[Path, subprocess.CompletedProcess, int]]:
    """The 1v1 and 2v2 smoke jobs, trained for real by ``slimebot train``, side by side (one
    torch thread each): by mode, (the job folder, its finished process, its peak memory in
    kB). Their end-to-end tests check the runs; the replay tests play their models. The
    folders are only read (one sweep folder, ``.parent``, holds both)."""
    root = tmp_path_factory.mktemp("smoke")
    started = {mode: start_measuring_memory(job_file, root / job_file.stem, *(["--quiet"] if mode == "2v2" else []))
               for mode, job_file in SMOKE_JOB_FILES.items()}
    return {mode: (root / SMOKE_JOB_FILES[mode].stem, *measured(process)) for mode, process in started.items()}


def _hold_module():
    spec = importlib.util.spec_from_file_location("slimebot_test_hold", REPO / "tests" / "hold" / "sitecustomize.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)  # in this process it only defines the functions (no hold variables here)
    return module


class Hold:
    """Jobs held at chosen steps, in the processes started with :meth:`environment`."""

    def __init__(self, folder: Path):
        self.folder = folder
        self._module = _hold_module()

    def environment(self, *steps: int) -> dict[str, str]:
        return self._module.environment(self.folder, *steps)

    def held(self, sweep_dir: Path, step: int) -> list[str]:
        return self._module.held(self.folder, sweep_dir, step)

    def wait(self, sweep_dir: Path, step: int, timeout: float = 180) -> list[str]:
        """The ids of the jobs of ``sweep_dir`` held at ``step``, once there is one."""
        deadline = time.monotonic() + timeout
        while not (jobs := self.held(sweep_dir, step)):
            assert time.monotonic() < deadline, f"no job of {sweep_dir} held at step {step:,} in {timeout} s"
            time.sleep(0.05)
        return jobs

    def release(self, sweep_dir: Path) -> None:
        self._module.release(self.folder, sweep_dir)


@pytest.fixture
def hold(tmp_path) -> Hold:
    folder = tmp_path / "holds"
    folder.mkdir()
    return Hold(folder)


@pytest.fixture(scope="module")
def module_hold(tmp_path_factory) -> Hold:
    """One hold folder for a module's long-lived processes (a Dask cluster's workers)."""
    return Hold(tmp_path_factory.mktemp("holds"))
