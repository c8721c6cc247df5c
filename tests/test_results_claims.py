"""The claims table: every finding of chapter 8 decided from synthetic logs where it holds,
where it does not, and where the logs are too short or too few to say.

A share of seeds decides only where its 95% Clopper-Pearson interval clears one half: six
seeds all saying yes hold (lower bound 0.54), all saying no fail; three of six decide nothing."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from slimebot.results.claims import CLAIMS, DOES_NOT_HOLD, HOLDS, NOT_ENOUGH, check_claims, claims_markdown, share_verdict
from slimebot.results.loaders import load_sweep
from slimebot.results.synthetic import job_config, scripted_run, write_job

M = 1_000_000
SEEDS = range(6)       # the fewest seeds whose unanimous share decides at level 1/2


def job(sweep, name, *, budget, evals=(), increments=(), mode="1v1", seed=0, stuck=False, init_depth=0.0,
        delta=500.0, eta=1.0, reward="common", lengths=None, contacts=None, region=None, rewards=None):
    """One synthetic job folder. Evaluations are (step, depth, mean length); without
    ``lengths`` the training episodes are ten of budget/10 steps each, so the log's last
    step is the budget (the job ended)."""
    lengths = [budget // 10] * 10 if lengths is None else lengths
    agents = 2 if mode == "2v2" else 1
    n = len(lengths)
    config = job_config(mode=mode, seed=seed, total_steps=budget, delta=delta, eta=eta, init_depth=init_depth,
                        stuck=stuck, reward=reward, checkpoint_every=budget)

    def per_episode(values):
        return None if values is None else np.tile(values, (n, 1))
    run = scripted_run(lengths, agents=agents, evals=evals, increments=increments, contacts=per_episode(contacts),
                       region_steps=per_episode(region), reward=per_episode(rewards))
    write_job(sweep / name, config, run)


def evals_every(budget, depth, length_at, every=M // 2):
    """Evaluations every ``every`` steps at ``depth``; ``length_at(step)`` is the mean length."""
    return [(s, depth, float(length_at(s))) for s in range(every, budget + 1, every)]


def stationary(sweep, depth, seed, budget, learned_at=None, plateau=2600.0, before=450.0, every=M // 2):
    """A stationary job whose evaluation jumps from ``before`` to ``plateau`` at ``learned_at``."""
    job(sweep, f"depth{depth:g}-seed{seed}", budget=budget, stuck=True, init_depth=depth, seed=seed,
        evals=evals_every(budget, depth, lambda s: plateau if learned_at is not None and s >= learned_at else before, every))


def incremental(sweep, delta, eta, seed, budget, depths_at=(), final_length=2800.0, between=800.0):
    """An incremental job whose depth grows by eta at each step of ``depths_at``; its evaluations
    are ``between`` long until depth 24, ``final_length`` there."""
    increments, depth = [], 0.0
    for step in depths_at:
        increments.append((step, depth, min(24.0, depth + eta)))
        depth = min(24.0, depth + eta)

    def depth_at(s):
        return min(24.0, sum(eta for t in depths_at if t < s))

    evals = [(s, depth_at(s), final_length if depth_at(s) >= 24 else between) for s in range(M // 2, budget + 1, M // 2)]
    job(sweep, f"delta{delta:g}-eta{eta:g}-seed{seed}", budget=budget, delta=delta, eta=eta, seed=seed,
        evals=evals, increments=increments)


CLAIM = {c.id: c for c in CLAIMS}


def verdict(sweep, claim_id):
    """The claim's verdict as check_claims decides it, the other claims left out (each decides
    from the sweep's facts alone; test_every_claim_has_a_verdict decides them all at once)."""
    (result,) = check_claims(load_sweep(sweep, workers=1), (CLAIM[claim_id],))
    return result


def depth0_control(sweep, budget=4 * M):
    for seed in range(3):
        stationary(sweep, 0.0, seed, budget, learned_at=M)


def assert_verdicts(claim: str, holds: Path, fails: Path, short: Path):
    """The claim holds on ``holds``, does not on ``fails``, lacks data on ``short``; the last result."""
    got = [verdict(sweep, claim) for sweep in (holds, fails, short)]
    assert [r.verdict for r in got] == [HOLDS, DOES_NOT_HOLD, NOT_ENOUGH], [f"{r.verdict}: {r.reason}; {r.measured}" for r in got]
    return got[2]


# --------------------------------------------------------------------------- the share rule

@pytest.mark.parametrize("yes, no, undecided, expected, kind", [
    (10, 0, 0, HOLDS, ""), (9, 1, 0, HOLDS, ""), (8, 2, 0, NOT_ENOUGH, "seeds"),
    (1, 9, 0, DOES_NOT_HOLD, ""), (2, 8, 0, NOT_ENOUGH, "seeds"), (0, 10, 0, DOES_NOT_HOLD, ""),
    (3, 3, 0, NOT_ENOUGH, "seeds"), (6, 0, 0, HOLDS, ""), (5, 0, 0, NOT_ENOUGH, "seeds"),
    (8, 0, 2, NOT_ENOUGH, "steps"),    # 10 of 10 would hold, 8 of 10 would not: the undecided decide
    (9, 0, 1, HOLDS, ""),              # holds whatever the undecided seed does
    (2, 7, 1, NOT_ENOUGH, "seeds"),    # 2 or 3 of 10: neither decides
])
def test_a_share_decides_only_where_its_interval_clears_the_level(yes, no, undecided, expected, kind):
    outcomes = {f"j{i}": v for i, v in enumerate([True] * yes + [False] * no + [None] * undecided)}
    got, reason = share_verdict(outcomes, 0.5)
    assert got == expected and reason.startswith(kind)


def test_each_share_claim_says_which_counts_of_ten_decide_it():
    for claim in CLAIMS:
        if "level" in claim.params:
            assert "Decided with 10 seeds at 9-10 of 10 (holds) and 0-1 of 10 (does not hold)" in claim.test_text()
        assert claim.quote.startswith(claim.section), claim.id   # the thesis's sentence, with its section


# --------------------------------------------------------------------------- 8.1.1


def test_depth0_learned(tmp_path):
    holds, fails, short, few = (tmp_path / n for n in "abcd")
    for seed in SEEDS:
        stationary(holds, 0.0, seed, 4 * M, learned_at=M * (1 + seed % 3))
        stationary(fails, 0.0, seed, 4 * M)
        stationary(short, 0.0, seed, M, learned_at=None if seed else M)       # the rest could still learn by 4M
        stationary(few, 0.0, seed, 4 * M, learned_at=M if seed % 2 else None)  # 3 of 6: the interval spans 1/2
    result = assert_verdicts("depth-0-learned", holds, fails, short)
    assert result.reason.startswith("steps") and "budget" in result.reason
    result = verdict(few, "depth-0-learned")
    assert result.verdict == NOT_ENOUGH and result.reason.startswith("seeds")
    assert "3 of 6 seeds" in result.measured and "95% CI" in result.measured


def test_does_the_stuck_half_ever_leave(tmp_path):
    holds, fails, short = tmp_path / "a", tmp_path / "b", tmp_path / "c"
    for seed in SEEDS:
        stationary(holds, 0.0, seed, 20 * M, learned_at=(1 + 3 * seed) * M, every=M)   # the last ones leave late
        stationary(fails, 0.0, seed, 20 * M, every=M)
        stationary(short, 0.0, seed, 2 * M, learned_at=None if seed % 2 else M)        # half stuck at 2M: undecided
    result = assert_verdicts("depth-0-every-seed-leaves", holds, fails, short)
    assert "Kaplan-Meier steps to leave: median" in verdict(holds, "depth-0-every-seed-leaves").measured
    assert result.reason.startswith("steps")


def test_depth24_no_progress_needs_a_depth0_control(tmp_path):
    holds, fails, short, no_control = (tmp_path / n for n in "abcd")
    for sweep in (holds, fails, short):
        depth0_control(sweep)                        # learned by 1M: the test needs 2M at depth 24
    for seed in SEEDS:
        stationary(holds, 24.0, seed, 4 * M)
        stationary(fails, 24.0, seed, 4 * M, learned_at=M, plateau=1500.0)
        stationary(short, 24.0, seed, M)
        stationary(no_control, 24.0, seed, 4 * M)
    assert_verdicts("depth-24-no-progress", holds, fails, short)
    result = verdict(no_control, "depth-24-no-progress")
    assert result.verdict == NOT_ENOUGH and "control" in result.reason


def test_wider_is_slower_needs_the_shrunk_depths_learned_and_a_significant_order(tmp_path):
    holds, fails, never, short = (tmp_path / n for n in "abcd")
    for seed in SEEDS:
        for depth, at in ((0.0, M + seed * 100_000), (4.0, 5 * M + seed * 100_000), (6.0, 9 * M + seed * 100_000)):
            stationary(holds, depth, seed, 20 * M, learned_at=at, every=100_000 if depth == 0 else M // 2)
        for depth, at in ((0.0, 9 * M), (4.0, 5 * M), (6.0, M)):            # the reverse order
            stationary(fails, depth, seed, 20 * M, learned_at=at)
        for depth, at in ((0.0, M), (4.0, 5 * M), (6.0, None)):             # depth 6 never learned in 20M
            stationary(never, depth, seed, 20 * M, learned_at=at)
        for depth, at in ((0.0, M), (4.0, None), (6.0, None)):              # 4 and 6 could still learn by 20M
            stationary(short, depth, seed, 4 * M, learned_at=at)
    assert_verdicts("wider-is-slower", holds, fails, short)
    result = verdict(never, "wider-is-slower")
    assert result.verdict == DOES_NOT_HOLD and "log-rank p" in result.measured   # a depth never learned is not "slower"


def test_depth8_barely_is_progress_without_solving(tmp_path):
    holds, fails, none, short = (tmp_path / n for n in "abcd")
    for seed in SEEDS:
        stationary(holds, 8.0, seed, 20 * M, learned_at=M, plateau=1500.0, every=M)  # progress, not solved
        stationary(fails, 8.0, seed, 20 * M, learned_at=M, every=M)                  # solved
        stationary(none, 8.0, seed, 20 * M, every=M)                                 # random play: no progress
        stationary(short, 8.0, seed, 4 * M, learned_at=M, plateau=1500.0)
    assert_verdicts("depth-8-barely", holds, fails, short)
    result = verdict(none, "depth-8-barely")
    assert result.verdict == DOES_NOT_HOLD and "solved" in result.measured


# --------------------------------------------------------------------------- 8.1.2

def test_incremental_reaches_24(tmp_path):
    holds, fails, short = tmp_path / "a", tmp_path / "b", tmp_path / "c"
    steps = [int(0.5 * M) * (i + 1) for i in range(24)]            # depth 24 at 12M
    for seed in SEEDS:
        incremental(holds, 500.0, 1.0, seed, 20 * M, steps)
        incremental(fails, 500.0, 1.0, seed, 20 * M, steps[:10])
        incremental(short, 500.0, 1.0, seed, 4 * M, steps[:6])
    result = assert_verdicts("incremental-reaches-24", holds, fails, short)
    assert "20M" in result.reason


def test_incremental_beats_stationary_24(tmp_path):
    holds, fails, short = tmp_path / "a", tmp_path / "b", tmp_path / "c"
    for seed in SEEDS:
        for sweep in (holds, fails):
            incremental(sweep, 500.0, 12.0, seed, 4 * M, [M, 2 * M], final_length=2600.0 + 50 * seed)
        incremental(short, 500.0, 12.0, seed, 4 * M, [M])            # never at depth 24
        stationary(holds, 24.0, seed, 4 * M, before=420.0 + 10 * seed)
        stationary(fails, 24.0, seed, 4 * M, learned_at=M, plateau=2000.0 + 50 * seed)
        stationary(short, 24.0, seed, 4 * M)
    assert_verdicts("incremental-beats-stationary-24", holds, fails, short)
    assert "[" in verdict(holds, "incremental-beats-stationary-24").measured   # the ratio's interval


def area_jobs(sweep, delta, by_eta, seeds=SEEDS, budget=4 * M, done=1.0):
    """Jobs whose training episodes have one length per eta (plus a little per seed), back to back;
    ``done``: the share of the budget logged (below 1: still running)."""
    for seed in seeds:
        for eta, length in by_eta.items():
            length += 10 * seed
            job(sweep, f"delta{delta:g}-eta{eta:g}-seed{seed}", budget=budget, delta=delta, eta=eta, seed=seed,
                lengths=[length] * int(done * budget // length + (done == 1.0)))


def test_eta1_fastest_at_delta500_by_a_permutation_test(tmp_path):
    holds, fails, few, running = (tmp_path / n for n in "abcd")
    # 1M-step jobs: the claim compares the curves over the steps every run has, whatever the budget
    area_jobs(holds, 500.0, {1.0: 2000, 4.0: 1000, 12.0: 500}, budget=M)
    area_jobs(fails, 500.0, {1.0: 500, 4.0: 2000, 12.0: 1000}, budget=M)
    area_jobs(few, 500.0, {1.0: 2000, 4.0: 1000, 12.0: 500}, seeds=range(2), budget=M)   # p >= 1/6 with two seeds a side
    area_jobs(running, 500.0, {1.0: 2000, 4.0: 1000, 12.0: 500}, done=0.5, budget=M)
    result = assert_verdicts("eta-1-fastest-at-delta-500", holds, fails, running)
    assert result.reason.startswith("steps")
    assert "permutation p" in verdict(holds, "eta-1-fastest-at-delta-500").measured
    result = verdict(few, "eta-1-fastest-at-delta-500")
    assert result.verdict == NOT_ENOUGH and result.reason.startswith("seeds")


def test_eta12_fails_means_no_play_above_random_at_the_new_depth(tmp_path):
    holds, fails, short = tmp_path / "a", tmp_path / "b", tmp_path / "c"
    for seed in SEEDS:
        # a second increment fired at 3M on lengths near 500, never a rally at depth 12 or 24: it did not adapt
        incremental(holds, 500.0, 12.0, seed, 20 * M, [M, 3 * M], between=510.0, final_length=520.0)
        incremental(fails, 500.0, 12.0, seed, 20 * M, [M], between=1200.0)      # rallies at depth 12
        incremental(short, 500.0, 12.0, seed, 4 * M, [M], between=510.0)
    assert_verdicts("eta-12-fails-at-delta-500", holds, fails, short)


def test_higher_delta_less_sensitive_on_the_curve_areas(tmp_path):
    """Decided at a 1M horizon: the claim's own is the thesis's 20M, under the same rule, and
    writing 20M-step synthetic logs of 500-step episodes would take most of a minute."""
    from slimebot.results.claims import CLAIMS, Facts, decide

    claim = next(c for c in CLAIMS if c.id == "higher-delta-less-sensitive")
    params = {**claim.params, "horizon": M}

    def decided(sweep):
        return decide(Facts(load_sweep(sweep, workers=1)), claim, params)

    holds, fails, same, short = (tmp_path / n for n in "abcd")
    for sweep, low, high in ((holds, {1.0: 2500, 12.0: 500}, {1.0: 2500, 12.0: 2400}),
                             (fails, {1.0: 2500, 12.0: 2400}, {1.0: 2500, 12.0: 500}),
                             (same, {1.0: 2500, 12.0: 1500}, {1.0: 2500, 12.0: 1500})):
        area_jobs(sweep, 500.0, low, budget=M)
        area_jobs(sweep, 2500.0, high, budget=M)
    area_jobs(short, 500.0, {1.0: 2500, 12.0: 500}, budget=M // 2)
    area_jobs(short, 2500.0, {1.0: 2500, 12.0: 2400}, budget=M // 2)
    got = [decided(sweep) for sweep in (holds, fails, same)]
    assert [r.verdict for r in got] == [HOLDS, DOES_NOT_HOLD, NOT_ENOUGH], [f"{r.verdict}: {r.reason}; {r.measured}" for r in got]
    assert "interval" in got[2].reason
    result = decided(short)   # before the horizon the curves may still meet
    assert result.verdict == NOT_ENOUGH and "1M" in result.reason


def to_24_by(step):
    """Increments of eta 1 every 0.1M steps, the 24th at ``step``."""
    return [step - (23 - i) * 100_000 for i in range(24)]


def test_spread_over_seeds_in_the_thesis_cell(tmp_path):
    holds, fails, few, other_cell = (tmp_path / n for n in "abcd")
    cases = ((to_24_by(3 * M), to_24_by(5 * M)), (to_24_by(4 * M), to_24_by(6 * M)), ([M, 2 * M], to_24_by(7 * M)))
    for seed, (wide, narrow) in enumerate(cases):
        incremental(holds, 500.0, 1.0, seed, 10 * M, wide)            # the last seed never gets there: >= 10M / 3M
        incremental(fails, 500.0, 1.0, seed, 10 * M, narrow)          # every seed at 24, within 1.4x
        incremental(other_cell, 800.0, 1.0, seed, 10 * M, wide)
        if seed < 2:
            incremental(few, 500.0, 1.0, seed, 10 * M, wide)
    assert verdict(holds, "spread-over-seeds-wide").verdict == HOLDS
    assert verdict(fails, "spread-over-seeds-wide").verdict == DOES_NOT_HOLD
    assert verdict(few, "spread-over-seeds-wide").reason.startswith("seeds")
    assert verdict(other_cell, "spread-over-seeds-wide").reason.startswith("seeds")   # not pooled over cells


def test_dip_past_the_players_diameter(tmp_path):
    holds, fails, short = tmp_path / "a", tmp_path / "b", tmp_path / "c"
    increments = [M, 2 * M, 3 * M, 4 * M]    # depths 1, 2, 3, then 4: past the diameter
    for seed in SEEDS:
        dip_job(holds / f"eta1-seed{seed}", seed, increments, lambda s: 500 if s > 4 * M else 1000)
        dip_job(fails / f"eta1-seed{seed}", seed, increments, lambda s: 1000)
        dip_job(short / f"eta1-seed{seed}", seed, increments[:2], lambda s: 1000, close_last=False)   # running
    assert_verdicts("dip-past-diameter", holds, fails, short)


def dip_job(job_dir, seed, increments, length_at, budget=6 * M, every=10_000, close_last=True):
    """An eta-1 job whose training episodes end every ``every`` steps with length ``length_at(step)``."""
    from slimebot.results.synthetic import SyntheticRun

    steps = np.arange(every, (budget if close_last else budget // 2) + 1, every)
    n = len(steps)
    run = SyntheticRun(episode_step=steps, episode_length=np.array([length_at(s) for s in steps]),
                       episode_depth=np.zeros(n), episode_reward=np.zeros((n, 1)), episode_contacts=np.zeros((n, 1)),
                       episode_region_steps=np.zeros((n, 1)), eval_step=np.zeros(0, dtype=np.int64),
                       eval_depth=np.zeros(0), eval_lengths=np.zeros((0, 4)),
                       increments=[(s, float(i), float(i + 1), 0.0) for i, s in enumerate(increments)])
    write_job(job_dir, job_config(seed=seed, total_steps=budget, eta=1.0, checkpoint_every=M), run, close_last=close_last)


# --------------------------------------------------------------------------- 8.2

def team(sweep, reward, seed, contacts, region, length=2800, budget=2 * M, evals=(), rewards=None):
    job(sweep, f"team2d-{reward}-seed{seed}", budget=budget, mode="2v2", stuck=True, reward=reward, seed=seed,
        lengths=[length] * (budget // length), contacts=contacts, region=region, evals=evals, rewards=rewards)


@pytest.mark.parametrize("claim, reward, good, bad", [
    ("common-contacts-diverge", "common", ([40, 15], [10, 800]), ([20, 14], [10, 800])),   # 1.43x: not "lazy"
    ("common-one-stops-visiting", "common", ([40, 15], [10, 800]), ([40, 15], [700, 800])),
    ("shaped-contacts-close", "shaped", ([20, 19], [10, 20]), ([40, 15], [10, 20])),
    ("shaped-region-visits-vanish", "shaped", ([20, 19], [10, 20]), ([20, 19], [300, 20])),
])
def test_team_2d_behaviour(tmp_path, claim, reward, good, bad):
    holds, fails, random_play, learning = (tmp_path / n for n in "abcd")
    for seed in SEEDS:
        team(holds, reward, seed, *good)
        team(fails, reward, seed, *bad)
        team(random_play, reward, seed, *good, length=450)
        team(learning, reward, seed, *bad, length=1500)   # rallies, not yet near-optimal: still learning
    assert verdict(holds, claim).verdict == HOLDS
    assert verdict(fails, claim).verdict == DOES_NOT_HOLD
    result = verdict(learning, claim)
    assert verdict(random_play, claim).verdict == NOT_ENOUGH and result.verdict == NOT_ENOUGH
    assert "6 undecided" in result.measured and "20M" in result.reason   # the 2D teams' horizon is 20M (8.2.1)


def test_team_2d_plays_near_optimally_within_20M(tmp_path):
    holds, fails, short = tmp_path / "a", tmp_path / "b", tmp_path / "c"
    for seed in SEEDS:
        team(holds, "common", seed, [20, 20], [0, 0], evals=[(M, 0.0, 2700.0)])
        team(fails, "common", seed, [20, 20], [0, 0], budget=20 * M, length=20 * M // 40, evals=[(M, 0.0, 900.0)])
        team(short, "common", seed, [20, 20], [0, 0], evals=[(M, 0.0, 900.0)])
    assert_verdicts("team-2d-common-optimal", holds, fails, short)
    assert verdict(holds, "team-2d-shaped-optimal").reason.startswith("seeds")   # no shaped jobs here


def team3d(sweep, reward, seed, budget, full_at=None, length_at_24=2000.0, contacts=(14, 14), rewards=(0, 0),
           region=(0, 0)):
    incs = [(full_at, 23.0, 24.0)] if full_at else []
    evals = [(s, 24.0 if full_at and s > full_at else 0.0, length_at_24 if full_at and s > full_at else 900.0)
             for s in range(M, budget + 1, M)]
    job(sweep, f"team3d-{reward}-seed{seed}", budget=budget, mode="2v2", reward=reward, delta=1200.0, eta=1.0,
        evals=evals, increments=incs, contacts=list(contacts), rewards=list(rewards), region=list(region))


def test_team_3d_is_decided_per_condition(tmp_path):
    a, b, c, d = (tmp_path / n for n in "abcd")
    for seed in SEEDS:
        team3d(a, "common", seed, 40 * M, full_at=10 * M)                     # reaches 24, stays at 2000: both hold
        team3d(a, "shaped", seed, 6 * M)                                      # shaped: too short to say
        team3d(b, "common", seed, 40 * M)                                     # never reaches 24
        team3d(c, "common", seed, 6 * M)                                      # too short to say
        team3d(d, "common", seed, 6 * M, full_at=3 * M, length_at_24=2900.0)  # reaches 24 and plays near-optimal
    assert verdict(a, "team-3d-common-reaches-24").verdict == HOLDS
    assert verdict(a, "team-3d-common-below-optimal").verdict == HOLDS
    assert verdict(a, "team-3d-shaped-reaches-24").verdict == NOT_ENOUGH     # not pooled with the common runs
    assert verdict(b, "team-3d-common-reaches-24").verdict == DOES_NOT_HOLD
    assert verdict(c, "team-3d-common-reaches-24").verdict == NOT_ENOUGH
    assert verdict(c, "team-3d-common-below-optimal").verdict == NOT_ENOUGH
    assert verdict(d, "team-3d-common-reaches-24").verdict == HOLDS
    assert verdict(d, "team-3d-common-below-optimal").verdict == DOES_NOT_HOLD


@pytest.mark.parametrize("claim, reward, good, bad", [
    ("team-3d-common-lazy-selfish", "common", dict(contacts=(30, 10)), dict(contacts=(14, 12))),
    ("team-3d-shaped-contacts-equal", "shaped", dict(contacts=(14, 13)), dict(contacts=(14, 3))),
    ("team-3d-shaped-visits-vanish", "shaped", dict(region=(10, 20)), dict(region=(300_000, 20))),   # of 0.8M
    ("team-3d-shaped-rewards-similar", "shaped", dict(rewards=(-0.2, 0.1)), dict(rewards=(0.0, -6.0))),
])
def test_team_3d_behaviour(tmp_path, claim, reward, good, bad):
    holds, fails, learning = (tmp_path / n for n in "abc")
    for seed in SEEDS:
        team3d(holds, reward, seed, 8 * M, full_at=4 * M, **good)
        team3d(fails, reward, seed, 8 * M, full_at=4 * M, **bad)
        team3d(learning, reward, seed, 8 * M, **bad)            # not at depth 24 yet: undecided
    assert_verdicts(claim, holds, fails, learning)


# --------------------------------------------------------------------------- the table

def test_every_claim_has_a_verdict_and_the_figures_command_writes_them(tmp_path):
    import subprocess
    import sys

    from slimebot.results import registry

    sweep = tmp_path / "runs" / "mixed"
    for seed in SEEDS:
        stationary(sweep, 0.0, seed, 4 * M, learned_at=M)
        stationary(sweep, 24.0, seed, 4 * M)
        incremental(sweep, 500.0, 12.0, seed, 4 * M, [M, 2 * M])
    results = check_claims(load_sweep(sweep, workers=1))
    assert [r.id for r in results] == [c.id for c in CLAIMS]
    by_id = {r.id: r for r in results}
    assert by_id["depth-0-learned"].verdict == HOLDS and by_id["depth-24-no-progress"].verdict == HOLDS
    assert by_id["incremental-beats-stationary-24"].verdict == HOLDS
    assert by_id["common-contacts-diverge"].verdict == NOT_ENOUGH   # no team-2d jobs at all
    table = claims_markdown(results)
    assert sum(line.startswith(("| 6.", "| 8.")) for line in table.splitlines()) == len(CLAIMS)

    # registered at launch with one threshold changed since: decided under the registered one, both shown
    registered = registry.registration(registry.REPRO_V2)          # this test's claims: the repro-v2 set
    depth0 = next(d for d in registered["claims"] if d["id"] == "depth-0-learned")
    depth0["params"]["by"] = 500_000                                 # nothing had learned by 0.5M
    (sweep / registry.REGISTRATION).write_text(json.dumps(registered))

    out = tmp_path / "fig"
    proc = subprocess.run([sys.executable, "-m", "slimebot.orchestrator.cli", "figures", "--results", str(sweep), "--out", str(out),
                           "--format", "png", "--workers", "1"], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    written = {c["id"]: c for c in json.loads((out / "claims.json").read_text())}
    assert written["depth-0-learned"]["verdict"] == DOES_NOT_HOLD and written["depth-0-learned"]["current"] == HOLDS
    assert "by 500000 -> 4000000" in written["depth-0-learned"]["changes"]
    assert [i for i, c in written.items() if c["changes"]] == ["depth-0-learned"]
    assert {i: c["verdict"] for i, c in written.items() if i != "depth-0-learned"} == \
        {r.id: r.verdict for r in results if r.id != "depth-0-learned"}
    report = (out / "report.md").read_text()
    assert "## The thesis's claims, checked against these logs" in report and "table-km" in report
    assert f"digest `{registered['digest']}`" in report and "## History" in report
    assert "`depth-0-learned`: changed since the launch" in report
    assert (out / "fig-km.png").is_file()


def test_a_sweep_registers_its_claims_at_launch_and_keeps_them(tmp_path):
    from slimebot.results import registry

    from slimebot.results.claims_v3 import CLAIMS_V3

    first = registry.register(tmp_path, {"a-job": 4_000_000}, "none")
    saved = json.loads(first.read_text())
    assert saved["digest"] == registry.current_digest() == registry.digest(saved["claims"], saved["sources"])
    assert saved["claim_set"] == registry.LATEST and saved["plan"] == {"a-job": 4_000_000} and saved["extension"] == "none"
    assert {d["id"] for d in saved["claims"]} == {c.id for c in CLAIMS_V3}
    saved["digest"] = "launched-earlier"
    first.write_text(json.dumps(saved))
    registry.register(tmp_path)                                        # a resume keeps the launch's
    assert registry.load(tmp_path)["digest"] == "launched-earlier"


# --------------------------------------------------------------------------- no forgetting (slimebot eval's logs)

def recall(job_dir, lengths_by_depth, step=4 * M):
    """What ``slimebot eval`` writes: one /eval/recall message per depth, in the next segment of recall/."""
    from slimebot.runlog.format import RECALL, RECALL_DIR, RunLog, closed_segments

    log = RunLog(job_dir / RECALL_DIR, job_dir.name, {"config": {}, "versions": {}},
                 next_segment=len(closed_segments(job_dir / RECALL_DIR)) + 1)
    for depth, length in lengths_by_depth.items():
        log.write(RECALL, {"step": step, "depth": depth, "n_episodes": 4, "mean_length": length, "std_length": 0.0,
                           "mean_score": 0.0, "lengths": [int(length)] * 4, "trained_depth": 24.0})
    log.close_segment()


def test_no_forgetting_from_the_final_policys_evaluations(tmp_path):
    holds, fails, missing = tmp_path / "a", tmp_path / "b", tmp_path / "c"
    earlier = (0.0, 4.0, 8.0, 12.0, 16.0, 20.0)
    for seed in SEEDS:
        for sweep in (holds, fails, missing):
            incremental(sweep, 500.0, 1.0, seed, 4 * M, [100_000 * (i + 1) for i in range(24)])
        name = f"delta500-eta1-seed{seed}"
        recall(holds / name, {**{d: 2900.0 for d in earlier}, 24.0: 2600.0})
        recall(fails / name, {**{d: 2900.0 for d in earlier}, 4.0: 600.0, 24.0: 2600.0})   # depth 4 forgotten
    result = assert_verdicts("no-forgetting", holds, fails, missing)
    assert "slimebot eval" in result.reason


def test_the_recall_figure_draws_each_final_policys_latest_evaluation_per_depth(tmp_path):
    from slimebot.results.figure_data import FigureData, Skipped
    from slimebot.results.figures import FigureOptions, Runs, recall_figure

    for seed in (0, 1):
        incremental(tmp_path, 500.0, 1.0, seed, 4 * M, [100_000 * (i + 1) for i in range(24)])
    assert isinstance(recall_figure(Runs(load_sweep(tmp_path, workers=1), ["delta500-eta1-seed0"], FigureOptions())),
                      Skipped)                                       # no `slimebot eval` yet: said, not drawn empty
    recall(tmp_path / "delta500-eta1-seed0", {0.0: 2900.0, 4.0: 1000.0, 24.0: 2600.0})
    recall(tmp_path / "delta500-eta1-seed0", {4.0: 2000.0})          # evaluated again: the latest run counts
    recall(tmp_path / "delta500-eta1-seed1", {0.0: 600.0, 8.0: 600.0, 24.0: 600.0}, step=2 * M)   # an older policy's
    recall(tmp_path / "delta500-eta1-seed1", {0.0: 2700.0, 4.0: 2400.0, 24.0: 2800.0})
    sweep = load_sweep(tmp_path, workers=1)
    figure = recall_figure(Runs(sweep, sorted(sweep.jobs["job_id"]), FigureOptions()))
    assert isinstance(figure, FigureData) and len(figure.panels) == 1
    (panel,) = figure.panels
    mean = panel.series[-1]
    assert not panel.x_steps and list(mean.x) == [0.0, 4.0, 24.0]
    np.testing.assert_allclose(mean.y, [2800.0, 2200.0, 2700.0])   # seeds' means, depth 4 from the newer run
    assert [s.label for s in panel.series[:2]] == ["each seed", ""]
    assert list(panel.series[1].x) == [0.0, 4.0, 24.0]               # seed 1: its newest policy only, no depth 8


def test_the_report_states_each_2v2_jobs_regions_and_shaping_constants(tmp_path):
    from slimebot.results.report import team_settings_markdown

    config = job_config(mode="2v2", reward="shaped", init_depth=0.0)
    config["env"].update(region_axis="auto", region_line="shared",
                         shaping={"own_region_bonus": 0.01, "teammate_region_penalty": 0.001})
    write_job(tmp_path / "team3d-shaped-seed0", config, scripted_run([100] * 5, agents=2))
    table = team_settings_markdown(load_sweep(tmp_path, workers=1))
    assert "| team-3d | shaped | auto | shared | 0.01 | 0.001 |" in table
