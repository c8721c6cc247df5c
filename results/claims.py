"""The thesis's findings (chapter 8) as checks computed from a sweep's logs.

Each finding is one :class:`Claim`: the thesis's statement and the sentence it comes from
(quoted, with its section), a test phrased so that the logs can decide it, the test's
parameters (thresholds, windows, the share of seeds it needs) and the function that
measures it. A claim's definition (all of that, and the check's source) is what a sweep
registers when it is launched (:mod:`slimebot.results.registry`): a later change shows in the report.

Verdicts:

- **holds**: the logs show what the thesis reports, by the test's own definition;
- **does not hold**: they show otherwise;
- **not enough data**: too few seeds, or too few steps (jobs still running, or budgets
  shorter than the test needs), to decide either way. The reason says which.

**Shares of seeds.** Each seed's outcome is yes, no or undecided (still running, or its
budget ended before the step the test needs). Where the thesis says "the agent", "on
average" or "mostly" of runs over seeds, the claim reads it as *more than half of the
seeds* (``level`` 0.5). The 95% Clopper-Pearson interval of the share decides: the claim
holds only when the interval lies above the level with every undecided seed counted as a
no, does not hold only when it lies below with every undecided seed counted as a yes, and
is otherwise "not enough data" ("steps" where the undecided seeds could still decide it,
"seeds" where no outcome of theirs could). With ten seeds a level of one half holds at 9
or 10 of 10 and fails at 0 or 1; each claim's test says which counts decide it.

**Orderings** across seeds get tests suited to them: times to an event (steps to a length,
right-censored at a seed's last step) by the log-rank test, curve areas by a one-sided
permutation test, differences of spreads by a stratified bootstrap interval. A p-value
below 0.05 (or an interval clear of 0) decides, either way.

Negative findings (no progress, fails to adapt) are judged against a control in the same
sweep where one exists, or at the thesis's own horizon (20M steps in 1v1 and for the 2D
teams, 40M and 200M for the 3D teams); a "yes" seen earlier counts at once.
"""

from __future__ import annotations

import functools
import hashlib
import inspect
import math
from dataclasses import asdict, dataclass, field
from types import SimpleNamespace
from typing import Callable

import numpy as np
import pandas as pd

from slimebot.results.curves import episode_curve, on_grid, step_grid
from slimebot.results.experiments import INCREMENTAL, STATIONARY, TEAM_2D, TEAM_3D, flatten_config
from slimebot.results.figures import FigureOptions, Runs, experiment_runs, fmt, millions
from slimebot.results.jobfacts import final_depth, final_recall, first_eval_reaching, late_episodes, step_reaching_depth
from slimebot.results.loaders import Sweep
from slimebot.results.stats import bootstrap_interval, deciding_counts, logrank_p, permutation_p, share_interval
from slimebot.results.survival import kaplan_meier
from slimebot.results.table import DEFAULT_THRESHOLD, job_times
from slimebot.runlog.format import EPISODE, EVAL, INCREMENT, RECALL
from slimebot.runlog.game import HORIZON_1V1, HORIZON_2D_TEAM, HORIZON_3D_COMMON, HORIZON_3D_SHAPED, MAX_DEPTH

HOLDS, DOES_NOT_HOLD, NOT_ENOUGH = "holds", "does not hold", "not enough data"
VERDICTS = (HOLDS, DOES_NOT_HOLD, NOT_ENOUGH)

NEAR_OPTIMAL = DEFAULT_THRESHOLD   # 2500: "close to the optimal episode length of 3000" (section 8.1.2)
LEFT_RANDOM_PLAY = 1000.0          # random play lasts 430-480 steps (8.1.2: "fluctuates around 450"); 1,000 is rallies
MOST = 0.5                         # "the agent", "on average", "mostly" over seeds: more than half of them
ALPHA = 0.05                       # the p-value that decides an ordering
DECIDING_SEEDS = 10                # the thesis's seeds per cell; each share test says which counts of ten decide it
SPREAD_SEEDS = 3                   # "the spread over seeds is wide" needs three seeds in the cell
CONTROL_FACTOR = 2.0               # a negative needs twice the steps the positive control needed
FAR_LONGER = 2.0                   # "far longer episodes": at least twice as long
DIVERGED = 2.0                     # one teammate's contacts at least twice the other's: "lazy" and "selfish"
CLOSE = 1.25                       # contacts within 25% of each other
SIMILAR_REWARD = 0.5               # rewards within half a point per episode (a game of 5 lives a side)
VANISHED = 0.05                    # at most 5% of an episode's steps in the teammate's region
DIP_WINDOW = 200_000               # at most this many steps of training episodes before / after an increment
DIAMETER = 3.0                     # the player's diameter (section 8.1.2)
DEPTH0_BY = 4_000_000              # "before 4 million timesteps the agent was already playing optimally"


@dataclass
class ClaimResult:
    """One row of the claims table. ``verdict`` is decided under the definition the sweep registered
    at launch (where it has one); where the current code's definition differs, ``current`` is the
    verdict under it and ``changes`` names what differs."""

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
    quote: str = ""
    current: str = ""
    changes: str = ""


@dataclass(frozen=True)
class Claim:
    """A finding: ``test`` is written with ``{param}`` fields filled from ``params``."""

    id: str
    section: str
    figures: str
    statement: str
    quote: str
    test: str
    params: dict
    check: Callable[["Facts", SimpleNamespace], tuple[str, str, str, int, dict]]   # -> verdict, reason, measured, seeds, values

    def test_text(self, params: dict | None = None) -> str:
        params = self.params if params is None else params
        text = self.test.format(**{k: _shown(v) for k, v in params.items()})
        if "level" in params:
            holds, fails = deciding_counts(params["level"], DECIDING_SEEDS)
            text += (f" Decided with {DECIDING_SEEDS} seeds at {_counts(holds)} (holds) and {_counts(fails)} (does not "
                     f"hold); other counts are not enough data.")
        return text

    def definition(self, params: dict | None = None) -> dict:
        """What a sweep registers: every word and number of the claim, and its check's code (as a digest)."""
        params = dict(self.params if params is None else params)
        return {"id": self.id, "section": self.section, "figures": self.figures, "statement": self.statement,
                "quote": self.quote, "test": self.test_text(params), "params": params, "code": code_digest(self.check)}


def code_digest(check: Callable) -> str:
    """A digest of the check's own source: a rule changed in its body shows (one changed in a helper it
    calls, or in a constant, shows where it changes the test's text or parameters)."""
    return hashlib.sha256(inspect.getsource(check).encode()).hexdigest()[:12]


class _Number(float):
    """A parameter in the test's text: with no format given, steps in millions and other numbers
    plainly (``20M``, ``2500``, not ``2500.0``); a format (``{level:.0%}``) applies as to a float."""

    def __format__(self, spec: str) -> str:
        if spec:
            return float.__format__(self, spec)
        return millions(self) if self >= 100_000 else f"{float(self):g}"


def _shown(value):
    if isinstance(value, (tuple, list)):
        return " and ".join(format(_shown(v)) for v in value)
    return _Number(value) if isinstance(value, (int, float)) and not isinstance(value, bool) else value


def _counts(ks: list[int]) -> str:
    if not ks:
        return "no count"
    return f"{ks[0]}" + (f"-{ks[-1]}" if len(ks) > 1 else "") + f" of {DECIDING_SEEDS}"


def claim_into(claims: list[Claim]):
    """A decorator that adds each decorated check to ``claims`` (a claim set being built) as the
    claim ``id``: the thesis's ``statement``, the sentence it comes from (``quote``, with its
    section), and the ``test`` (with these ``params``) that decides it."""
    def claim(id: str, section: str, figures: str, statement: str, quote: str, test: str, **params):
        def register(check):
            claims.append(Claim(id, section, figures, statement, quote, test, params, check))
            return check
        return register
    return claim


_REGISTERED: list[Claim] = []
claim = claim_into(_REGISTERED)   # the repro-v2 set, this module's (slimebot.results.claims_v3 holds the next)


# ----------------------------------------------------------------------------- per-job facts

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
        self.read: set[str] = set()   # the jobs a claim's check selected or read (reset per claim by the registry)
        self.mixed: dict[str, list[str]] = {}   # experiment -> keys that split it into facets
        for experiment in (STATIONARY, INCREMENTAL, TEAM_2D, TEAM_3D):
            facets = experiment_runs(sweep, experiment, FigureOptions())
            if len(facets) > 1:
                self.mixed[experiment] = [f.facet for f in facets]

    def jobs(self, experiment: str, **equal) -> list[str]:
        """Jobs of ``experiment`` whose config has these values (``curriculum__init_depth=24.0``)."""
        keys = {k.replace("__", "."): v for k, v in equal.items()}
        found = sorted(j for j, e in self.experiment.items()
                       if e == experiment and all(self.flat[j].get(k) == v for k, v in keys.items()))
        self.read.update(found)
        return found

    def evals(self, job: str) -> pd.DataFrame:
        self.read.add(job)
        return self.sweep.job_topic(EVAL, job)

    def episodes(self, job: str) -> pd.DataFrame:
        self.read.add(job)
        return self.sweep.job_topic(EPISODE, job)

    def increments(self, job: str) -> pd.DataFrame:
        self.read.add(job)
        return self.sweep.job_topic(INCREMENT, job)

    def recalls(self, job: str) -> pd.DataFrame:
        """``slimebot eval``'s evaluations of the final policy (:func:`~slimebot.results.jobfacts.final_recall`)."""
        self.read.add(job)
        return final_recall(self.sweep.job_topic(RECALL, job)) if RECALL in self.sweep.loaded else pd.DataFrame()

    def init_depth(self, job: str) -> float:
        return float(self.flat[job].get("curriculum.init_depth", 0.0))

    def final_depth(self, job: str) -> float:
        return final_depth(self.increments(job), self.init_depth(job))

    def reached_24_at(self, job: str) -> float:
        return step_reaching_depth(self.increments(job), self.init_depth(job))

    def first_reaching(self, job: str, length: float, min_depth: float | None = None) -> float:
        return first_eval_reaching(self.evals(job), length, min_depth)

    def reach_outcome(self, job: str, step: float, horizon: float | None = None) -> bool | None:
        """Whether ``job`` got there (``step``, NaN if not) by ``horizon`` (default: its budget):
        ``None`` while it could still get there (running, or ended before the horizon)."""
        horizon = self.budget[job] if horizon is None else horizon
        if not math.isnan(step):
            return step <= horizon
        if self.steps_done[job] >= horizon:
            return False
        return None

    def times(self, jobs: list[str], step_of: Callable[[str], float]) -> tuple[np.ndarray, np.ndarray]:
        """Times to an event as right-censored data: each job's step, else its last step, and whether it got there."""
        steps = np.array([step_of(j) for j in jobs], dtype=float)
        observed = ~np.isnan(steps)
        return np.where(observed, steps, [self.steps_done[j] for j in jobs]).astype(float), observed

    @functools.cached_property
    def _incremental_times(self) -> tuple[Runs | None, pd.DataFrame]:
        facets = experiment_runs(self.sweep, INCREMENTAL, FigureOptions())
        if len(facets) != 1:
            return None, pd.DataFrame()
        return facets[0], job_times(facets[0], NEAR_OPTIMAL)

    def incremental_times(self) -> tuple[Runs | None, pd.DataFrame]:
        """Eq. 6.4's per-job times of the incremental jobs (one facet only), computed once
        for all the claims that read them."""
        runs, times = self._incremental_times
        self.read.update(runs.job_ids if runs is not None else ())
        return runs, times


# ----------------------------------------------------------------------------- verdicts

def share_verdict(outcomes: dict[str, bool | None], level: float, undecided_why: str = "") -> tuple[str, str]:
    """Holds where the share's 95% interval is above ``level`` with the undecided seeds counted as
    no, fails where it is below with them counted as yes (see the module's docstring)."""
    outcomes = _outcomes(outcomes)
    n = len(outcomes)
    yes = sum(v is True for v in outcomes.values())
    undecided = sum(v is None for v in outcomes.values())
    if n and share_interval(yes, n)[0] > level:
        return HOLDS, ""
    if n and share_interval(yes + undecided, n)[1] < level:
        return DOES_NOT_HOLD, ""
    could_hold = share_interval(yes + undecided, n)[0] > level
    could_fail = share_interval(yes, n)[1] < level
    if undecided and (could_hold or could_fail):
        why = undecided_why or "still running, or ended before the step the test needs"
        return NOT_ENOUGH, f"steps: {undecided} of {n} job(s) undecided ({why})"
    low, high = share_interval(yes, n - undecided)
    return NOT_ENOUGH, (f"seeds: {yes} of {n - undecided} decided seeds, 95% interval [{low:.2f}, {high:.2f}] "
                        f"includes {level:g}" + (f" ({undecided} undecided could not change it)" if undecided else ""))


def count_text(outcomes: dict[str, bool | None], what: str) -> str:
    """``"7 of 10 seeds <what> (2 do not, 1 undecided); share of the decided 0.78 [0.40, 0.97]"``."""
    outcomes = _outcomes(outcomes)
    yes = sum(v is True for v in outcomes.values())
    no = sum(v is False for v in outcomes.values())
    undecided = len(outcomes) - yes - no
    text = f"{yes} of {len(outcomes)} seeds {what} ({no} do not" + (f", {undecided} undecided" if undecided else "") + ")"
    if yes + no:
        low, high = share_interval(yes, yes + no)
        text += f"; share of the decided {yes / (yes + no):.2f}, 95% CI [{low:.2f}, {high:.2f}]"
    return text


def _outcomes(outcomes: dict) -> dict[str, bool | None]:
    """Yes, no or undecided per seed (numpy's booleans as Python's)."""
    return {j: None if v is None else bool(v) for j, v in outcomes.items()}


def order_verdict(p_forward: float, p_reverse: float) -> str:
    """An ordering holds at p < ALPHA, does not hold where the reverse order has p < ALPHA."""
    if p_forward < ALPHA:
        return HOLDS
    if p_reverse < ALPHA:
        return DOES_NOT_HOLD
    return NOT_ENOUGH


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


def share_claim(f: Facts, p: SimpleNamespace, outcomes: dict[str, bool | None], what: str, horizon: float,
                extra: str = "", values: dict | None = None, why: str = ""):
    """The five results of a share test: verdict, reason, measured text, seeds, values."""
    verdict, reason = share_verdict(outcomes, p.level, why or undecided_reason(f, list(outcomes), horizon))
    return verdict, reason, count_text(outcomes, what) + extra, len(outcomes), values or {}


# ----------------------------------------------------------------------------- 8.1.1

@claim("depth-0-learned", "8.1.1", "Fig. 8.4",
       statement="In the 2D projection (depth 0) the agent plays near-optimally before 4M steps.",
       quote="8.1.1, Figure 8.4: \"We can notice that before 4 million timesteps the agent was already playing "
             "optimally the game.\"",
       test="More than {level:.0%} of the stationary depth-0 seeds reach an evaluation mean length of {length} by step {by}.",
       level=MOST, length=NEAR_OPTIMAL, by=DEPTH0_BY)
def depth0_learned(f: Facts, p):
    jobs = f.jobs(STATIONARY, curriculum__init_depth=0.0)
    reached = {j: f.first_reaching(j, p.length) for j in jobs}
    outcomes = {j: f.reach_outcome(j, reached[j], p.by) for j in jobs}
    steps = sorted(v for v in reached.values() if not math.isnan(v))
    extra = f"; at {', '.join(millions(s) for s in steps)}" if steps else ""
    return share_claim(f, p, outcomes, f"reach an evaluation mean of {p.length:g} by {millions(p.by)}", p.by, extra,
                       {"reached_at": reached})


@claim("depth-0-every-seed-leaves", "8.1.2", "Fig. 8.10a",
       statement="Every seed leaves random play at depth 0 within 20M steps (the thesis's every seed incremented).",
       quote="8.1.2, delta 800: \"this means all initialization has been able to increment 24 times and started "
             "performing similarly before 20 million timesteps.\" (every seed left depth 0 first)",
       test="More than {level:.0%} of the stationary depth-0 seeds leave random play (an evaluation of {random}) within "
            "{horizon} steps; the measured text gives the Kaplan-Meier median step of leaving and its interval, which "
            "says whether seeds still at random play at 2M leave later (a matter of budget) or not at all (of recipe).",
       level=MOST, random=LEFT_RANDOM_PLAY, horizon=HORIZON_1V1)
def depth0_leaves(f: Facts, p):
    jobs = f.jobs(STATIONARY, curriculum__init_depth=0.0)
    left = {j: f.first_reaching(j, p.random) for j in jobs}
    outcomes = {j: f.reach_outcome(j, left[j], p.horizon) for j in jobs}
    extra = ""
    if jobs:
        extra = "; Kaplan-Meier steps to leave: " + km_text(kaplan_meier(*f.times(jobs, left.get)))
        extra += "; left at " + ", ".join(millions(v) for v in sorted(v for v in left.values() if not math.isnan(v)))
    return share_claim(f, p, outcomes, f"leave random play within {millions(p.horizon)}", p.horizon, extra,
                       {"left_at": left})


def depth0_median(f: Facts, length: float) -> float:
    """The Kaplan-Meier median steps of the depth-0 seeds to an evaluation of ``length`` (inf: not reached)."""
    jobs = f.jobs(STATIONARY, curriculum__init_depth=0.0)
    if not jobs:
        return np.inf
    return kaplan_meier(*f.times(jobs, lambda j: f.first_reaching(j, length))).median


def stays_below(f: Facts, jobs: list[str], length: float, horizon: float) -> dict[str, bool | None]:
    """Per job: True if it ran ``horizon`` steps without an evaluation of ``length``, False if it had one."""
    out = {}
    for j in jobs:
        step = f.first_reaching(j, length)
        out[j] = False if not math.isnan(step) else (True if f.steps_done[j] >= horizon else None)
    return out


def best_evals(f: Facts, jobs: list[str]) -> dict[str, float]:
    return {j: float(f.evals(j)["mean_length"].max()) if len(f.evals(j)) else np.nan for j in jobs}


@claim("depth-24-no-progress", "8.1.1", "Fig. 8.2",
       statement="Trained from scratch at the full depth 24, the agent shows no progress.",
       quote="8.1.1: \"As shown in Figure 8.2, after more than 20 million timesteps the agent was not showing progress.\"",
       test="More than {level:.0%} of the stationary depth-24 seeds have no evaluation of {random} (rallies) for "
            "{factor}x the Kaplan-Meier median steps the sweep's depth-0 seeds needed to reach {length} (at most the "
            "thesis's {horizon}); where most depth-0 seeds did not get there, the thesis's {horizon}.",
       level=MOST, random=LEFT_RANDOM_PLAY, factor=CONTROL_FACTOR, length=NEAR_OPTIMAL, horizon=HORIZON_1V1)
def depth24_no_progress(f: Facts, p):
    jobs = f.jobs(STATIONARY, curriculum__init_depth=MAX_DEPTH)
    control = depth0_median(f, p.length)
    horizon = min(p.factor * control, p.horizon)     # no control (inf): the thesis's own horizon
    against = f"{p.factor:g}x depth 0's median {millions(control)}" if np.isfinite(control) else \
        "no depth-0 control: the thesis's horizon"
    best = best_evals(f, jobs)
    extra = "; best evaluation lengths: " + ", ".join(f"{b:.0f}" for b in best.values())
    why = undecided_reason(f, jobs, horizon) + ("" if np.isfinite(control) else " (no depth-0 control learned)")
    return share_claim(f, p, stays_below(f, jobs, p.random, horizon),
                       f"stay below {p.random:g} for {millions(horizon)} steps ({against})", horizon, extra,
                       {"best_eval": best, "control_step": control}, why=why)


@claim("wider-is-slower", "8.1.1", "Fig. 8.6",
       statement="Shrunk depths are learned, the wider the slower: depth 0 before 4, 4 before 6.",
       quote="8.1.1: \"the agent was able to solve the environment with a depth of 4\" ... \"We can see in Figure 8.6 "
             "that z = 4 took longer to be solved than z = 0, and the same for z = 6 compared to the two former depths.\"",
       test="Two parts, both needed. Learned: more than {level:.0%} of the depth-4 and of the depth-6 seeds reach an "
            "evaluation of {length} within {horizon} (a share test each). Slower: the steps to {length} (censored at a "
            "seed's last step) of depth 0 are shorter than depth 4's, and depth 4's than depth 6's, by a log-rank test "
            "with p < {alpha} and the Kaplan-Meier medians in that order. Does not hold where a depth is shown not "
            "learned or an order is significantly reversed.",
       level=MOST, length=NEAR_OPTIMAL, horizon=HORIZON_1V1, alpha=ALPHA)
def wider_slower(f: Facts, p):
    depths = (0.0, 4.0, 6.0)
    jobs = {d: f.jobs(STATIONARY, curriculum__init_depth=d) for d in depths}
    times = {d: f.times(jobs[d], lambda j: f.first_reaching(j, p.length)) for d in depths}
    ests = {d: kaplan_meier(*times[d]) for d in depths}
    learned = {d: share_verdict({j: f.reach_outcome(j, f.first_reaching(j, p.length), p.horizon) for j in jobs[d]},
                                p.level, undecided_reason(f, jobs[d], p.horizon)) for d in (4.0, 6.0)}
    orders, pairs = [], []
    for a, b in zip(depths, depths[1:]):
        pv = logrank_p(*times[a], *times[b])
        ma, mb = ests[a].median, ests[b].median
        forward = pv if ma < mb or (np.isfinite(ma) and not np.isfinite(mb)) else 1.0
        reverse = pv if mb < ma or (np.isfinite(mb) and not np.isfinite(ma)) else 1.0
        orders.append(order_verdict(forward, reverse))
        pairs.append(f"{fmt(a)} before {fmt(b)}: log-rank p = {pv:.3g}")
    measured = ("; ".join(f"depth {fmt(d)}: {km_text(e)}" for d, e in ests.items()) + "; " + "; ".join(pairs)
                + "; learned within " + millions(p.horizon) + ": "
                + ", ".join(f"depth {fmt(d)} {v}" for d, (v, _) in learned.items()))
    parts = [v for v, _ in learned.values()] + orders
    seeds = min(len(j) for j in jobs.values())
    if DOES_NOT_HOLD in parts:
        return DOES_NOT_HOLD, "", measured, seeds, {}
    if all(v == HOLDS for v in parts):
        return HOLDS, "", measured, seeds, {}
    reasons = [r for _, r in learned.values() if r] + [f"order {pair}" for pair, v in zip(pairs, orders) if v == NOT_ENOUGH]
    kind = "steps" if any(r.startswith("steps") for r in reasons) else "seeds"
    return NOT_ENOUGH, f"{kind}: " + "; ".join(reasons), measured, seeds, {}


@claim("depth-8-barely", "8.1.1", "Fig. 8.6",
       statement="At depth 8 the agent barely progresses within 20M steps.",
       quote="8.1.1: \"As shown in Figure 8.6, after 20 million timesteps, with z = 8 the agent seems to make a very small "
             "amount of progress.\" The same paragraph also says the agent \"solved\" depths 6 and 8: this claim tests "
             "the first reading and reports the second.",
       test="More than {level:.0%} of the stationary depth-8 seeds make some progress but do not solve the game: an evaluation "
            "of {random} (rallies, above random play) and none of {length} within {horizon}. A seed reaching {length} "
            "counts no at once; one still below {random} at {horizon} counts no (no progress).",
       level=MOST, random=LEFT_RANDOM_PLAY, length=NEAR_OPTIMAL, horizon=HORIZON_1V1)
def depth8_barely(f: Facts, p):
    jobs = f.jobs(STATIONARY, curriculum__init_depth=8.0)
    outcomes, solved = {}, 0
    for j in jobs:
        progress, solve = f.first_reaching(j, p.random), f.first_reaching(j, p.length)
        if not math.isnan(solve) and solve <= p.horizon:
            outcomes[j], solved = False, solved + 1
        elif f.steps_done[j] >= p.horizon:
            outcomes[j] = not math.isnan(progress) and progress <= p.horizon
        else:
            outcomes[j] = None
    best = best_evals(f, jobs)
    extra = (f"; the other reading (solved, an evaluation of {p.length:g}): {solved} of {len(jobs)} seeds"
             "; best evaluation lengths: " + ", ".join(f"{b:.0f}" for b in best.values()))
    return share_claim(f, p, outcomes, f"progress past {p.random:g} without reaching {p.length:g}", p.horizon, extra,
                       {"best_eval": best})


# ----------------------------------------------------------------------------- 8.1.2

def cell_jobs(f: Facts, delta: float, eta: float) -> list[str]:
    return f.jobs(INCREMENTAL, curriculum__delta=delta, curriculum__eta=eta)


@claim("incremental-reaches-24", "8.1.2", "Figs. 8.7a, 8.8a",
       statement="Incremental training from depth 0 at delta 500, eta 1 reaches the full depth 24 within 20M steps.",
       quote="8.1.2: \"(a): For step size η = 1, we notice that on average the agent can adapt incrementally to the "
             "full environment.\"",
       test="More than {level:.0%} of the incremental seeds at delta {delta}, eta {eta} reach depth 24 within {horizon} steps.",
       level=MOST, delta=500.0, eta=1.0, horizon=HORIZON_1V1)
def reaches_full_depth(f: Facts, p):
    jobs = cell_jobs(f, p.delta, p.eta)
    reached = {j: f.reached_24_at(j) for j in jobs}
    outcomes = {j: f.reach_outcome(j, reached[j], p.horizon) for j in jobs}
    steps = sorted(s for s in reached.values() if not math.isnan(s))
    extra = f"; at {', '.join(millions(s) for s in steps)}" if steps else ""
    return share_claim(f, p, outcomes, f"reach depth 24 within {millions(p.horizon)}", p.horizon, extra,
                       {"full_depth": reached})


@claim("incremental-beats-stationary-24", "8.1.2", "Fig. 8.7a against Fig. 8.2",
       statement="At the same step count, incremental training plays far longer episodes at depth 24 than training "
                 "at depth 24 from scratch.",
       quote="8.1.2: \"Figure 8.7 (a) shows that incrementing the environment MDP gradually is a viable approach to solve "
             "the entire game\"; 8.1.1: at depth 24 from scratch \"the agent was not showing progress\".",
       test="For each incremental job evaluated at depth 24, its last such evaluation's mean length against the mean of "
            "the stationary depth-24 jobs' last evaluations at or before that step: the ratio of the means is at least "
            "{factor}x by a 95% stratified bootstrap interval (the seeds of each side resampled) above {factor}; "
            "below {factor} by one under it.",
       factor=FAR_LONGER)
def longer_than_stationary(f: Facts, p):
    stationary = f.jobs(STATIONARY, curriculum__init_depth=MAX_DEPTH)
    ours, theirs = [], []
    for j in f.jobs(INCREMENTAL):
        ev = f.evals(j)
        ev = ev[ev["depth"] >= MAX_DEPTH]
        if not len(ev):
            continue
        step = float(ev["step"].iloc[-1])
        same = [float(s["mean_length"].iloc[-1]) for s in (f.evals(k)[f.evals(k)["step"] <= step] for k in stationary) if len(s)]
        if same:
            ours.append(float(ev["mean_length"].iloc[-1]))
            theirs.append(float(np.mean(same)))
    measured = (f"{len(ours)} incremental job(s) evaluated at depth 24 with a stationary depth-24 evaluation at the same "
                f"step ({len(stationary)} stationary job(s))")
    if not stationary or len(ours) < 2:
        kind = "seeds" if not stationary else "steps"
        return NOT_ENOUGH, f"{kind}: needs stationary depth-24 jobs and two incremental jobs evaluated at depth 24", \
            measured, len(ours), {}
    def ratio(s):
        return float(np.mean(s["ours"]) / max(np.mean(s["theirs"]), 1.0))
    sample = {"ours": np.array(ours), "theirs": np.array(theirs)}
    low, high = bootstrap_interval(sample, ratio)
    measured += f": mean evaluation length {np.mean(ours):.0f} against {np.mean(theirs):.0f}, ratio {ratio(sample):.2f} " \
                f"[{low:.2f}, {high:.2f}]"
    if low >= p.factor:
        return HOLDS, "", measured, len(ours), {"ratio": ratio(sample)}
    if high < p.factor:
        return DOES_NOT_HOLD, "", measured, len(ours), {"ratio": ratio(sample)}
    return NOT_ENOUGH, f"seeds: the 95% interval of the ratio includes {p.factor:g}", measured, len(ours), \
        {"ratio": ratio(sample)}


def mean_length_over(f: Facts, job: str, last_step: float) -> float:
    """The job's training-length curve (the rolling mean the figures draw) averaged over the
    steps up to ``last_step``: the area under Fig. 8.9's curve, per step."""
    curve = episode_curve(f.episodes(job))
    return float(np.nanmean(on_grid(curve, step_grid(last_step))))


def areas(f: Facts, cells: dict) -> tuple[dict, float] | None:
    """Each job's :func:`mean_length_over` the steps every job of ``cells`` has; None while one runs."""
    jobs = [j for c in cells.values() for j in c]
    if not jobs or any(not f.ended[j] for j in jobs):
        return None
    shared = min(f.steps_done[j] for j in jobs)
    return {k: np.array([mean_length_over(f, j, shared) for j in c]) for k, c in cells.items()}, shared


@claim("eta-1-fastest-at-delta-500", "8.1.2", "Figs. 8.8, 8.9",
       statement="At delta 500, eta 1 adapts fastest.",
       quote="8.1.2: \"It is evident from this instance that the incremental step of η = 1 exhibits a superior rate of "
             "adaptation relative to the other two incremental steps.\" (Figure 8.9, delta 500)",
       test="At delta 500, each seed's mean training episode length over the steps every run has (the area under "
            "Fig. 8.9's curves, per step) is higher for eta 1 than for eta 4 and than for eta 12, each by a one-sided "
            "permutation test over the seeds with p < {alpha}. Does not hold where eta 4 or eta 12 is significantly "
            "higher than eta 1.",
       alpha=ALPHA)
def eta1_fastest(f: Facts, p):
    cells = {eta: cell_jobs(f, 500.0, eta) for eta in (1.0, 4.0, 12.0)}
    seeds = min(len(c) for c in cells.values())
    counts = ", ".join(f"eta {fmt(e)}: {len(c)} job(s)" for e, c in cells.items())
    if seeds == 0:
        return NOT_ENOUGH, "seeds: needs jobs at eta 1, 4 and 12 with delta 500", counts, 0, {}
    got = areas(f, cells)
    if got is None:
        return NOT_ENOUGH, "steps: some delta-500 jobs are still running", counts, seeds, {}
    area, shared = got
    tests = {eta: (permutation_p(area[1.0], area[eta]), permutation_p(area[eta], area[1.0])) for eta in (4.0, 12.0)}
    verdicts = [order_verdict(*t) for t in tests.values()]
    measured = (f"mean training episode length over the first {millions(shared)} steps: "
                + ", ".join(f"eta {fmt(e)}: {a.mean():.0f}" for e, a in area.items())
                + "; permutation p (eta 1 higher): " + ", ".join(f"vs eta {fmt(e)} {t[0]:.3g}" for e, t in tests.items()))
    values = {"mean_length": {e: a.mean() for e, a in area.items()}, "p": {e: t[0] for e, t in tests.items()}}
    if DOES_NOT_HOLD in verdicts:
        return DOES_NOT_HOLD, "", measured, seeds, values
    if all(v == HOLDS for v in verdicts):
        return HOLDS, "", measured, seeds, values
    return NOT_ENOUGH, f"seeds: a permutation p-value is {ALPHA:g} or more either way", measured, seeds, values


@claim("eta-12-fails-at-delta-500", "8.1.2", "Fig. 8.8c",
       statement="At delta 500, eta 12 mostly fails to adapt after its first increment (within 20M steps).",
       quote="8.1.2: \"(c): For step η = 12 ... on average, 20 million timesteps were not enough for the agent to adapt "
             "after the first increment.\"",
       test="Adapting means playing above random at the new depth: an evaluation at the depth of the first increment or "
            "deeper with a mean length of {random}. (Delta 500 lies just above random play's 430-480, so a second "
            "increment can fire before anything is learned.) More than {level:.0%} of the delta-500 eta-12 seeds that made "
            "the first increment do not adapt within {horizon} steps.",
       level=MOST, random=LEFT_RANDOM_PLAY, horizon=HORIZON_1V1)
def eta12_fails(f: Facts, p):
    jobs = cell_jobs(f, 500.0, 12.0)
    made_first = [j for j in jobs if len(f.increments(j))]
    outcomes = {}
    for j in made_first:
        new_depth = float(f.increments(j)["new_depth"].iloc[0])
        adapted = f.reach_outcome(j, f.first_reaching(j, p.random, new_depth), p.horizon)
        outcomes[j] = None if adapted is None else not adapted
    extra = f"; {len(made_first)} of {len(jobs)} jobs made the first increment"
    return share_claim(f, p, outcomes, f"never evaluate at {p.random:g} at the new depth within {millions(p.horizon)}",
                       p.horizon, extra)


@claim("higher-delta-less-sensitive", "8.1.2", "Figs. 8.10-8.15",
       statement="A higher delta makes the outcome less sensitive to eta (within 20M steps).",
       quote="8.1.2, summary: \"Figure 8.12 (c) and Figure 8.14 (c) show that with a high-performance threshold, the "
             "training is less sensitive to big incremental steps.\"",
       test="The same measure as eta-1-fastest: each seed's mean training length over the steps every run has. The "
            "spread over eta (largest minus smallest cell mean) at the lowest delta minus the spread at the highest "
            "delta is above 0 by a 95% stratified bootstrap interval (the seeds of each cell resampled); below 0 by one "
            "under it. The runs need the thesis's {horizon}: early curves differ where late ones meet.",
       horizon=HORIZON_1V1)
def less_sensitive(f: Facts, p):
    runs, times = f.incremental_times()
    if runs is None:
        return mixed_or_missing(f, INCREMENTAL)
    deltas = sorted(times["delta"].unique()) if len(times) else []
    if len(deltas) < 2 or len(times["eta"].unique()) < 2:
        return NOT_ENOUGH, "seeds: needs two deltas and two etas", f"deltas {deltas}", 0, {}
    low, high = deltas[0], deltas[-1]
    cells = {(d, e): c["job_id"].tolist() for (d, e), c in times.groupby(["delta", "eta"]) if d in (low, high)}
    got = areas(f, cells)
    seeds = min(len(c) for c in cells.values())
    if got is None:
        return NOT_ENOUGH, "steps: some jobs are still running", "", seeds, {}
    area, shared = got

    def difference(sample: dict) -> float:
        def spread(delta):
            means = [v.mean() for (d, _), v in sample.items() if d == delta]
            return max(means) - min(means)
        return float(spread(low) - spread(high))

    lo, hi = bootstrap_interval(area, difference)
    measured = (f"spread over eta of the mean training length over {millions(shared)} steps at delta {fmt(low)} minus "
                f"at delta {fmt(high)}: {difference(area):.0f} [{lo:.0f}, {hi:.0f}]")
    values = {"difference": difference(area)}
    if shared < p.horizon:
        return NOT_ENOUGH, f"steps: {millions(shared)} < the {millions(p.horizon)} the test needs", measured, seeds, values
    if lo > 0:
        return HOLDS, "", measured, seeds, values
    if hi < 0:
        return DOES_NOT_HOLD, "", measured, seeds, values
    return NOT_ENOUGH, "seeds: the 95% bootstrap interval of the difference includes 0", measured, seeds, values


@claim("spread-over-seeds-wide", "8.1.2", "Figs. 8.7, 8.8a",
       statement="At delta 500, eta 1 some seeds reach full depth quickly and others slowly.",
       quote="8.1.2: \"(a): For step size η = 1 ... the standard deviation is very wide in almost every timestep. This "
             "means that for some randomization the agent can increment quickly and solve the environment MDP, and for "
             "others, adaptations to the increment are very slow or not effective in 20 million timesteps.\"",
       test="In the thesis's own cell (delta {delta}, eta {eta}; at least {seeds} seeds), the slowest seed's steps to "
            "depth 24 are at least {factor}x the fastest's. A seed not there yet counts at its last step (a lower bound, "
            "so a ratio of {factor} holds at once); does not hold only once every seed got there, or ran the "
            "thesis's {horizon}.",
       delta=500.0, eta=1.0, seeds=SPREAD_SEEDS, factor=2.0, horizon=HORIZON_1V1)
def wide_spread(f: Facts, p):
    jobs = cell_jobs(f, p.delta, p.eta)
    if len(jobs) < p.seeds:
        return NOT_ENOUGH, f"seeds: {len(jobs)} job(s) in the cell, the test needs {p.seeds}", "", len(jobs), {}
    steps, observed = f.times(jobs, f.reached_24_at)
    if not observed.any():
        return NOT_ENOUGH, "steps: no seed of the cell reached depth 24 yet", "", len(jobs), {}
    ratio = float(steps.max() / steps[observed].min())
    measured = f"slowest / fastest seed's steps to depth 24: {ratio:.2f} ({observed.sum()} of {len(jobs)} got there; " \
               "a seed not there counts at its last step)"
    if ratio >= p.factor:
        return HOLDS, "", measured, len(jobs), {"ratio": ratio}
    if all(observed[i] or f.steps_done[j] >= p.horizon for i, j in enumerate(jobs)):
        return DOES_NOT_HOLD, "", measured, len(jobs), {"ratio": ratio}
    return NOT_ENOUGH, "steps: seeds not at depth 24 yet could still widen the spread", measured, len(jobs), {"ratio": ratio}


@claim("dip-past-diameter", "8.1.2", "Fig. 8.7",
       statement="The episode length drops once the depth passes the player's diameter (after the increment to depth 4).",
       quote="8.1.2: \"In both experiments, we notice that after the fourth increment, the average training length drops "
             "down. This can be explained by the fact that the agent has a diameter of 3\"",
       test="Per eta-1 job: the mean training length after the increment to depth {past} over the mean before it "
            "(each window at most {window} steps and never past the neighbouring increments) is below 1 and below the "
            "same ratio averaged over the increments to depths {control} (the control: past depth 1, off the rising "
            "depth-0 curve). More than {level:.0%} of the eta-1 jobs show the dip.",
       level=MOST, past=4.0, control=(2.0, 3.0), window=DIP_WINDOW)
def dip_past_diameter(f: Facts, p):
    jobs = [j for j in f.jobs(INCREMENTAL) if float(f.flat[j].get("curriculum.eta", 0)) == 1.0]
    outcomes, shown = {}, []
    for j in jobs:
        ep, incs = f.episodes(j), f.increments(j).to_dict("records")
        ratios = {}
        for i, inc in enumerate(incs):
            s = inc["step"]
            prev = incs[i - 1]["step"] if i else -np.inf
            nxt = incs[i + 1]["step"] if i + 1 < len(incs) else np.inf
            end = min(s + p.window, nxt)
            after = ep[(ep["step"] > s) & (ep["step"] <= end)]["length"]
            prior = ep[(ep["step"] > max(s - p.window, prev)) & (ep["step"] <= s)]["length"]
            if len(after) and len(prior) and f.steps_done[j] >= end:
                ratios[inc["new_depth"]] = float(after.mean() / prior.mean())
        control = [ratios[d] for d in p.control if d in ratios]
        if p.past in ratios and control:
            outcomes[j] = ratios[p.past] < 1.0 and ratios[p.past] < np.mean(control)
            shown.append(f"{ratios[p.past]:.2f}/{np.mean(control):.2f}")
        elif not f.ended[j]:
            outcomes[j] = None   # a job that ended short of depth 4 says nothing about the dip: left out
    extra = "; after/before ratio at depth 4 / control: " + ", ".join(shown) if shown else ""
    return share_claim(f, p, outcomes, f"dip at depth {p.past:g} below 1 and below the control", 0, extra,
                       why="not past depth 4 yet")


@claim("no-forgetting", "6.3", "(none: chapter 8 does not measure it)",
       statement="A policy trained incrementally to depth 24 still plays the earlier depths: no forgetting.",
       quote="6.3: \"when the agent moves to a new task, it will still experience MDPs of previously solved tasks. This "
             "approach has the benefit to allow adaptation on previously unseen transitions while preventing catastrophic "
             "forgetting\"; 9.1: \"an optimal policy at the final and main task that generalizes over all previous "
             "sub-tasks in the sequence\".",
       test="Each incremental job at delta {delta}, eta {eta} that reached depth 24, its final policy evaluated by "
            "`slimebot eval` at depths {depths} against its last champion: it has not forgotten where every earlier "
            "depth's mean length is at least {keep:.0%} of its mean length at depth 24 (a narrower court is no harder). "
            "Jobs playing below {random} at depth 24 are left out (nothing to forget). More than {level:.0%} of the "
            "seeds have not forgotten.",
       level=MOST, delta=500.0, eta=1.0, depths=(0.0, 4.0, 8.0, 12.0, 16.0, 20.0), keep=0.8, random=LEFT_RANDOM_PLAY)
def no_forgetting(f: Facts, p):
    outcomes, shown, missing = {}, [], 0
    for j in cell_jobs(f, p.delta, p.eta):
        if math.isnan(f.reached_24_at(j)):
            continue
        recall = f.recalls(j).set_index("depth")["mean_length"] if len(f.recalls(j)) else pd.Series(dtype=float)
        if MAX_DEPTH not in recall or any(d not in recall for d in p.depths):
            outcomes[j], missing = None, missing + 1
            continue
        if recall[MAX_DEPTH] < p.random:
            continue
        worst = float(min(recall[d] for d in p.depths))
        outcomes[j] = worst >= p.keep * recall[MAX_DEPTH]
        shown.append(f"{worst:.0f}/{recall[MAX_DEPTH]:.0f}")
    extra = "; worst earlier depth / depth 24: " + ", ".join(shown) if shown else ""
    return share_claim(f, p, outcomes, "keep every earlier depth", 0, extra,
                       why=f"{missing} job(s) at depth 24 not evaluated at every depth yet: run `slimebot eval JOB_DIR`")


# ----------------------------------------------------------------------------- 8.2

def late_team_means(f: Facts, job: str) -> dict | None:
    """Means over the last quarter of a 2v2 job's episodes: length, and per teammate reward,
    contacts and region steps."""
    ep = f.episodes(job)
    if len(ep) < 4:
        return None
    late = late_episodes(ep)

    def pair(column):
        return late[[f"{column}.teammate-1", f"{column}.teammate-2"]].mean().to_numpy(dtype=float)
    return {"length": float(late["length"].mean()), "reward": pair("reward"), "contacts": pair("contacts"),
            "region": pair("region_steps")}


def team_check(f: Facts, p, experiment: str, outcome: Callable[[dict], bool], what: str, show: Callable[[dict], str]):
    """A share test over one condition's 2v2 jobs, on each job's last quarter.

    The thesis describes the teammates' behaviour in a given state: the 2D teams once they
    had solved the game (8.2.1: near-optimal "within 20 million"), the 3D teams at full depth
    (8.2.2). The teammates' contacts and positions change while a team learns, so a job is
    judged once it is in that state, or has run the thesis's horizon; before, it is undecided."""
    jobs = f.jobs(experiment, env__reward=p.reward)
    outcomes, shown = {}, []
    for j in jobs:
        late = late_team_means(f, j)
        ready = late is not None and (late["length"] >= NEAR_OPTIMAL if experiment == TEAM_2D
                                      else not math.isnan(f.reached_24_at(j)))
        if late is None or not ready and f.steps_done[j] < p.horizon:
            outcomes[j] = None
            shown.append(f"{show(late)} (not {'near-optimal' if experiment == TEAM_2D else 'at depth 24'} yet)"
                         if late else "no episodes")
            continue
        outcomes[j] = bool(outcome(late))
        shown.append(show(late))
    state = "does not play near-optimally" if experiment == TEAM_2D else "is not at depth 24"
    return share_claim(f, p, outcomes, what, p.horizon, "; " + ", ".join(shown) if shown else "",
                       why=f"the team {state} yet, and ran less than {millions(p.horizon)}")


def _ratio(pair: np.ndarray) -> float:
    return float(pair.max() / max(pair.min(), 1e-9))


def _contacts(late: dict) -> str:
    return f"contacts {late['contacts'][0]:.1f}/{late['contacts'][1]:.1f}"


def _region(late: dict) -> str:
    return f"region steps {late['region'][0]:.0f}/{late['region'][1]:.0f} in {late['length']:.0f}"


def _rewards(late: dict) -> str:
    return f"rewards {late['reward'][0]:.2f}/{late['reward'][1]:.2f}"


@claim("team-2d-shaped-optimal", "8.2.1", "Fig. 8.19a",
       statement="Under the shaped reward the 2D team plays near-optimally within 20M steps.",
       quote="8.2.1: \"the team has been able to solve the game close to the optimal episode length within 20 million "
             "timesteps\"",
       test="More than {level:.0%} of the team-2d {reward}-reward seeds reach an evaluation mean length of {length} within "
            "{horizon} steps.",
       level=MOST, reward="shaped", length=NEAR_OPTIMAL, horizon=HORIZON_2D_TEAM)
@claim("team-2d-common-optimal", "8.2.1", "Fig. 8.16a",
       statement="Under the common reward the 2D team plays near-optimally within 20M steps.",
       quote="8.2.1: \"In fewer than 20 million timesteps, the PPO team working independently successfully achieved an "
             "optimal episode length solution for the 2D game.\"",
       test="More than {level:.0%} of the team-2d {reward}-reward seeds reach an evaluation mean length of {length} within "
            "{horizon} steps.",
       level=MOST, reward="common", length=NEAR_OPTIMAL, horizon=HORIZON_2D_TEAM)
def team_2d_optimal(f: Facts, p):
    jobs = f.jobs(TEAM_2D, env__reward=p.reward)
    outcomes = {j: f.reach_outcome(j, f.first_reaching(j, p.length), p.horizon) for j in jobs}
    return share_claim(f, p, outcomes, f"reach an evaluation of {p.length:g} within {millions(p.horizon)}", p.horizon)


@claim("team-3d-common-lazy-selfish", "8.2.2", "Fig. 8.22",
       statement="Under the common reward in 3D one teammate is lazy and the other selfish.",
       quote="8.2.2: \"In Figure 8.22 we notice that the blue agent was lazy and the orange agent was selfish during the "
             "training. The orange agent was the one generating the increment.\"",
       test="In more than {level:.0%} of the team-3d {reward}-reward seeds, judged at depth 24 (or at {horizon} steps), one "
            "teammate's ball contacts per episode over the last quarter are at least {factor}x the other's.",
       level=MOST, reward="common", factor=DIVERGED, horizon=HORIZON_3D_COMMON, experiment=TEAM_3D)
@claim("common-contacts-diverge", "8.2.1", "Figs. 8.16, 8.17a",
       statement="Under the common reward the 2D teammates' ball contacts diverge: one lazy, one selfish teammate.",
       quote="8.2.1: \"we notice a big difference between the number of times both agents hit the ball on average. The "
             "number of times the blue agent collides with the ball decreases significantly while increasing for the "
             "orange agent.\"",
       test="In more than {level:.0%} of the team-2d {reward}-reward seeds, judged once they play near-optimally (or at "
            "{horizon} steps), one teammate's ball contacts per episode over the last quarter of the run are at least "
            "{factor}x the other's (a \"big difference\": the lazy teammate makes at most half the contacts).",
       level=MOST, reward="common", factor=DIVERGED, horizon=HORIZON_2D_TEAM, experiment=TEAM_2D)
def contacts_diverge(f: Facts, p):
    return team_check(f, p, p.experiment, lambda late: _ratio(late["contacts"]) >= p.factor,
                      f"have one teammate's ball contacts >= {p.factor:g}x the other's", _contacts)


@claim("common-one-stops-visiting", "8.2.1", "Fig. 8.17b",
       statement="Under the common reward one 2D teammate stops following the ball into the other's region.",
       quote="8.2.1: \"Figure 8.17 (b) shows that, how many times on average each agent was leaving its initial corner "
             "to follow the ball\" (the lazy one \"probably stuck in a corner\")",
       test="In more than {level:.0%} of those seeds (judged as above), one teammate spends at most {share:.0%} of the "
            "episode's steps in the other's region over the last quarter of the run. (The logs count steps in the "
            "region, where the thesis counts visits.)",
       level=MOST, reward="common", share=VANISHED, horizon=HORIZON_2D_TEAM)
def common_one_stops_visiting(f: Facts, p):
    return team_check(f, p, TEAM_2D, lambda late: late["region"].min() <= p.share * late["length"],
                      f"have a teammate spend <= {p.share:.0%} of the episode in the other's region", _region)


@claim("team-3d-shaped-contacts-equal", "8.2.2", "Fig. 8.25a",
       statement="Under the shaped reward in 3D both teammates hit the ball about equally often.",
       quote="8.2.2: \"Figure 8.25 (a) shows that on average both agents kept the same performance in terms of "
             "collisions with the ball.\"",
       test="In more than {level:.0%} of the team-3d {reward}-reward seeds, judged at depth 24 (or at {horizon} steps), the "
            "teammates' ball contacts over the last quarter are within {factor}x of each other.",
       level=MOST, reward="shaped", factor=CLOSE, horizon=HORIZON_3D_SHAPED, experiment=TEAM_3D)
@claim("shaped-contacts-close", "8.2.1", "Figs. 8.19, 8.20a",
       statement="Under the shaped reward both 2D teammates hit the ball about equally often.",
       quote="8.2.1: \"We notice the effectiveness of the approach in Figure 8.20 (a) where both agents are equitably "
             "hitting the ball\"",
       test="In more than {level:.0%} of the team-2d {reward}-reward seeds, judged once they play near-optimally (or at "
            "{horizon} steps), the teammates' ball contacts over the last quarter are within {factor}x of each other.",
       level=MOST, reward="shaped", factor=CLOSE, horizon=HORIZON_2D_TEAM, experiment=TEAM_2D)
def contacts_close(f: Facts, p):
    return team_check(f, p, p.experiment, lambda late: _ratio(late["contacts"]) <= p.factor,
                      f"have contacts within {p.factor:g}x of each other", _contacts)


@claim("team-3d-shaped-visits-vanish", "8.2.2", "Fig. 8.25b",
       statement="Under the shaped reward in 3D the visits to the teammate's region vanish.",
       quote="8.2.2: \"Let's start with Figure 8.25 (b) which shows how quickly both agents stopped moving to the "
             "prohibited areas.\"",
       test="In more than {level:.0%} of those seeds (judged as above), both teammates spend at most {share:.0%} of the "
            "episode's steps in the other's region (z < 0 or z >= 0, docs/environment.md) over the last quarter.",
       level=MOST, reward="shaped", share=VANISHED, horizon=HORIZON_3D_SHAPED, experiment=TEAM_3D)
@claim("shaped-region-visits-vanish", "8.2.1", "Fig. 8.20b",
       statement="Under the shaped reward the visits to the 2D teammate's region vanish.",
       quote="8.2.1: \"8.20 (b) shows that both agents lose interest in spending too much time on the teammate's region.\"",
       test="In more than {level:.0%} of those seeds (judged as above), both teammates spend at most {share:.0%} of the "
            "episode's steps in the other's region over the last quarter.",
       level=MOST, reward="shaped", share=VANISHED, horizon=HORIZON_2D_TEAM, experiment=TEAM_2D)
def visits_vanish(f: Facts, p):
    return team_check(f, p, p.experiment, lambda late: late["region"].max() <= p.share * late["length"],
                      f"have both teammates spend <= {p.share:.0%} of the episode in the other's region", _region)


def team_3d_claims(reward: str, horizon: float, figure: str, quote: str):
    """The two team-3d claims the thesis makes of both rewards, for one (each condition on its own seeds)."""
    common = dict(level=MOST, reward=reward, horizon=horizon)
    claim(f"team-3d-{reward}-reaches-24", "8.2.2", f"Fig. {figure}",
          statement=f"The team of two independent PPOs reaches depth 24 incrementally ({reward} reward, delta 1200, eta 1).",
          quote=quote,
          test="More than {level:.0%} of the team-3d {reward}-reward seeds reach depth 24 within {horizon} steps.",
          **common)(team_reaches_full_depth)
    claim(f"team-3d-{reward}-below-optimal", "8.2.2", f"Fig. {figure}",
          statement=f"At depth 24 the team ({reward} reward) stays below the optimal episode length.",
          quote=quote,
          test="More than {level:.0%} of the team-3d {reward}-reward seeds that reached depth 24 have no evaluation there of "
               "{length} within {horizon} steps.", length=NEAR_OPTIMAL, **common)(team_below_optimal)


def team_reaches_full_depth(f: Facts, p):
    jobs = f.jobs(TEAM_3D, env__reward=p.reward)
    outcomes = {j: f.reach_outcome(j, f.reached_24_at(j), p.horizon) for j in jobs}
    extra = f"; final depths {', '.join(f'{f.final_depth(j):g}' for j in jobs)}" if jobs else ""
    return share_claim(f, p, outcomes, f"reach depth 24 within {millions(p.horizon)}", p.horizon, extra)


def team_below_optimal(f: Facts, p):
    jobs = [j for j in f.jobs(TEAM_3D, env__reward=p.reward) if not math.isnan(f.reached_24_at(j))]
    reached = {j: f.reach_outcome(j, f.first_reaching(j, p.length, MAX_DEPTH), p.horizon) for j in jobs}
    outcomes = {j: None if v is None else not v for j, v in reached.items()}
    best = [f"{f.evals(j).loc[f.evals(j)['depth'] >= MAX_DEPTH, 'mean_length'].max():.0f}" for j in jobs]
    extra = f"; best evaluation at depth 24: {', '.join(best)}" if jobs else ""
    return share_claim(f, p, outcomes, f"stay below {p.length:g} at depth 24 for {millions(p.horizon)}", p.horizon, extra,
                       why=undecided_reason(f, jobs, p.horizon) or "not at depth 24")


team_3d_claims("common", HORIZON_3D_COMMON, "8.21a",
               "8.2.2: \"Although the team managed to reach the depth of 24, we can see in 8.21 (a) that the team didn't "
               "manage to approximate the maximum average episode length. The team performance fluctuates between 1500 "
               "and 2000 after 40 million timesteps.\"")
team_3d_claims("shaped", HORIZON_3D_SHAPED, "8.24a",
               "8.2.2: \"although the team managed to increment up to the depth of 24, after reaching the full "
               "environment space, the average lifetime in the game didn't progress up to the optimum with a training "
               "horizon close to 200 million timesteps.\"")


@claim("team-3d-shaped-rewards-similar", "8.2.2", "Fig. 8.24b",
       statement="Under the shaped reward in 3D the teammates' rewards are similar.",
       quote="8.2.2: \"Figure 8.24 (b) shows that their reward was similar throughout the training horizon.\"",
       test="In more than {level:.0%} of those seeds (judged as above), the teammates' mean training rewards per episode "
            "over the last quarter differ by at most {points} points.",
       level=MOST, reward="shaped", points=SIMILAR_REWARD, horizon=HORIZON_3D_SHAPED)
def team_3d_rewards_similar(f: Facts, p):
    return team_check(f, p, TEAM_3D, lambda late: abs(late["reward"][0] - late["reward"][1]) <= p.points,
                      f"have rewards within {p.points:g} points", _rewards)


def mixed_or_missing(f: Facts, experiment: str):
    if experiment in f.mixed:
        return NOT_ENOUGH, ("seeds: the sweep's " + experiment + " jobs differ in more than the grid ("
                            + "; ".join(f.mixed[experiment]) + "); check each recipe in a sweep of its own"), "", 0, {}
    return NOT_ENOUGH, f"seeds: no {experiment} jobs", "", 0, {}


def by_section(claims: list[Claim]) -> tuple[Claim, ...]:
    return tuple(sorted(claims, key=lambda c: c.section))   # by section, else as registered


# The claims of the `fast`-recipe ten-seed program (sweeps/repro-v2.toml), registered at its launch
# (digest 1fd8a1ab3ca2e6e7): kept word for word, so that its verdicts stay decidable as they were.
CLAIMS: tuple[Claim, ...] = by_section(_REGISTERED)


def decide(facts: Facts, claim: Claim, params: dict | None = None) -> ClaimResult:
    """One claim's verdict (under ``params``, default its own)."""
    params = claim.params if params is None else params
    verdict, reason, measured, seeds, values = claim.check(facts, SimpleNamespace(**params))
    assert verdict in VERDICTS, verdict
    return ClaimResult(claim.id, claim.section, claim.figures, claim.statement, claim.test_text(params), measured,
                       verdict, reason, seeds, _plain(values), claim.quote)


def check_claims(sweep: Sweep, claims: tuple[Claim, ...] = CLAIMS) -> list[ClaimResult]:
    """Every claim's verdict on this sweep's logs, under the current definitions."""
    facts = Facts(sweep)
    return [decide(facts, c) for c in claims]


def claims_markdown(results: list[ClaimResult]) -> str:
    lines = ["| section | claim (figure) | test | measured | verdict |", "|---|---|---|---|---|"]
    for r in results:
        verdict = f"**{r.verdict}**" + (f" ({r.reason})" if r.reason else "")
        if r.changes:
            verdict += f"; under the current definition: **{r.current}** (changed: {r.changes})"
        lines.append(f"| {r.section} | {r.statement} ({r.figures}) | {r.test} | {r.measured or '-'} | {verdict} |")
    counts = {v: sum(r.verdict == v for r in results) for v in VERDICTS}
    lines += ["", "Verdicts: " + ", ".join(f"{n} {v}" for v, n in counts.items()) + ". A share of seeds decides only "
              "where its 95% Clopper-Pearson interval clears the claim's level whatever the undecided seeds (still "
              "running, or with budgets shorter than the test needs) turn out to be."]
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
