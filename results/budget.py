"""What a sweep's own speed says about bigger budgets: per-job rates from the logs, and the
wall time of the thesis's full program projected onto N cores.

A job's rate is its steps over the wall-clock time between its first and last logged
training episode (``log_time_ns``), so it includes evaluations and checkpoints, and is the
rate of one job on one core (jobs run with one torch thread each). Rates are summarised
per experiment (the median over jobs). The projection assumes one job per core, the jobs
packed longest first, and nothing else: the wall time is the larger of the total work
over the cores and the longest single job.
"""

from __future__ import annotations

import heapq

import numpy as np
import pandas as pd

from slimebot.results.experiments import EXPERIMENTS, INCREMENTAL, STATIONARY, TEAM_2D, TEAM_3D
from slimebot.results.loaders import Sweep
from slimebot.runlog.format import EPISODE
from slimebot.runlog.game import HORIZON_1V1

# The thesis's program (chapter 8): jobs and steps per job for each experiment.
THESIS_PROGRAM = {
    STATIONARY: (5, HORIZON_1V1),       # depths 0, 4, 6, 8, 24
    INCREMENTAL: (120, HORIZON_1V1),    # 4 deltas x 3 etas x 10 seeds
    TEAM_2D: (2, 40_000_000),           # common, shaped
    TEAM_3D: (2, 200_000_000),          # common, shaped
}
CORES = (2, 16, 128, 1024)


def job_rates(sweep: Sweep) -> pd.DataFrame:
    """One row per job with at least two logged episodes: experiment, steps, wall seconds, steps/s."""
    rows = []
    experiment = sweep.jobs.set_index("job_id")["experiment"]
    for job in sweep.jobs["job_id"]:
        ep = sweep.job_topic(EPISODE, job)
        if len(ep) < 2:
            continue
        seconds = (int(ep["log_time_ns"].iloc[-1]) - int(ep["log_time_ns"].iloc[0])) / 1e9
        steps = float(ep["step"].iloc[-1] - ep["step"].iloc[0])
        if seconds > 0:
            rows.append({"job_id": job, "experiment": experiment[job], "steps": steps, "seconds": seconds,
                         "steps_per_s": steps / seconds})
    return pd.DataFrame(rows, columns=["job_id", "experiment", "steps", "seconds", "steps_per_s"])


def pack(durations: list[float], cores: int) -> float:
    """Wall time of independent jobs on ``cores`` workers, longest first onto the least loaded."""
    loads = [0.0] * min(cores, max(len(durations), 1))
    for d in sorted(durations, reverse=True):
        heapq.heappush(loads, heapq.heappop(loads) + d)
    return max(loads)


def projection(sweep: Sweep, program: dict[str, tuple[int, int]] = THESIS_PROGRAM,
               cores: tuple[int, ...] = CORES) -> tuple[pd.DataFrame, pd.DataFrame]:
    """The measured rates per experiment, and the program's wall time on each number of cores.

    Experiments this sweep has no rate for are left out of the projection (and named in
    the rates table as unmeasured)."""
    rates = job_rates(sweep)
    per = []
    durations = []
    for experiment in EXPERIMENTS:
        n_jobs, steps = program.get(experiment, (0, 0))
        measured = rates[rates["experiment"] == experiment]["steps_per_s"]
        rate = float(measured.median()) if len(measured) else np.nan
        per.append({"experiment": experiment, "jobs measured": len(measured), "median steps/s per job": rate,
                    "thesis jobs": n_jobs, "steps per job": steps,
                    "hours per job": steps / rate / 3600 if rate == rate and rate > 0 else np.nan})
        if rate == rate and rate > 0:
            durations += [steps / rate] * n_jobs
    wall = pd.DataFrame([{"cores": c, "hours": pack(durations, c) / 3600} for c in cores])
    return pd.DataFrame(per), wall


def projection_markdown(sweep: Sweep) -> str:
    per, wall = projection(sweep)
    lines = ["| experiment | jobs measured | median steps/s per job | thesis: jobs x steps | hours per thesis job |",
             "|---|---:|---:|---|---:|"]
    for r in per.to_dict("records"):
        rate = f"{r['median steps/s per job']:,.0f}" if r["median steps/s per job"] == r["median steps/s per job"] else "not measured"
        hours = f"{r['hours per job']:.1f}" if r["hours per job"] == r["hours per job"] else "-"
        lines.append(f"| {r['experiment']} | {r['jobs measured']} | {rate} | {r['thesis jobs']} x "
                     f"{r['steps per job'] / 1e6:g}M | {hours} |")
    total = sum(n * s for n, s in THESIS_PROGRAM.values())
    lines += ["", f"The thesis's program ({total / 1e9:.2f} billion steps) at these rates, one job per core "
              "(longest first; the longest job bounds it):", "",
              "| cores | wall time |", "|---:|---:|"]
    for r in wall.to_dict("records"):
        lines.append(f"| {r['cores']:,} | {r['hours']:,.1f} h |")
    lines += ["", "Rates are wall-clock, measured from the logs of this sweep's jobs (steps between their first and "
              "last training episode over the time between them), on the machine and with the load it had; the "
              "experiments not measured are left out of the projection."]
    return "\n".join(lines)
