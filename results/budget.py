"""What a sweep's own speed says about bigger budgets: per-job rates from the logs, and the
wall time of the thesis's full program (its sweep files, ``sweeps/thesis-*.toml``)
projected onto N cores.

A job's rate is its steps over the wall-clock time between its first and last logged
training episode (``log_time_ns``), so it includes evaluations and checkpoints, and is the
rate of one job on one core (jobs run with one torch thread each). Rates are summarised
per experiment (the median over jobs). The projection (:mod:`slimebot.results.projection`) assumes
one job per core, the jobs packed longest first, and nothing else: the wall time is the
larger of the total work over the cores and the longest single job.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from slimebot.results.experiments import EXPERIMENTS
from slimebot.results.loaders import Sweep
from slimebot.results.projection import CLUSTER_CORES, DEVELOPMENT_CORES, ProgramJob, project, shipped_program
from slimebot.runlog.duration import HOUR_S
from slimebot.runlog.format import EPISODE

CORES = (DEVELOPMENT_CORES, *CLUSTER_CORES)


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


def projection(sweep: Sweep, program: list[ProgramJob] | None = None,
               cores: tuple[int, ...] = CORES) -> tuple[pd.DataFrame, pd.DataFrame]:
    """The measured rates per experiment, and the ``program``'s (default: the thesis's) wall
    time on each number of cores, each job at its experiment's median rate.

    Experiments this sweep has no rate for are left out of the projection (and named in
    the rates table as unmeasured)."""
    program = shipped_program("thesis") if program is None else program
    rates = job_rates(sweep)
    per = []
    measured_rates = {}
    for experiment in EXPERIMENTS:
        jobs = [job for job in program if job.experiment == experiment]
        steps = max((job.steps for job in jobs), default=0)  # the jobs' steps (the longest's, where they differ)
        measured = rates[rates["experiment"] == experiment]["steps_per_s"]
        rate = float(measured.median()) if len(measured) else np.nan
        per.append({"experiment": experiment, "jobs measured": len(measured), "median steps/s per job": rate,
                    "thesis jobs": len(jobs), "steps per job": steps,
                    "hours per job": steps / rate / HOUR_S if rate == rate and rate > 0 else np.nan})
        if rate == rate and rate > 0:
            measured_rates[experiment] = rate
    projected = project([job for job in program if job.experiment in measured_rates],
                        lambda job: measured_rates[job.experiment], cores)
    wall = pd.DataFrame([{"cores": c, "hours": projected["wall_hours"][c]} for c in cores])
    return pd.DataFrame(per), wall


def projection_markdown(sweep: Sweep) -> str:
    try:
        program = shipped_program("thesis")
    except FileNotFoundError as missing:   # an installed wheel carries no sweeps/: the program's files live in a checkout
        return f"The thesis's program cannot be projected here: its sweep files are not installed ({missing})."
    per, wall = projection(sweep, program)
    lines = ["| experiment | jobs measured | median steps/s per job | thesis: jobs x steps | hours per thesis job |",
             "|---|---:|---:|---|---:|"]
    for r in per.to_dict("records"):
        rate = f"{r['median steps/s per job']:,.0f}" if r["median steps/s per job"] == r["median steps/s per job"] else "not measured"
        hours = f"{r['hours per job']:.1f}" if r["hours per job"] == r["hours per job"] else "-"
        lines.append(f"| {r['experiment']} | {r['jobs measured']} | {rate} | {r['thesis jobs']} x "
                     f"{r['steps per job'] / 1e6:g}M | {hours} |")
    total = sum(job.steps for job in program)
    lines += ["", f"The thesis's program ({total / 1e9:.2f} billion steps) at these rates, one job per core "
              "(longest first; the longest job bounds it):", "",
              "| cores | wall time |", "|---:|---:|"]
    for r in wall.to_dict("records"):
        lines.append(f"| {r['cores']:,} | {r['hours']:,.1f} h |")
    lines += ["", "Rates are wall-clock, measured from the logs of this sweep's jobs (steps between their first and "
              "last training episode over the time between them), on the machine and with the load it had; the "
              "experiments not measured are left out of the projection."]
    return "\n".join(lines)
