"""Hold a training job at a chosen step, in the processes a test starts.

A test that stops, kills or cancels a running job must act while the job runs, at a known
point, however fast the machine: a job that a test waits for by time can end first on a
fast one. With this folder first on ``PYTHONPATH`` and, in the environment,

    SLIMEBOT_TEST_HOLD_DIR=<folder>   SLIMEBOT_TEST_HOLD_AT=6144[,10240...]

every Python process the test starts (launcher, workers, Dask workers, job processes)
imports this module at start-up (Python's ``sitecustomize``), and a job whose rollout
takes it to or past one of those steps, after that rollout's update and before any
checkpoint, writes ``<folder>/<key of its folder>-<step>.held`` (holding its folder's path)
and waits there until

- it is asked to stop (SIGTERM, SIGINT, a cancel or a lost lease: the job's own stop), or
- ``<folder>/<key of its sweep folder>.release`` exists (:func:`release`), or
- it is killed, or
- ``HOLD_LIMIT_S`` pass (a test that failed before it acted leaves no job held for good).

A job holds at each step once in its folder's life: run again (resumed, or a new try), it
goes past. Nothing of the job changes: holding only waits, so a held job's bits are an
unheld one's. Without the two variables this module does nothing.
"""

from __future__ import annotations

import hashlib
import importlib.abc
import importlib.util
import os
import sys
import time
from pathlib import Path

HOLD_DIR, HOLD_AT = "SLIMEBOT_TEST_HOLD_DIR", "SLIMEBOT_TEST_HOLD_AT"
HOLD_LIMIT_S = 300


def key(folder: Path | str) -> str:
    return hashlib.sha1(str(Path(folder).resolve()).encode()).hexdigest()[:16]


def environment(folder: Path, *steps: int) -> dict[str, str]:
    """This process's environment plus what makes the processes started with it hold."""
    path = [str(Path(__file__).resolve().parent), *filter(None, [os.environ.get("PYTHONPATH")])]
    return {**os.environ, "PYTHONPATH": os.pathsep.join(path), HOLD_DIR: str(folder),
            HOLD_AT: ",".join(str(s) for s in steps)}


def held(folder: Path, sweep_dir: Path, step: int) -> list[str]:
    """The ids (folder names) of the jobs of ``sweep_dir`` that have held at ``step``."""
    jobs = [Path(p.read_text()) for p in Path(folder).glob(f"*-{step}.held")]
    return sorted(job.name for job in jobs if key(job.parent) == key(sweep_dir))


def release(folder: Path, sweep_dir: Path) -> None:
    """Let every job of ``sweep_dir`` go past its holds, now and from now on."""
    (Path(folder) / f"{key(sweep_dir)}.release").touch()


def _hold(job, step: int, folder: Path) -> None:
    marker = folder / f"{key(job.out_dir)}-{step}.held"
    if marker.exists():
        return  # held there once already (an earlier run of this job's folder)
    marker.with_suffix(".tmp").write_text(str(job.out_dir.resolve()))
    marker.with_suffix(".tmp").rename(marker)
    released = folder / f"{key(job.out_dir.parent)}.release"
    deadline = time.monotonic() + HOLD_LIMIT_S
    while job.stop_requested is None and not released.exists() and time.monotonic() < deadline:
        time.sleep(0.02)


def _install(module) -> None:
    """Wrap ``TrainingJob.rollout_and_update`` of ``slimebot.agents.job``."""
    folder, steps = Path(os.environ[HOLD_DIR]), [int(s) for s in os.environ[HOLD_AT].split(",")]
    rollout_and_update = module.TrainingJob.rollout_and_update

    def rollout_update_and_hold(job) -> None:
        before = job.counters.steps_done
        rollout_and_update(job)
        for step in steps:
            if before < step <= job.counters.steps_done:
                _hold(job, step, folder)

    module.TrainingJob.rollout_and_update = rollout_update_and_hold


class _WrapTheJobModule(importlib.abc.MetaPathFinder):
    """Finds ``slimebot.agents.job`` as usual, and wraps it once it has run."""

    def find_spec(self, name, path, target=None):
        if name != "slimebot.agents.job":
            return None
        sys.meta_path.remove(self)
        spec = importlib.util.find_spec(name)
        exec_module = spec.loader.exec_module

        def exec_then_wrap(module) -> None:
            exec_module(module)
            _install(module)

        spec.loader.exec_module = exec_then_wrap
        return spec


if os.environ.get(HOLD_DIR) and os.environ.get(HOLD_AT):
    sys.meta_path.insert(0, _WrapTheJobModule())
