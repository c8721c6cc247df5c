"""The thesis's findings (chapter 8) as checks computed from a sweep's logs.

Each finding is one :class:`Claim`: the thesis's statement (section and figure), a test
phrased so that the logs can decide it, and a function that measures the quantity and
gives a verdict:

- **holds**: the logs show what the thesis reports, by the test's own definition;
- **does not hold**: they show otherwise;
- **not enough data**: too few seeds, or too few steps (jobs still running, or budgets
  shorter than the test needs), to decide either way. The reason says which.

How a verdict is reached, for the tests over seeds: every seed's outcome is yes, no or
undecided (a job still running, or one whose budget ended before the step the test
needs). A verdict is given only where it would be the same whatever the undecided seeds
turn out to be; otherwise the claim is "not enough data" and names the undecided jobs.
A test that needs a share of the seeds needs at least two of them ("mostly": at least 2/3).

Negative findings (no progress, fails to adapt) are judged against a control in the same
sweep where one exists: "depth 24 shows no progress" means nothing in a budget too short
for depth 0 to be learned, so the test asks for a budget at least twice the time the
depth-0 seeds needed. Where the thesis gives only its own horizon (20M steps for 1v1, 40M
for 2v2), a "no" needs a run that long; a "yes" seen earlier counts at once.

Findings about behaviour (the 2v2 teammates' contacts and positions) are judged on teams
in the state the thesis describes them in, playing near-optimally, or at its horizon: a
team still learning is undecided.

The thresholds are constants below, each with the reason it has its value.
"""

from __future__ import annotations

import functools
import math
from dataclasses import asdict, dataclass, field
from typing import Callable

import numpy as np
import pandas as pd

from envs.curriculum import MAX_DEPTH
from results.experiments import INCREMENTAL, STATIONARY, TEAM_2D, TEAM_3D, flatten_config
from results.curves import episode_curve, on_grid, step_grid
from results.figures import FigureOptions, Runs, experiment_runs, fmt, millions
from results.loaders import Sweep
from results.survival import durations, kaplan_meier
from results.table import DEFAULT_THRESHOLD, job_times
from runlog.format import EPISODE, EVAL, INCREMENT

HOLDS, DOES_NOT_HOLD, NOT_ENOUGH = "holds", "does not hold", "not enough data"
VERDICTS = (HOLDS, DOES_NOT_HOLD, NOT_ENOUGH)

NEAR_OPTIMAL = DEFAULT_THRESHOLD   # 2500: "close to the optimal episode length of 3000" (section 8.1.2)
LEFT_RANDOM_PLAY = 1000.0          # random play lasts about 430-450 steps; over 1,000 is a rally game
MOSTLY = 2.0 / 3.0                 # "mostly", "on average", "the seeds do": at least 2/3 of them
MIN_SEEDS = 2                      # a share of one seed is an anecdote
SPREAD_SEEDS = 3                   # "the spread over seeds is wide" needs three seeds in a cell
CONTROL_FACTOR = 2.0               # a negative needs twice the steps the positive control needed
FAR_LONGER = 2.0                   # "far longer episodes": at least twice as long
DIVERGED = 1.5                     # contacts of one teammate at least 1.5x the other's
CLOSE = 1.25                       # contacts within 25% of each other
VANISHED = 0.05                    # at most 5% of an episode's steps in the teammate's region
LATE_FRACTION = 0.25               # 2v2 behaviour: the last quarter of each run's episodes
DIP_WINDOW = 200_000               # steps of training episodes before / after an increment
DIAMETER = 3.0                     # the player's diameter (section 8.1.2)
HORIZON_1V1 = 20_000_000           # the thesis's budget per single-agent run
HORIZON_2V2 = 40_000_000           # the thesis's common-reward 2v2 runs (the shaped one went to 200M)
DEPTH0_BY = 4_000_000              # "before 4 million timesteps the agent was already playing optimally"
BOOTSTRAP = 2000


@dataclass
class ClaimResult:
    """One row of the claims table."""

    id: str
    section: str
    figures: str
    statement: str
    test: str
    measured: str
    verdict: str
    reason: str = ""
    seeds: int = 0
    values: dict = field(default_factory=dict)


@dataclass(frozen=True)
class Claim:
    id: str
    section: str
    figures: str
    statement: str
    test: str
    check: Callable[["Facts"], tuple[str, str, str, int, dict]]   # -> verdict, reason, measured, seeds, values


_REGISTERED: list[Claim] = []


def claim(id: str, section: str, figures: str, statement: str, test: str):
    """Register the decorated check as the claim ``id``: the thesis's ``statement`` (its
    ``section`` and ``figures``) and the ``test`` that decides it, written above the check."""
    def register(check: Callable[["Facts"], tuple[str, str, str, int, dict]]):
        _REGISTERED.append(Claim(id, section, figures, statement, test, check))
        return check
    return register


# ----------------------------------------------------------------------------- per-job facts

def first_step_reaching(evals: pd.DataFrame, length: float, min_depth: float | None = None) -> float:
    """The step of the first evaluation with mean length above ``length`` (at ``min_depth`` or
    deeper, if given); NaN if there is none."""
    if not len(evals):
        return np.nan
    hit = evals["mean_length"] > length
    if min_depth is not None:
        hit &= evals["depth"] >= min_depth
    return float(evals.loc[hit, "step"].iloc[0]) if hit.any() else np.nan


class Facts:
    """What the claims read of a sweep: the jobs of each experiment, and per-job measures."""

    def __init__(self, sweep: Sweep):
        self.sweep = sweep
        jobs = sweep.jobs.set_index("job_id")
        self.steps_done = jobs["steps_done"].astype(int).to_dict()
        self.budget = {j: int(sweep.configs[j].get("total_steps", 0)) for j in jobs.index}
        # ended: the budget is spent (a job cancelled early is not ended: its steps are too few)
        self.ended = {j: bool(jobs.loc[j, "finished"]) or self.steps_done[j] >= self.budget[j] for j in jobs.index}
        self.flat = {j: flatten_config(sweep.configs[j]) for j in jobs.index}
        self.experiment = jobs["experiment"].to_dict()
        self.mixed: dict[str, list[str]] = {}   # experiment -> keys that split it into facets
        for experiment in (STATIONARY, INCREMENTAL, TEAM_2D, TEAM_3D):
            facets = experiment_runs(sweep, experiment, FigureOptions())
            if len(facets) > 1:
                self.mixed[experiment] = [f.facet for f in facets]

    def jobs(self, experiment: str, **equal) -> list[str]:
        """Jobs of ``experiment`` whose config has these values (``curriculum__init_depth=24.0``)."""
        keys = {k.replace("__", "."): v for k, v in equal.items()}
        return sorted(j for j, e in self.experiment.items()
                      if e == experiment and all(self.flat[j].get(k) == v for k, v in keys.items()))

    def evals(self, job: str) -> pd.DataFrame:
        return self.sweep.job_topic(EVAL, job)

    def episodes(self, job: str) -> pd.DataFrame:
        return self.sweep.job_topic(EPISODE, job)

    def increments(self, job: str) -> pd.DataFrame:
        return self.sweep.job_topic(INCREMENT, job)

    def reach_outcome(self, job: str, step: float, horizon: float | None = None) -> bool | None:
        """Whether ``job`` got there (``step``, NaN if not) by ``horizon`` (default: its budget):
        ``None`` while it could still get there (running, or ended before the horizon)."""
        horizon = self.budget[job] if horizon is None else horizon
        if not math.isnan(step):
            return step <= horizon
        if self.steps_done[job] >= horizon:
            return False
        return None

    def final_depth(self, job: str) -> float:
        inc = self.increments(job)
        init = float(self.flat[job].get("curriculum.init_depth", 0.0))
        return float(inc["new_depth"].iloc[-1]) if len(inc) else init

    @functools.cached_property
    def _incremental_times(self) -> tuple[Runs | None, pd.DataFrame]:
        facets = experiment_runs(self.sweep, INCREMENTAL, FigureOptions())
        if len(facets) != 1:
            return None, pd.DataFrame()
        return facets[0], job_times(facets[0], NEAR_OPTIMAL)

    def incremental_times(self) -> tuple[Runs | None, pd.DataFrame]:
        """Eq. 6.4's per-job times of the incremental jobs (one facet only), computed once
        for all the claims that read them."""
        return self._incremental_times


# ----------------------------------------------------------------------------- verdicts

def share_verdict(outcomes: dict[str, bool | None], need: float = MOSTLY, min_seeds: int = MIN_SEEDS,
                  undecided_why: str = "") -> tuple[str, str]:
    """Holds if at least ``need`` of the seeds say yes, whatever the undecided ones turn out to be."""
    n = len(outcomes)
    if n < min_seeds:
        return NOT_ENOUGH, f"seeds: {n} job(s), the test needs at least {min_seeds}"
    yes = sum(v is True for v in outcomes.values())
    undecided = [j for j, v in outcomes.items() if v is None]
    low, high = yes / n >= need - 1e-12, (yes + len(undecided)) / n >= need - 1e-12
    if low == high:
        return (HOLDS if low else DOES_NOT_HOLD), ""
    why = undecided_why or "still running, or ended before the step the test needs"
    return NOT_ENOUGH, f"steps: {len(undecided)} of {n} job(s) undecided ({why})"


def count_text(outcomes: dict[str, bool | None], what: str) -> str:
    yes = sum(v is True for v in outcomes.values())
    undecided = sum(v is None for v in outcomes.values())
    tail = f", {undecided} undecided" if undecided else ""
    return f"{yes} of {len(outcomes)} seeds {what}{tail}"


def undecided_reason(facts: Facts, jobs: list[str], horizon: float) -> str:
    running = [j for j in jobs if not facts.ended[j]]
    short = [j for j in jobs if facts.ended[j] and facts.budget[j] < horizon]
    parts = []
    if running:
        parts.append(f"{len(running)} still running")
    if short:
        parts.append(f"budget {millions(max(facts.budget[j] for j in short))} < the {millions(horizon)} the test needs")
    return "; ".join(parts)


def km_text(est) -> str:
    def s(v):
        return millions(v) if np.isfinite(v) else "not reached"
    return f"median {s(est.median)} [{s(est.low)}, {s(est.high)}] ({est.events}/{est.n} got there)"


# ----------------------------------------------------------------------------- 8.1.1

@claim("depth-0-learned", "8.1.1", "Fig. 8.4",
       statement="In the 2D projection (depth 0) the agent plays near-optimally before 4M steps.",
       test=f"At least 2/3 of the stationary depth-0 seeds reach an evaluation mean length above {NEAR_OPTIMAL:g} "
            f"by step {millions(DEPTH0_BY)}.")
def depth0_learned(f: Facts):
    jobs = f.jobs(STATIONARY, curriculum__init_depth=0.0)
    reached = {j: first_step_reaching(f.evals(j), NEAR_OPTIMAL) for j in jobs}
    outcomes = {j: f.reach_outcome(j, reached[j], DEPTH0_BY) for j in jobs}
    verdict, reason = share_verdict(outcomes, undecided_why=undecided_reason(f, jobs, DEPTH0_BY))
    steps = [v for v in reached.values() if not math.isnan(v)]
    measured = count_text(outcomes, f"reach an evaluation mean > {NEAR_OPTIMAL:g} by {millions(DEPTH0_BY)}")
    if steps:
        measured += f"; at {', '.join(millions(s) for s in sorted(steps))}"
    return verdict, reason, measured, len(jobs), {"reached_at": reached}


def depth0_control(f: Facts) -> float:
    """The step by which every depth-0 seed that learned had learned (NaN: none learned)."""
    steps = [first_step_reaching(f.evals(j), NEAR_OPTIMAL) for j in f.jobs(STATIONARY, curriculum__init_depth=0.0)]
    steps = [s for s in steps if not math.isnan(s)]
    return max(steps) if steps else np.nan


def stays_at(f: Facts, jobs: list[str], length: float, horizon: float) -> dict[str, bool | None]:
    """Per job: True if it ran ``horizon`` steps without an evaluation above ``length``, False if it had one."""
    out = {}
    for j in jobs:
        step = first_step_reaching(f.evals(j), length)
        out[j] = False if not math.isnan(step) else (True if f.steps_done[j] >= horizon else None)
    return out


@claim("depth-24-no-progress", "8.1.1", "Fig. 8.2",
       statement="Trained from scratch at the full depth 24, the agent shows no progress.",
       test=f"At least 2/3 of the stationary depth-24 seeds have no evaluation above {LEFT_RANDOM_PLAY:g} for "
            f"{CONTROL_FACTOR:g}x the steps the slowest depth-0 seed of the sweep needed to pass {NEAR_OPTIMAL:g}.")
def depth24_no_progress(f: Facts):
    jobs = f.jobs(STATIONARY, curriculum__init_depth=MAX_DEPTH)
    control = depth0_control(f)
    if math.isnan(control):
        return NOT_ENOUGH, "steps: no depth-0 control in this sweep learned, so no budget is known to be enough", \
            f"{len(jobs)} depth-24 job(s); no depth-0 seed reached {NEAR_OPTIMAL:g}", len(jobs), {}
    horizon = CONTROL_FACTOR * control
    outcomes = stays_at(f, jobs, LEFT_RANDOM_PLAY, horizon)
    verdict, reason = share_verdict(outcomes, undecided_why=undecided_reason(f, jobs, horizon))
    best = {j: float(f.evals(j)["mean_length"].max()) if len(f.evals(j)) else np.nan for j in jobs}
    first = {j: float(f.evals(j)["mean_length"].iloc[0]) if len(f.evals(j)) else np.nan for j in jobs}
    measured = (count_text(outcomes, f"stay at or below {LEFT_RANDOM_PLAY:g} for {millions(horizon)} steps "
                                     f"(2x depth 0's {millions(control)})")
                + "; evaluation lengths first/best: " + ", ".join(f"{first[j]:.0f}/{best[j]:.0f}" for j in jobs))
    return verdict, reason, measured, len(jobs), {"best_eval": best, "control_step": control}


@claim("wider-is-slower", "8.1.1", "Fig. 8.6",
       statement="Shrunk depths are learned, the wider the slower: depth 0 before 4, 4 before 6.",
       test=f"The Kaplan-Meier median steps to an evaluation above {NEAR_OPTIMAL:g} strictly increase over "
            "depths 0, 4, 6 (a median beyond the last step counts as later than any reached one).")
def wider_slower(f: Facts):
    depths = (0.0, 4.0, 6.0)
    ests = {}
    for d in depths:
        jobs = f.jobs(STATIONARY, curriculum__init_depth=d)
        times = pd.DataFrame({"t": [first_step_reaching(f.evals(j), NEAR_OPTIMAL) for j in jobs],
                              "steps_done": [f.steps_done[j] for j in jobs]})
        ests[d] = kaplan_meier(*durations(times, "t")) if jobs else None
    measured = "; ".join(f"depth {fmt(d)}: " + (km_text(e) if e else "no jobs") for d, e in ests.items())
    seeds = min((e.n for e in ests.values() if e), default=0)
    if any(e is None or e.n < MIN_SEEDS for e in ests.values()):
        return NOT_ENOUGH, f"seeds: each of depths 0, 4 and 6 needs at least {MIN_SEEDS} jobs", measured, seeds, {}
    medians = [ests[d].median for d in depths]
    for a, b in zip(medians, medians[1:]):
        if not np.isfinite(a) and not np.isfinite(b):
            return NOT_ENOUGH, "steps: two depths' medians are beyond the last step, so they cannot be ordered", \
                measured, seeds, {"medians": medians}
        if np.isfinite(a) and np.isfinite(b) and a >= b or not np.isfinite(a) and np.isfinite(b):
            return DOES_NOT_HOLD, "", measured, seeds, {"medians": medians}
    return HOLDS, "", measured, seeds, {"medians": medians}


@claim("depth-8-barely", "8.1.1", "Fig. 8.6",
       statement="At depth 8 the agent barely progresses.",
       test=f"At least 2/3 of the stationary depth-8 seeds stay below {NEAR_OPTIMAL:g} for {CONTROL_FACTOR:g}x the "
            "steps depth 0 needed.")
def depth8_barely(f: Facts):
    jobs = f.jobs(STATIONARY, curriculum__init_depth=8.0)
    control = depth0_control(f)
    if math.isnan(control):
        return NOT_ENOUGH, "steps: no depth-0 control in this sweep learned", f"{len(jobs)} depth-8 job(s)", len(jobs), {}
    horizon = CONTROL_FACTOR * control
    outcomes = stays_at(f, jobs, NEAR_OPTIMAL, horizon)
    verdict, reason = share_verdict(outcomes, undecided_why=undecided_reason(f, jobs, horizon))
    best = {j: float(f.evals(j)["mean_length"].max()) if len(f.evals(j)) else np.nan for j in jobs}
    measured = (count_text(outcomes, f"stay below {NEAR_OPTIMAL:g} for {millions(horizon)} steps (2x depth 0's "
                                     f"{millions(control)})") + "; best evaluation lengths: "
                + ", ".join(f"{b:.0f}" for b in best.values()))
    return verdict, reason, measured, len(jobs), {"best_eval": best}


# ----------------------------------------------------------------------------- 8.1.2

@claim("incremental-reaches-24", "8.1.2", "Figs. 8.7a, 8.8a",
       statement="Incremental training from depth 0 reaches the full depth 24 (eta 1, within 20M steps).",
       test=f"At least 2/3 of the eta-1 incremental seeds (all deltas) reach depth 24 within {millions(HORIZON_1V1)} steps.")
def reaches_full_depth(f: Facts):
    runs, times = f.incremental_times()
    if runs is None:
        return mixed_or_missing(f, INCREMENTAL)
    cell = times[times["eta"] == 1.0]
    outcomes = {r["job_id"]: f.reach_outcome(r["job_id"], r["full_depth"], HORIZON_1V1) for r in cell.to_dict("records")}
    verdict, reason = share_verdict(outcomes, undecided_why=undecided_reason(f, list(outcomes), HORIZON_1V1))
    reached = cell["full_depth"].dropna()
    measured = count_text(outcomes, f"with eta 1 reach depth 24 within {millions(HORIZON_1V1)}")
    if len(reached):
        measured += f"; at {', '.join(millions(s) for s in sorted(reached))}"
    all_reached = times["full_depth"].notna().sum()
    measured += f" (all etas: {all_reached} of {len(times)})"
    return verdict, reason, measured, len(outcomes), {"full_depth": times.set_index("job_id")["full_depth"].to_dict()}


@claim("incremental-beats-stationary-24", "8.1.2", "Fig. 8.7a against Fig. 8.2",
       statement="At the same step count, incremental training plays far longer episodes at depth 24 than training "
                 "at depth 24 from scratch.",
       test=f"Over the incremental jobs at depth 24, their last evaluation's mean length is at least {FAR_LONGER:g}x the "
            "stationary depth-24 jobs' evaluation at the same step.")
def longer_than_stationary(f: Facts):
    runs, times = f.incremental_times()
    if runs is None:
        return mixed_or_missing(f, INCREMENTAL)
    stationary = f.jobs(STATIONARY, curriculum__init_depth=MAX_DEPTH)
    at_full = [j for j in times["job_id"] if f.final_depth(j) >= MAX_DEPTH]
    ours, theirs = [], []
    for j in at_full:
        ev = f.evals(j)
        ev = ev[ev["depth"] >= MAX_DEPTH]
        if not len(ev):
            continue
        step, length = float(ev["step"].iloc[-1]), float(ev["mean_length"].iloc[-1])
        same = [float(s["mean_length"].iloc[-1]) for s in (f.evals(k)[f.evals(k)["step"] <= step] for k in stationary) if len(s)]
        if same:
            ours.append(length)
            theirs.append(float(np.mean(same)))
    measured = (f"{len(ours)} incremental job(s) at depth 24 with a stationary depth-24 evaluation at the same step "
                f"({len(stationary)} stationary job(s))")
    if len(stationary) < 1 or len(ours) < MIN_SEEDS:
        why = "no stationary depth-24 job" if not stationary else \
            f"{len(ours)} incremental job(s) reached depth 24 and were evaluated there (needs {MIN_SEEDS})"
        kind = "seeds" if not stationary else "steps"
        return NOT_ENOUGH, f"{kind}: {why}", measured, len(ours), {}
    ratio = float(np.mean(ours) / max(np.mean(theirs), 1.0))
    measured += f": mean evaluation length {np.mean(ours):.0f} against {np.mean(theirs):.0f} (ratio {ratio:.2f})"
    return (HOLDS if ratio >= FAR_LONGER else DOES_NOT_HOLD), "", measured, len(ours), {"ratio": ratio}


def mean_length_over(f: Facts, job: str, last_step: float) -> float:
    """The job's training-length curve (the rolling mean the figures draw) averaged over the
    steps up to ``last_step``: the area under Fig. 8.9's curve, per step."""
    curve = episode_curve(f.episodes(job))
    return float(np.nanmean(on_grid(curve, step_grid(last_step))))


@claim("eta-1-fastest-at-delta-500", "8.1.2", "Figs. 8.8, 8.9",
       statement="At delta 500, eta 1 adapts fastest.",
       test="At delta 500, the mean training episode length over the steps the runs share (the area under Fig. 8.9's "
            "curves) is higher for eta 1 than for eta 4 and for eta 12.")
def eta1_fastest(f: Facts):
    runs, times = f.incremental_times()
    if runs is None:
        return mixed_or_missing(f, INCREMENTAL)
    cells = {eta: times.loc[(times["delta"] == 500.0) & (times["eta"] == eta), "job_id"].tolist() for eta in (1.0, 4.0, 12.0)}
    seeds = min(len(c) for c in cells.values())
    if seeds < MIN_SEEDS:
        return NOT_ENOUGH, f"seeds: each of eta 1, 4, 12 at delta 500 needs at least {MIN_SEEDS} jobs", \
            f"{', '.join(f'eta {fmt(e)}: {len(c)} job(s)' for e, c in cells.items())}", seeds, {}
    jobs = [j for c in cells.values() for j in c]
    if any(not f.ended[j] for j in jobs):
        return NOT_ENOUGH, "steps: some delta-500 jobs are still running", "", seeds, {}
    shared = min(f.steps_done[j] for j in jobs)            # the steps every run has
    means = {eta: float(np.mean([mean_length_over(f, j, shared) for j in c])) for eta, c in cells.items()}
    ests = {eta: kaplan_meier(*durations(times[times["job_id"].isin(c)], "full_depth")) for eta, c in cells.items()}
    measured = (f"delta 500, mean training episode length over the first {millions(shared)} steps: "
                + ", ".join(f"eta {fmt(e)}: {m:.0f}" for e, m in means.items())
                + "; for comparison, eq. 6.4's steps to full depth: "
                + "; ".join(f"eta {fmt(e)}: {km_text(est)}" for e, est in ests.items()))
    fastest = means[1.0] > means[4.0] and means[1.0] > means[12.0]
    return (HOLDS if fastest else DOES_NOT_HOLD), "", measured, seeds, {"mean_length": means}


@claim("eta-12-fails-at-delta-500", "8.1.2", "Fig. 8.8c",
       statement="At delta 500, eta 12 mostly fails to adapt after its first increment (within 20M steps).",
       test=f"At least 2/3 of the delta-500 eta-12 seeds that made the first increment make no second one within "
            f"{millions(HORIZON_1V1)} steps.")
def eta12_fails(f: Facts):
    jobs = f.jobs(INCREMENTAL, curriculum__delta=500.0, curriculum__eta=12.0)
    first = {j: f.increments(j) for j in jobs}
    made_first = [j for j in jobs if len(first[j])]
    outcomes = {}
    for j in made_first:
        second = first[j]["step"].iloc[1] if len(first[j]) > 1 else np.nan
        got = f.reach_outcome(j, float(second), HORIZON_1V1)
        outcomes[j] = None if got is None else not got
    verdict, reason = share_verdict(outcomes, undecided_why=undecided_reason(f, made_first, HORIZON_1V1))
    measured = f"{len(made_first)} of {len(jobs)} delta-500 eta-12 jobs made the first increment; " + \
        count_text(outcomes, f"never made the second within {millions(HORIZON_1V1)}")
    return verdict, reason, measured, len(outcomes), {}


@claim("higher-delta-less-sensitive", "8.1.2", "Figs. 8.10-8.15",
       statement="A higher delta makes the outcome less sensitive to eta (within 20M steps).",
       test=f"After {millions(HORIZON_1V1)} steps, the spread over eta of the mean final depth is smaller at the highest "
            "delta than at the lowest, by a 95% bootstrap interval (seeds resampled) above 0.")
def less_sensitive(f: Facts):
    runs, times = f.incremental_times()
    if runs is None:
        return mixed_or_missing(f, INCREMENTAL)
    deltas = sorted(times["delta"].unique())
    if len(deltas) < 2 or len(times["eta"].unique()) < 2:
        return NOT_ENOUGH, "seeds: needs two deltas and two etas", f"deltas {deltas}", 0, {}
    low, high = deltas[0], deltas[-1]
    final = {j: f.final_depth(j) for j in times["job_id"]}
    cells = {(d, e): [final[j] for j in c["job_id"]] for (d, e), c in times.groupby(["delta", "eta"])}
    use = [k for k in cells if k[0] in (low, high)]
    running = [j for (d, e) in use for j in times.loc[(times["delta"] == d) & (times["eta"] == e), "job_id"] if not f.ended[j]]

    def spread(sample: dict, delta: float) -> float:
        means = [np.mean(v) for (d, e), v in sample.items() if d == delta]
        return float(max(means) - min(means))

    observed = spread(cells, low) - spread(cells, high)
    rng = np.random.default_rng(0)
    diffs = []
    for _ in range(BOOTSTRAP):
        sample = {k: rng.choice(v, len(v)) for k, v in cells.items() if k in use}
        diffs.append(spread(sample, low) - spread(sample, high))
    lo, hi = np.percentile(diffs, [2.5, 97.5])
    measured = (f"spread over eta of the mean final depth: {spread(cells, low):.1f} at delta {fmt(low)}, "
                f"{spread(cells, high):.1f} at delta {fmt(high)}; difference {observed:.1f} [{lo:.1f}, {hi:.1f}]")
    seeds = min(len(cells[k]) for k in use)
    if seeds < MIN_SEEDS:
        return NOT_ENOUGH, f"seeds: a cell has {seeds} job(s), the test needs {MIN_SEEDS}", measured, seeds, {}
    if running:
        return NOT_ENOUGH, f"steps: {len(running)} job(s) still running", measured, seeds, {}
    short = min(f.budget[j] for j in times["job_id"])
    if short < HORIZON_1V1:   # the final depths may still change: the thesis compared them at 20M
        return NOT_ENOUGH, f"steps: budget {millions(short)} < the {millions(HORIZON_1V1)} the test needs", \
            measured, seeds, {"difference": observed}
    if lo > 0:
        return HOLDS, "", measured, seeds, {"difference": observed}
    if hi < 0:
        return DOES_NOT_HOLD, "", measured, seeds, {"difference": observed}
    return NOT_ENOUGH, "seeds: the 95% bootstrap interval of the difference includes 0", measured, seeds, {"difference": observed}


@claim("spread-over-seeds-wide", "8.1.2", "Fig. 8.7b",
       statement="The same (delta, eta) adapts quickly for some seeds and slowly for others.",
       test=f"In some (delta, eta) cell of at least {SPREAD_SEEDS} seeds, the slowest seed needs at least twice the steps "
            "to full depth of the fastest.")
def wide_spread(f: Facts):
    runs, times = f.incremental_times()
    if runs is None:
        return mixed_or_missing(f, INCREMENTAL)
    best, undecided, seeds = 0.0, False, 0
    for _, cell in times.groupby(["delta", "eta"]):
        if len(cell) < SPREAD_SEEDS:
            continue
        seeds = max(seeds, len(cell))
        got = cell["full_depth"].dropna()
        if not len(got):
            continue
        fastest = float(got.min())
        lower_bounds = np.where(cell["full_depth"].notna(), cell["full_depth"], cell["steps_done"]).astype(float)
        ratio = float(lower_bounds.max() / fastest)
        best = max(best, ratio)
        if ratio < 2.0 and cell["full_depth"].isna().any():
            undecided = True
    measured = f"largest ratio of the slowest seed's steps to full depth over the fastest's in a cell: {best:.2f} " \
               f"(a seed that never got there counts at its last step)"
    if seeds < SPREAD_SEEDS:
        return NOT_ENOUGH, f"seeds: no (delta, eta) cell has {SPREAD_SEEDS} jobs", measured, seeds, {}
    if best >= 2.0:
        return HOLDS, "", measured, seeds, {"ratio": best}
    if undecided or best == 0.0:
        return NOT_ENOUGH, "steps: too few seeds got to full depth to measure the spread", measured, seeds, {"ratio": best}
    return DOES_NOT_HOLD, "", measured, seeds, {"ratio": best}


@claim("dip-past-diameter", "8.1.2", "Fig. 8.7",
       statement="The episode length drops once the depth passes the player's diameter (after the increment to depth 4).",
       test=f"Over eta-1 jobs, the mean training length in the {millions(DIP_WINDOW)} steps after the first increment "
            f"past depth {DIAMETER:g}, over the {millions(DIP_WINDOW)} before, is below 1 and below the same ratio for "
            f"the increments up to depth {DIAMETER:g}.")
def dip_past_diameter(f: Facts):
    jobs = [j for j in f.jobs(INCREMENTAL) if float(f.flat[j].get("curriculum.eta", 0)) <= 1.0]
    past, before = [], []
    for j in jobs:
        ep = f.episodes(j)
        ratios = {}
        for inc in f.increments(j).to_dict("records"):
            s = inc["step"]
            after = ep[(ep["step"] > s) & (ep["step"] <= s + DIP_WINDOW)]["length"]
            prior = ep[(ep["step"] > s - DIP_WINDOW) & (ep["step"] <= s)]["length"]
            if len(after) and len(prior) and f.steps_done[j] >= s + DIP_WINDOW:
                ratios[inc["new_depth"]] = float(after.mean() / prior.mean())
        over = [d for d in ratios if d > DIAMETER]
        under = [d for d in ratios if d <= DIAMETER]
        if over and under:
            past.append(ratios[min(over)])
            before.append(float(np.mean([ratios[d] for d in under])))
    measured = f"{len(past)} eta-1 job(s) passed depth {DIAMETER:g}"
    if len(past) < MIN_SEEDS:
        return NOT_ENOUGH, f"steps: {len(past)} eta-1 job(s) passed depth {DIAMETER:g} with {millions(DIP_WINDOW)} " \
                           f"steps after (needs {MIN_SEEDS})", measured, len(past), {}
    a, b = float(np.mean(past)), float(np.mean(before))
    measured += (f": training length after / before the increment past {DIAMETER:g}: {a:.2f}; "
                 f"after / before the increments up to {DIAMETER:g}: {b:.2f}")
    return (HOLDS if a < 1.0 and a < b else DOES_NOT_HOLD), "", measured, len(past), {"past": a, "before": b}


# ----------------------------------------------------------------------------- 8.2

def late_team_means(f: Facts, job: str) -> dict[str, np.ndarray] | None:
    """Means over the last quarter of a 2v2 job's episodes: length, and per teammate contacts and region steps."""
    ep = f.episodes(job)
    if len(ep) < 4:
        return None
    late = ep.iloc[int(len(ep) * (1 - LATE_FRACTION)):]
    return {"length": float(late["length"].mean()),
            "contacts": late[["contacts.teammate-1", "contacts.teammate-2"]].mean().to_numpy(dtype=float),
            "region": late[["region_steps.teammate-1", "region_steps.teammate-2"]].mean().to_numpy(dtype=float)}


def team_check(f: Facts, reward: str, outcome: Callable[[dict], bool], what: str, show: Callable[[dict], str]):
    """A share test over the team-2d jobs of one reward, on each job's last quarter.

    The thesis describes teams that had solved the 2D game (near-optimal episodes within its
    horizon), and the teammates' contacts and positions change while a team learns. So a
    team is judged once it plays near-optimally (mean length over the last quarter above
    2,500) or has run the thesis's horizon; before that it is undecided."""
    jobs = f.jobs(TEAM_2D, env__reward=reward)
    outcomes, shown = {}, []
    for j in jobs:
        late = late_team_means(f, j)
        if late is None or late["length"] < NEAR_OPTIMAL and f.steps_done[j] < HORIZON_2V2:
            outcomes[j] = None
            shown.append(f"{show(late)} (not near-optimal yet)" if late else "no episodes")
            continue
        outcomes[j] = bool(outcome(late))
        shown.append(show(late))
    verdict, reason = share_verdict(
        outcomes, undecided_why=f"the team does not play near-optimally yet, and ran less than {millions(HORIZON_2V2)}")
    return verdict, reason, count_text(outcomes, what) + ("; " + ", ".join(shown) if shown else ""), len(jobs), {}


def _ratio(pair: np.ndarray) -> float:
    return float(pair.max() / max(pair.min(), 1e-9))


def _contacts(late: dict) -> str:
    return f"contacts {late['contacts'][0]:.1f}/{late['contacts'][1]:.1f}"


def _region(late: dict) -> str:
    return f"region steps {late['region'][0]:.0f}/{late['region'][1]:.0f} in {late['length']:.0f}"


@claim("common-contacts-diverge", "8.2.1", "Figs. 8.16, 8.17a",
       statement="Under the common reward the teammates' ball contacts diverge: one lazy, one selfish teammate.",
       test=f"In at least 2/3 of the team-2d common-reward seeds, judged once they play near-optimally (or at "
            f"{millions(HORIZON_2V2)} steps), one teammate's ball contacts per "
            f"episode over the last quarter of the run are at least {DIVERGED:g}x the other's.")
def common_contacts_diverge(f: Facts):
    return team_check(f, "common", lambda late: _ratio(late["contacts"]) >= DIVERGED,
                      f"have one teammate's ball contacts >= {DIVERGED:g}x the other's", _contacts)


@claim("common-one-stops-visiting", "8.2.1", "Fig. 8.17b",
       statement="Under the common reward one teammate stops following the ball into the other's region.",
       test=f"In at least 2/3 of those seeds, one teammate spends at most {VANISHED:.0%} of the episode's steps in the "
            "other's region over the last quarter of the run.")
def common_one_stops_visiting(f: Facts):
    return team_check(f, "common", lambda late: late["region"].min() <= VANISHED * late["length"],
                      f"have a teammate spend <= {VANISHED:.0%} of the episode in the other's region", _region)


@claim("shaped-contacts-close", "8.2.1", "Figs. 8.19, 8.20a",
       statement="Under the shaped reward both teammates hit the ball about equally often.",
       test=f"In at least 2/3 of the team-2d shaped-reward seeds, judged once they play near-optimally (or at "
            f"{millions(HORIZON_2V2)} steps), the teammates' ball contacts over "
            f"the last quarter are within {CLOSE:g}x of each other.")
def shaped_contacts_close(f: Facts):
    return team_check(f, "shaped", lambda late: _ratio(late["contacts"]) <= CLOSE,
                      f"have contacts within {CLOSE:g}x of each other", _contacts)


@claim("shaped-region-visits-vanish", "8.2.1", "Fig. 8.20b",
       statement="Under the shaped reward the visits to the teammate's region vanish.",
       test=f"In at least 2/3 of those seeds, both teammates spend at most {VANISHED:.0%} of the episode's steps in the "
            "other's region over the last quarter.")
def shaped_visits_vanish(f: Facts):
    return team_check(f, "shaped", lambda late: late["region"].max() <= VANISHED * late["length"],
                      f"have both teammates spend <= {VANISHED:.0%} of the episode in the other's region", _region)


@claim("team-reaches-24", "8.2.2", "Figs. 8.21a, 8.24a",
       statement="The team of two independent PPOs reaches depth 24 incrementally (delta 1200, eta 1).",
       test=f"Every team-3d job reaches depth 24 within {millions(HORIZON_2V2)} steps.")
def team_reaches_full_depth(f: Facts):
    jobs = f.jobs(TEAM_3D)
    outcomes = {}
    for j in jobs:
        inc = f.increments(j)
        hits = inc.loc[inc["new_depth"] >= MAX_DEPTH, "step"] if len(inc) else []
        outcomes[j] = f.reach_outcome(j, float(hits.iloc[0]) if len(hits) else np.nan, HORIZON_2V2)
    verdict, reason = share_verdict(outcomes, need=1.0, min_seeds=1,
                                    undecided_why=undecided_reason(f, jobs, HORIZON_2V2))
    depths = ", ".join(f"{f.final_depth(j):g}" for j in jobs)
    return verdict, reason, count_text(outcomes, f"reach depth 24 within {millions(HORIZON_2V2)}") + \
        (f"; final depths {depths}" if jobs else ""), len(jobs), {}


@claim("team-below-optimal", "8.2.2", "Figs. 8.21a, 8.24a",
       statement="At depth 24 the team stays below the optimal episode length.",
       test=f"No team-3d job has an evaluation at depth 24 above {NEAR_OPTIMAL:g} within {millions(HORIZON_2V2)} steps.")
def team_below_optimal(f: Facts):
    jobs = f.jobs(TEAM_3D)
    outcomes = {}
    best = []
    for j in jobs:
        ev = f.evals(j)
        at_full = ev[ev["depth"] >= MAX_DEPTH]
        if len(at_full) and at_full["mean_length"].max() >= NEAR_OPTIMAL:
            outcomes[j] = False
        elif len(at_full) and f.steps_done[j] >= HORIZON_2V2:
            outcomes[j] = True
        else:
            outcomes[j] = None
        best.append(f"{at_full['mean_length'].max():.0f}" if len(at_full) else "never at depth 24")
    verdict, reason = share_verdict(outcomes, need=1.0, min_seeds=1,
                                    undecided_why=undecided_reason(f, jobs, HORIZON_2V2) or "not at depth 24")
    return verdict, reason, count_text(outcomes, f"stay below {NEAR_OPTIMAL:g} at depth 24 for {millions(HORIZON_2V2)}") + \
        (f"; best evaluation at depth 24: {', '.join(best)}" if jobs else ""), len(jobs), {}


def mixed_or_missing(f: Facts, experiment: str):
    if experiment in f.mixed:
        return NOT_ENOUGH, ("seeds: the sweep's " + experiment + " jobs differ in more than the grid ("
                            + "; ".join(f.mixed[experiment]) + "); check each recipe in a sweep of its own"), "", 0, {}
    return NOT_ENOUGH, f"seeds: no {experiment} jobs", "", 0, {}


CLAIMS: tuple[Claim, ...] = tuple(_REGISTERED)  # in the order of the checks above


def check_claims(sweep: Sweep, claims: tuple[Claim, ...] = CLAIMS) -> list[ClaimResult]:
    """Every claim's verdict on this sweep's logs."""
    facts = Facts(sweep)
    out = []
    for claim in claims:
        verdict, reason, measured, seeds, values = claim.check(facts)
        assert verdict in VERDICTS, verdict
        out.append(ClaimResult(claim.id, claim.section, claim.figures, claim.statement, claim.test, measured,
                               verdict, reason, seeds, _plain(values)))
    return out


def claims_markdown(results: list[ClaimResult]) -> str:
    lines = ["| section | claim (figure) | test | measured | verdict |", "|---|---|---|---|---|"]
    for r in results:
        verdict = f"**{r.verdict}**" + (f" ({r.reason})" if r.reason else "")
        lines.append(f"| {r.section} | {r.statement} ({r.figures}) | {r.test} | {r.measured or '-'} | {verdict} |")
    counts = {v: sum(r.verdict == v for r in results) for v in VERDICTS}
    lines += ["", "Verdicts: " + ", ".join(f"{n} {v}" for v, n in counts.items()) + ". A verdict is given only where the "
              "undecided seeds (still running, or with budgets shorter than the test needs) could not change it."]
    return "\n".join(lines)


def claims_json(results: list[ClaimResult]) -> list[dict]:
    return [asdict(r) for r in results]


def _plain(value):
    """Numbers and containers as JSON-able values (NaN and inf become None)."""
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, (float, np.floating)):
        return float(value) if np.isfinite(value) else None
    if isinstance(value, np.integer):
        return int(value)
    return value
