"""A program of training jobs projected onto N cores: the one projection that the report's
budget section (:mod:`slimebot.results.budget`), ``slimebot bench train`` and ``slimebot bench sweep
--project`` (``slimebot.orchestrator.cluster``, which adds the launcher's and the filesystem's limits)
all make.

A program is the jobs of some sweep files; the thesis's (chapter 8) is
``sweeps/thesis-*.toml``, the reproduction's ``sweeps/repro.toml`` (:data:`PROGRAMS`). Each
job takes its steps at a rate given for it; the jobs run one per core, packed longest first
onto the least loaded core (:func:`pack`), so the wall time is at least the longest job and
at least the total core-time over the cores.
"""

from __future__ import annotations

import heapq
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Iterable, Sequence

from slimebot.results.experiments import experiment_of
from slimebot.runlog.config_keys import read_toml
from slimebot.runlog.duration import HOUR_S
from slimebot.runlog.sweepfile import expand_jobs

SWEEPS_DIR = Path(__file__).resolve().parents[1] / "sweeps"
# The cores a program is projected onto: the development machine's, and clusters of three sizes.
DEVELOPMENT_CORES = 2
CLUSTER_CORES = (16, 128, 1024)
PROGRAMS: dict[str, tuple[str, ...]] = {
    "thesis": ("thesis-stationary.toml", "thesis-incremental.toml", "thesis-team-2d.toml", "thesis-team-3d.toml"),
    "repro": ("repro.toml",),
}


@dataclass(frozen=True)
class ProgramJob:
    """What a projection needs of one job of a program."""

    experiment: str  # results.experiments' name for it
    mode: str
    preset: str
    steps: int
    checkpoints: int  # checkpoint writes: one every checkpoint_every steps, and one at the end

    @classmethod
    def of(cls, config: dict[str, Any]) -> ProgramJob:
        """The job of a config that states its mode, steps, checkpoint interval and preset
        (a resolved one, or a shipped program's as its sweep file writes it)."""
        return cls(experiment=experiment_of(config), mode=config["mode"], preset=config["ppo"]["preset"],
                   steps=config["total_steps"], checkpoints=config["total_steps"] // config["checkpoint_every"] + 1)


def program_files(name: str) -> list[Path]:
    """The sweep files of the program :data:`PROGRAMS` calls ``name``."""
    return [SWEEPS_DIR / file for file in PROGRAMS[name]]


def shipped_program(name: str) -> list[ProgramJob]:
    """Every job of a shipped program, read from its sweep files as they write it (without
    the trainer's validation, which ``tests/test_results_budget.py`` shows they pass
    unchanged: each states what :meth:`ProgramJob.of` reads)."""
    return [ProgramJob.of(raw) for path in program_files(name)
            for _, raw in expand_jobs(read_toml(path, "sweep file"), path, default_name=path.stem)]


def pack(durations: Sequence[float], cores: int) -> float:
    """Wall time of independent jobs on ``cores`` workers, longest first onto the least loaded."""
    loads = [0.0] * min(cores, max(len(durations), 1))
    for d in sorted(durations, reverse=True):
        heapq.heappush(loads, heapq.heappop(loads) + d)
    return max(loads)


def job_seconds(jobs: Iterable[ProgramJob], steps_per_s: Callable[[ProgramJob], float],
                overhead_s: float = 0.0) -> list[float]:
    """Each job's wall time: its steps at its rate, plus ``overhead_s`` (what running it costs beyond its steps)."""
    return [job.steps / steps_per_s(job) + overhead_s for job in jobs]


def project(jobs: Sequence[ProgramJob], steps_per_s: Callable[[ProgramJob], float],
            cores: Iterable[int]) -> dict[str, Any]:
    """The program's steps, core-hours, and wall hours on each number of ``cores`` (by
    :func:`pack`), every job at ``steps_per_s(job)``."""
    durations = job_seconds(jobs, steps_per_s)
    return {"steps": sum(job.steps for job in jobs), "core_hours": sum(durations) / HOUR_S,
            "wall_hours": {n: pack(durations, n) / HOUR_S for n in cores}}
