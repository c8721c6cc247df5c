"""The claims of the thesis-recipe program (``sweeps/thesis-v3/``): the repro-v2 claims, with the
tests a referee found lenient tightened to the thesis's own sentence, and the findings of
chapter 8 that had no claim. Registered before the program runs (``docs/reproduction/thesis-v3/``).

What changed from the repro-v2 set (:data:`slimebot.results.claims.CLAIMS`), claim by claim:

- ``depth-24-no-progress``: read at the thesis's 20M steps, no longer at twice the depth-0
  seeds' median (which held even where depth 24 would be learned at 5M);
- ``spread-over-seeds-wide``: the thesis's point, a seed still short of depth 24 at 20M (its
  Fig. 8.7b made 10 increments) beside seeds that got there, not "slowest over fastest >= 2";
- ``depth-0-every-seed-leaves`` is dropped: it stood in for ``delta-800-every-seed-24``, whose
  cell this program runs, and that claim reads "every" as every seed;
- ``no-forgetting``: an absolute length (the thesis's "optimally": 2,500) at every depth, each
  policy from the cell's one budget (20M), against the job's last champion at every depth;
- ``incremental-beats-stationary-24``: both sides read at the same step (20M), and "far
  longer" as near-optimal against random play (5x), not 2x;
- ``team-3d-*-below-optimal``: "below optimal" as the thesis saw it, above random play
  (1,500-2,000) and below 2,500, not a team stuck at random play;
- ``common-one-stops-visiting``: one teammate stays home *and* the other still goes there.

New: ``delta-800-every-seed-24``, ``eta-4-adapts-late``, ``init-depth-6-works``,
``no-optimal-delta-eta``, ``higher-delta-more-efficient``, ``team-3d-common-reward-below-zero``,
``shaped-rewards-differ``. Not a claim: "we tried some hyperparameter tuning" at depth 24
(8.1.1) names no values tried, so no test can say what would reproduce it.

Every other claim is the repro-v2 one, the same object.
"""

from __future__ import annotations

import math

import numpy as np

from slimebot.results.claims import (ALPHA, CLAIMS, DECIDING_SEEDS, DOES_NOT_HOLD, HOLDS, LEFT_RANDOM_PLAY, MOST,
                                     NEAR_OPTIMAL, NOT_ENOUGH, SIMILAR_REWARD, VANISHED, Claim, Facts, best_evals,
                                     by_section, cell_jobs, claim_into, count_text, km_text, mixed_or_missing,
                                     order_verdict, share_claim, share_verdict, stays_below, team_check, undecided_reason)
from slimebot.results.claims import _region, _rewards   # how the repro-v2 team claims show a team's numbers
from slimebot.results.experiments import INCREMENTAL, STATIONARY, TEAM_2D, TEAM_3D
from slimebot.results.figures import fmt, millions
from slimebot.results.stats import bootstrap_interval, logrank_p
from slimebot.results.survival import kaplan_meier
from slimebot.runlog.game import HORIZON_1V1, HORIZON_2D_TEAM, HORIZON_3D_COMMON, HORIZON_3D_SHAPED, MAX_DEPTH

CLAIM_SET = "thesis-v3"
SOLVED_VS_RANDOM = 5.0     # near-optimal (2,500) over random play (430-480): "solves" against "no progress"
RECALL_DEPTHS = (0.0, 4.0, 8.0, 12.0, 16.0, 20.0, 24.0)
DROPPED = ("depth-0-every-seed-leaves",)

_NEW: list[Claim] = []
claim = claim_into(_NEW)
_V2 = {c.id: c for c in CLAIMS}


def every_seed_verdict(outcomes: dict[str, bool | None], seeds: int) -> tuple[str, str]:
    """"Every seed": holds once all of at least ``seeds`` seeds are yes, fails at the first no."""
    if any(v is False for v in outcomes.values()):
        return DOES_NOT_HOLD, ""
    if len(outcomes) < seeds:
        return NOT_ENOUGH, f"seeds: {len(outcomes)} job(s) in the cell, the test needs {seeds}"
    if all(v is True for v in outcomes.values()):
        return HOLDS, ""
    return NOT_ENOUGH, f"steps: {sum(v is None for v in outcomes.values())} seed(s) still undecided"


# ----------------------------------------------------------------------------- 8.1.1

@claim("depth-24-no-progress", "8.1.1", "Fig. 8.2",
       statement="Trained from scratch at the full depth 24, the agent shows no progress in 20M steps.",
       quote=_V2["depth-24-no-progress"].quote,
       test="More than {level:.0%} of the stationary depth-24 seeds have no evaluation of {random} (rallies) within "
            "the thesis's {horizon} steps; a seed with one counts no at once.",
       level=MOST, random=LEFT_RANDOM_PLAY, horizon=HORIZON_1V1)
def depth24_no_progress_in_20m(f: Facts, p):
    jobs = f.jobs(STATIONARY, curriculum__init_depth=MAX_DEPTH)
    best = best_evals(f, jobs)
    extra = "; best evaluation lengths: " + ", ".join(f"{b:.0f}" for b in best.values()) if jobs else ""
    return share_claim(f, p, stays_below(f, jobs, p.random, p.horizon),
                       f"stay below {p.random:g} for {millions(p.horizon)} steps", p.horizon, extra, {"best_eval": best})


# ----------------------------------------------------------------------------- 8.1.2

@claim("delta-800-every-seed-24", "8.1.2", "Fig. 8.10a",
       statement="At delta 800, eta 1 every seed reaches depth 24 within 20M steps.",
       quote="8.1.2, delta 800: \"this means all initialization has been able to increment 24 times and started "
             "performing similarly before 20 million timesteps.\"",
       test="Every seed of the incremental delta {delta}, eta {eta} cell (the cell needs {seeds}) reaches depth 24 within "
            "{horizon} steps. Does not hold once one seed ran {horizon} without; the share's 95% interval is "
            "information, not the rule.",
       delta=800.0, eta=1.0, seeds=DECIDING_SEEDS, horizon=HORIZON_1V1)
def every_seed_reaches_24(f: Facts, p):
    jobs = cell_jobs(f, p.delta, p.eta)
    reached = {j: f.reached_24_at(j) for j in jobs}
    outcomes = {j: f.reach_outcome(j, reached[j], p.horizon) for j in jobs}
    verdict, reason = every_seed_verdict(outcomes, p.seeds)
    steps = sorted(s for s in reached.values() if not math.isnan(s))
    measured = count_text(outcomes, f"reach depth 24 within {millions(p.horizon)}")
    measured += f"; at {', '.join(millions(s) for s in steps)}" if steps else ""
    return verdict, reason, measured, len(jobs), {"full_depth": reached}


@claim("spread-over-seeds-wide", "8.1.2", "Figs. 8.7b, 8.8a",
       statement="At delta 500, eta 1 some seeds reach full depth within 20M steps and at least one does not.",
       quote="8.1.2: \"Figure 8.7 (b) shows us that incremental learning is sensitive to the initialization of the "
             "agent's parameters. We notice in (b) that the agent was able to increment only 10 times in 20 million "
             "timesteps of training.\"; (a): \"for others, adaptations to the increment are very slow or not effective "
             "in 20 million timesteps.\"",
       test="In the delta {delta}, eta {eta} cell (the cell needs {seeds} seeds), at least one seed reaches depth 24 within "
            "{horizon} steps and at least one ran {horizon} without reaching it. Does not hold where every seed "
            "reached depth 24 within {horizon}, or none did.",
       delta=500.0, eta=1.0, seeds=DECIDING_SEEDS, horizon=HORIZON_1V1)
def some_seed_short_at_20m(f: Facts, p):
    jobs = cell_jobs(f, p.delta, p.eta)
    outcomes = {j: f.reach_outcome(j, f.reached_24_at(j), p.horizon) for j in jobs}
    fast, short = sum(v is True for v in outcomes.values()), sum(v is False for v in outcomes.values())
    measured = (f"{fast} of {len(jobs)} seeds reached depth 24 within {millions(p.horizon)}, {short} ran it without; "
                "final depths " + ", ".join(f"{f.final_depth(j):g}" for j in jobs))
    values = {"reached": fast, "short": short}
    if len(jobs) < p.seeds:
        return NOT_ENOUGH, f"seeds: {len(jobs)} job(s) in the cell, the test needs {p.seeds}", measured, len(jobs), values
    if fast and short:
        return HOLDS, "", measured, len(jobs), values
    if fast == len(jobs) or short == len(jobs):
        return DOES_NOT_HOLD, "", measured, len(jobs), values
    return NOT_ENOUGH, "steps: seeds not at depth 24 are still running", measured, len(jobs), values


@claim("eta-4-adapts-late", "8.1.2", "Fig. 8.8b",
       statement="At delta 500, eta 4 adapts later than eta 1, but adapts on average.",
       quote="8.1.2: \"(b): For step size eta = 4 ... with a bigger step, the beginning of the adaptation occurs very "
             "late for all the different initializations. However, the agents still adapt on average.\"",
       test="Two parts, both needed. Adapts: more than {level:.0%} of the delta-500 eta-4 seeds reach depth 24 within "
            "{horizon} (a share test). Late: the steps to the first evaluation of {random} at depth {depth} or deeper "
            "(censored at a seed's last step) are longer for eta 4 than for eta 1, by a log-rank test with p < {alpha} "
            "and the Kaplan-Meier medians in that order. Does not hold where eta 4 is shown not to adapt or is "
            "significantly earlier.",
       level=MOST, horizon=HORIZON_1V1, random=LEFT_RANDOM_PLAY, depth=4.0, alpha=ALPHA)
def eta4_late(f: Facts, p):
    cells = {eta: cell_jobs(f, 500.0, eta) for eta in (1.0, 4.0)}
    if not all(cells.values()):
        return NOT_ENOUGH, "seeds: needs the delta-500 cells of eta 1 and eta 4", "", 0, {}
    outcomes = {j: f.reach_outcome(j, f.reached_24_at(j), p.horizon) for j in cells[4.0]}
    adapts, why = share_verdict(outcomes, p.level, undecided_reason(f, cells[4.0], p.horizon))
    times = {eta: f.times(jobs, lambda j: f.first_reaching(j, p.random, p.depth)) for eta, jobs in cells.items()}
    ests = {eta: kaplan_meier(*t) for eta, t in times.items()}
    pv = logrank_p(*times[1.0], *times[4.0])
    m1, m4 = ests[1.0].median, ests[4.0].median
    later = order_verdict(pv if m4 > m1 else 1.0, pv if m4 < m1 else 1.0)
    measured = (f"adapts: {count_text(outcomes, f'reach depth 24 within {millions(p.horizon)}')}; steps to {p.random:g} at "
                f"depth {p.depth:g}+: eta 1 {km_text(ests[1.0])}, eta 4 {km_text(ests[4.0])}; log-rank p = {pv:.3g}")
    seeds = min(len(c) for c in cells.values())
    if DOES_NOT_HOLD in (adapts, later):
        return DOES_NOT_HOLD, "", measured, seeds, {"p": pv}
    if adapts == HOLDS and later == HOLDS:
        return HOLDS, "", measured, seeds, {"p": pv}
    reasons = ([why] if adapts == NOT_ENOUGH else []) + ([f"late: log-rank p = {pv:.3g}"] if later == NOT_ENOUGH else [])
    kind = "steps" if any(r.startswith("steps") for r in reasons) or any(not f.ended[j] for c in cells.values() for j in c) \
        else "seeds"
    return NOT_ENOUGH, f"{kind}: " + "; ".join(reasons), measured, seeds, {"p": pv}


@claim("init-depth-6-works", "8.1.2", "(none: stated in the text)",
       statement="Incremental training can start from a depth of 6 and reach depth 24 within 20M steps.",
       quote="8.1.2: \"The highest successful initial depth we tested is 6. However, we would not determine if it is the "
             "maximum that the agent can start training with.\"",
       test="More than {level:.0%} of the incremental seeds starting at depth {init} (delta {delta}, eta {eta}: a cell of its "
            "own, apart from the depth-0 grid) reach depth 24 within {horizon} steps.",
       level=MOST, init=6.0, delta=1000.0, eta=1.0, horizon=HORIZON_1V1)
def init_depth_6(f: Facts, p):
    jobs = f.jobs(INCREMENTAL, curriculum__init_depth=p.init, curriculum__delta=p.delta, curriculum__eta=p.eta)
    outcomes = {j: f.reach_outcome(j, f.reached_24_at(j), p.horizon) for j in jobs}
    return share_claim(f, p, outcomes, f"reach depth 24 within {millions(p.horizon)} from depth {p.init:g}", p.horizon)


def _grid_times(f: Facts):
    """Eq. 6.4's per-job times of the incremental jobs that start at depth 0 (the thesis's grid), or a
    verdict's five results saying why there are none."""
    runs, times = f.incremental_times()
    if runs is None:
        return None, mixed_or_missing(f, INCREMENTAL)
    times = times[[f.init_depth(j) == 0.0 for j in times["job_id"]]] if len(times) else times
    return times, None


def _cell_km(f: Facts, cell) -> tuple[np.ndarray, np.ndarray]:
    steps = cell["long_play"].to_numpy(dtype=float)
    observed = ~np.isnan(steps)
    return np.where(observed, steps, [f.steps_done[j] for j in cell["job_id"]]).astype(float), observed


@claim("no-optimal-delta-eta", "8.1.2", "Eq. 6.4, Figs. 8.9-8.15",
       statement="No combination of delta and eta is best: the initialization matters as much.",
       quote="8.1.2, summary: \"The overall training has shown that there is no optimal combination of (delta, eta) that "
             "results in the best training experience because the model initialization has a role to play in the "
             "adaptation ability of the agent.\"",
       test="Eq. 6.4's f(delta, eta) per seed: the steps to full depth and then an evaluation of {length} there (censored "
            "at a seed's last step), over the depth-0 incremental cells (at least {cells}, each of {seeds} seeds that ran "
            "{horizon}). Holds where the cell with the lowest Kaplan-Meier median is not faster than the runner-up by a "
            "log-rank test (p >= {alpha}); does not hold where it is (p < {alpha}): one combination is best.",
       length=NEAR_OPTIMAL, cells=4, seeds=DECIDING_SEEDS, horizon=HORIZON_1V1, alpha=ALPHA)
def no_optimal_cell(f: Facts, p):
    times, missing = _grid_times(f)
    if missing:
        return missing
    cells = {(float(d), float(e)): c for (d, e), c in times.groupby(["delta", "eta"])} if len(times) else {}
    full = {k: c for k, c in cells.items() if len(c) >= p.seeds}
    if len(full) < p.cells:
        return NOT_ENOUGH, f"seeds: {len(full)} cell(s) of {p.seeds} seeds, the test needs {p.cells}", "", len(cells), {}
    if any(f.steps_done[j] < p.horizon and not f.ended[j] for c in full.values() for j in c["job_id"]):
        return NOT_ENOUGH, "steps: some jobs of the cells are still running", "", len(full), {}
    ests = {k: kaplan_meier(*_cell_km(f, c)) for k, c in full.items()}
    best, second = sorted(full, key=lambda k: (ests[k].median, k))[:2]
    pv = logrank_p(*_cell_km(f, full[best]), *_cell_km(f, full[second]))
    name = lambda k: f"delta {fmt(k[0])}, eta {fmt(k[1])}"   # noqa: E731
    measured = (f"fastest cell {name(best)}: {km_text(ests[best])}; runner-up {name(second)}: {km_text(ests[second])}; "
                f"log-rank p = {pv:.3g}")
    return (HOLDS if pv >= p.alpha else DOES_NOT_HOLD), "", measured, len(full), {"p": pv}


@claim("higher-delta-more-efficient", "8.1.2", "Eq. 6.4, Figs. 8.12-8.15",
       statement="A higher performance threshold delta makes training more efficient on average.",
       quote="8.1.2, summary: \"But we can conclude that a high-performance threshold may lead on average to more "
             "efficient training\"",
       test="Eq. 6.4's f(delta, eta) per seed (as no-optimal-delta-eta), the seeds of every eta pooled: the highest "
            "delta's seeds get there sooner than the lowest delta's, by a log-rank test with p < {alpha} and the "
            "Kaplan-Meier medians in that order. Does not hold where the lowest delta's are significantly sooner. The "
            "jobs must have ended ({horizon}).",
       alpha=ALPHA, horizon=HORIZON_1V1)
def higher_delta_sooner(f: Facts, p):
    times, missing = _grid_times(f)
    if missing:
        return missing
    deltas = sorted(float(d) for d in times["delta"].unique()) if len(times) else []
    if len(deltas) < 2:
        return NOT_ENOUGH, "seeds: needs two deltas", f"deltas {', '.join(fmt(d) for d in deltas)}", 0, {}
    low, high = (times[times["delta"] == d] for d in (deltas[0], deltas[-1]))
    if any(not f.ended[j] for j in [*low["job_id"], *high["job_id"]]):
        return NOT_ENOUGH, "steps: some jobs are still running", "", min(len(low), len(high)), {}
    km = {d: kaplan_meier(*_cell_km(f, c)) for d, c in ((deltas[0], low), (deltas[-1], high))}
    pv = logrank_p(*_cell_km(f, high), *_cell_km(f, low))
    m_low, m_high = km[deltas[0]].median, km[deltas[-1]].median
    verdict = order_verdict(pv if m_high < m_low else 1.0, pv if m_low < m_high else 1.0)
    measured = (f"delta {fmt(deltas[-1])}: {km_text(km[deltas[-1]])}; delta {fmt(deltas[0])}: {km_text(km[deltas[0]])}; "
                f"log-rank p = {pv:.3g}")
    reason = "" if verdict != NOT_ENOUGH else f"seeds: log-rank p = {pv:.3g}, {p.alpha:g} or more"
    return verdict, reason, measured, min(len(low), len(high)), {"p": pv}


@claim("incremental-beats-stationary-24", "8.1.2", "Fig. 8.7a against Fig. 8.2",
       statement="At 20M steps, incremental training plays near-optimal episodes at depth 24 where training at depth 24 "
                 "from scratch stays at random play.",
       quote=_V2["incremental-beats-stationary-24"].quote,
       test="Every job read at the same step, its last evaluation at or before {at}: the delta {delta}, eta {eta} jobs at "
            "depth 24 then, against the stationary depth-24 jobs (every job of both sides run to {at}). The ratio of "
            "the two means is at least {factor}x (near-optimal over random play) by a 95% stratified bootstrap "
            "interval above {factor}; below {factor} by one under it.",
       delta=500.0, eta=1.0, at=HORIZON_1V1, factor=SOLVED_VS_RANDOM)
def longer_at_equal_steps(f: Facts, p):
    sides = {"incremental": cell_jobs(f, p.delta, p.eta), "stationary": f.jobs(STATIONARY, curriculum__init_depth=MAX_DEPTH)}
    if not all(sides.values()):
        return NOT_ENOUGH, "seeds: needs the incremental cell and the stationary depth-24 jobs", "", 0, {}
    short = [j for jobs in sides.values() for j in jobs if f.steps_done[j] < p.at]
    if short:
        return NOT_ENOUGH, f"steps: {len(short)} job(s) have not run {millions(p.at)} yet", "", len(sides["incremental"]), {}

    def last_eval(j):
        ev = f.evals(j)
        ev = ev[ev["step"] <= p.at]
        return ev.iloc[-1] if len(ev) else None
    read = {k: [e for e in map(last_eval, jobs) if e is not None] for k, jobs in sides.items()}
    sample = {"ours": np.array([float(e["mean_length"]) for e in read["incremental"] if e["depth"] >= MAX_DEPTH]),
              "theirs": np.array([float(e["mean_length"]) for e in read["stationary"]])}
    measured = (f"at {millions(p.at)}: {len(sample['ours'])} of {len(sides['incremental'])} incremental jobs at depth 24, "
                f"{len(sample['theirs'])} stationary")
    if len(sample["ours"]) < 2 or len(sample["theirs"]) < 2:
        return NOT_ENOUGH, "seeds: fewer than two jobs a side to compare", measured, len(sample["ours"]), {}

    def ratio(s):
        return float(np.mean(s["ours"]) / max(np.mean(s["theirs"]), 1.0))
    low, high = bootstrap_interval(sample, ratio)
    measured += (f": mean evaluation length {sample['ours'].mean():.0f} against {sample['theirs'].mean():.0f}, ratio "
                 f"{ratio(sample):.2f} [{low:.2f}, {high:.2f}]")
    verdict = HOLDS if low >= p.factor else DOES_NOT_HOLD if high < p.factor else NOT_ENOUGH
    reason = f"seeds: the 95% interval of the ratio includes {p.factor:g}" if verdict == NOT_ENOUGH else ""
    return verdict, reason, measured, len(sample["ours"]), {"ratio": ratio(sample)}


@claim("no-forgetting", "6.3", "(none: chapter 8 does not measure it)",
       statement="A policy trained incrementally to depth 24 plays every earlier depth optimally: no forgetting.",
       quote=_V2["no-forgetting"].quote,
       test="Each delta {delta}, eta {eta} job that reached depth 24, its final policy at the cell's one budget ({horizon}) "
            "evaluated by `slimebot eval` at depths {depths} against its last champion (the same opponent at every "
            "depth): it plays optimally everywhere where every depth's mean length is at least {length}. A policy from "
            "an earlier step than {horizon} is undecided. More than {level:.0%} of those seeds play every depth "
            "optimally.",
       level=MOST, delta=500.0, eta=1.0, depths=RECALL_DEPTHS, length=NEAR_OPTIMAL, horizon=HORIZON_1V1)
def plays_every_depth(f: Facts, p):
    outcomes, shown, early = {}, [], 0
    for j in cell_jobs(f, p.delta, p.eta):
        if math.isnan(f.reached_24_at(j)):
            continue
        recall = f.recalls(j)
        at_budget = len(recall) and float(recall["step"].iloc[0]) >= p.horizon
        lengths = recall.set_index("depth")["mean_length"] if at_budget else None
        if lengths is None or any(d not in lengths for d in p.depths):
            outcomes[j], early = None, early + 1
            continue
        worst = float(min(lengths[d] for d in p.depths))
        outcomes[j] = worst >= p.length
        shown.append(f"{worst:.0f}")
    extra = "; worst depth's mean length: " + ", ".join(shown) if shown else ""
    return share_claim(f, p, outcomes, f"play every depth at {p.length:g} or more", 0, extra,
                       why=f"{early} job(s) at depth 24 without a recall of their {millions(p.horizon)} policy at every "
                           "depth: run `slimebot eval JOB_DIR` once the job has ended")


# ----------------------------------------------------------------------------- 8.2

@claim("common-one-stops-visiting", "8.2.1", "Fig. 8.17b",
       statement="Under the common reward one 2D teammate stays home while the other still follows the ball into its "
                 "region.",
       quote=_V2["common-one-stops-visiting"].quote,
       test="In more than {level:.0%} of the team-2d {reward}-reward seeds (judged once they play near-optimally, or at "
            "{horizon} steps), over the last quarter of the run one teammate spends at most {share:.0%} of the "
            "episode's steps in the other's region and the other more than {share:.0%} in its teammate's. (The logs "
            "count steps in the region, where the thesis counts visits.)",
       level=MOST, reward="common", share=VANISHED, horizon=HORIZON_2D_TEAM)
def one_home_one_away(f: Facts, p):
    return team_check(f, p, TEAM_2D, lambda late: late["region"].min() <= p.share * late["length"] < late["region"].max(),
                      f"have one teammate at <= {p.share:.0%} in the other's region and the other above", _region)


@claim("shaped-rewards-differ", "8.2.1", "Fig. 8.19b",
       statement="Under the shaped reward the 2D teammates' rewards differ.",
       quote="8.2.1: \"in Figure 8.19 (b) observable dissimilarities in the shapes of the average rewards of the two "
             "agents can be attributed to differences in their respective reward functions.\"",
       test="In more than {level:.0%} of the team-2d {reward}-reward seeds (judged once they play near-optimally, or at "
            "{horizon} steps), the teammates' mean training rewards per episode over the last quarter differ by more "
            "than {points} points (the 3D claim's \"similar\" is within {points}).",
       level=MOST, reward="shaped", points=SIMILAR_REWARD, horizon=HORIZON_2D_TEAM)
def rewards_differ(f: Facts, p):
    return team_check(f, p, TEAM_2D, lambda late: abs(late["reward"][0] - late["reward"][1]) > p.points,
                      f"have rewards more than {p.points:g} points apart", _rewards)


@claim("team-3d-common-reward-below-zero", "8.2.2", "Fig. 8.21b",
       statement="Under the common reward in 3D the team's reward stays below 0.",
       quote="8.2.2: \"In (b) the fluctuation of the reward was expected to be centered around 0, as we are in a Self-Play "
             "training mode. However, it stayed lower and barely got close to zero.\"",
       test="In more than {level:.0%} of the team-3d {reward}-reward seeds (judged at depth 24, or at {horizon} steps), the "
            "teammates' mean training reward per episode over the last quarter is below 0.",
       level=MOST, reward="common", horizon=HORIZON_3D_COMMON)
def team_reward_below_zero(f: Facts, p):
    return team_check(f, p, TEAM_3D, lambda late: float(np.mean(late["reward"])) < 0.0, "have a mean reward below 0",
                      lambda late: f"reward {np.mean(late['reward']):.2f}")


def team_below_optimal_above_random(f: Facts, p):
    """Per team-3d job that reached depth 24: yes where its best evaluation there within the horizon
    lies in [random, length) (the thesis's 1,500-2,000), no where it reached ``length``, or ran the
    horizon at random play."""
    jobs = [j for j in f.jobs(TEAM_3D, env__reward=p.reward) if not math.isnan(f.reached_24_at(j))]
    outcomes, best = {}, {}
    for j in jobs:
        ev = f.evals(j)
        at24 = ev[(ev["depth"] >= MAX_DEPTH) & (ev["step"] <= p.horizon)]["mean_length"]
        best[j] = float(at24.max()) if len(at24) else np.nan
        if best[j] >= p.length:
            outcomes[j] = False
        elif f.steps_done[j] >= p.horizon:
            outcomes[j] = bool(best[j] >= p.random)
        else:
            outcomes[j] = None
    extra = f"; best evaluation at depth 24: {', '.join(f'{b:.0f}' for b in best.values())}" if jobs else ""
    return share_claim(f, p, outcomes, f"play between {p.random:g} and {p.length:g} at depth 24 for {millions(p.horizon)}",
                       p.horizon, extra, why=undecided_reason(f, jobs, p.horizon) or "not at depth 24")


for _reward, _horizon in (("common", HORIZON_3D_COMMON), ("shaped", HORIZON_3D_SHAPED)):
    _old = _V2[f"team-3d-{_reward}-below-optimal"]
    claim(_old.id, _old.section, _old.figures,
          statement=f"At depth 24 the team ({_reward} reward) plays above random but below the optimal episode length.",
          quote=_old.quote,
          test="More than {level:.0%} of the team-3d {reward}-reward seeds that reached depth 24 play there above random "
               "(a best evaluation of {random}) and never at {length} within {horizon} steps; a team still at random "
               "play at {horizon} counts no.",
          level=MOST, reward=_reward, random=LEFT_RANDOM_PLAY, length=NEAR_OPTIMAL, horizon=_horizon)(
        team_below_optimal_above_random)


def _thesis_v3() -> tuple[Claim, ...]:
    """The repro-v2 claims with each revised one replaced in place (same id), the dropped ones left
    out and the new ones added; ordered by section."""
    new = {c.id: c for c in _NEW}
    kept = [new.pop(c.id, c) for c in CLAIMS if c.id not in DROPPED]
    return by_section(kept + list(new.values()))


CLAIMS_V3: tuple[Claim, ...] = _thesis_v3()
