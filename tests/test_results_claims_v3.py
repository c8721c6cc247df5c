"""The thesis-v3 claims: each revised or new test decides as the thesis's sentence says.

Synthetic sweeps (``slimebot.results.synthetic``: real log files, scripted numbers), built with
the helpers of ``test_results_claims``. Ten seeds where a claim reads "every seed" or needs the
thesis's cell; six where a share of more than half decides.
"""

from __future__ import annotations

from test_results_claims import SEEDS, incremental, job, recall, stationary, team, team3d

from slimebot.results.claims import DOES_NOT_HOLD, HOLDS, NOT_ENOUGH, check_claims
from slimebot.results.claims_v3 import CLAIMS_V3, DROPPED
from slimebot.results.loaders import load_sweep

M = 1_000_000
TEN = range(10)
CLAIM = {c.id: c for c in CLAIMS_V3}


def verdict(sweep, claim_id):
    (result,) = check_claims(load_sweep(sweep, workers=1), (CLAIM[claim_id],))
    return result


def verdicts(claim_id, *sweeps):
    got = [verdict(s, claim_id) for s in sweeps]
    return [r.verdict for r in got], [f"{r.verdict}: {r.reason}; {r.measured}" for r in got]


def test_the_set_replaces_drops_and_adds_claims():
    from slimebot.results.claims import CLAIMS

    old = {c.id: c for c in CLAIMS}
    assert set(DROPPED) <= set(old) and not set(DROPPED) & set(CLAIM)
    revised = {i for i in CLAIM if i in old and CLAIM[i] is not old[i]}
    assert revised == {"depth-24-no-progress", "spread-over-seeds-wide", "no-forgetting", "incremental-beats-stationary-24",
                       "team-3d-common-below-optimal", "team-3d-shaped-below-optimal", "common-one-stops-visiting"}
    assert set(CLAIM) - set(old) == {"delta-800-every-seed-24", "eta-4-adapts-late", "init-depth-6-works",
                                     "no-optimal-delta-eta", "higher-delta-more-efficient",
                                     "team-3d-common-reward-below-zero", "shaped-rewards-differ"}


def test_depth24_no_progress_is_read_at_20M(tmp_path):
    holds, fails, short = tmp_path / "a", tmp_path / "b", tmp_path / "c"
    for seed in SEEDS:
        stationary(holds, 24.0, seed, 20 * M, every=2 * M)
        stationary(fails, 24.0, seed, 20 * M, learned_at=5 * M, plateau=1200.0, every=M)   # learned at 5M: progress
        stationary(short, 24.0, seed, 6 * M)                                              # repro-v2's 6M: not enough
    got, shown = verdicts("depth-24-no-progress", holds, fails, short)
    assert got == [HOLDS, DOES_NOT_HOLD, NOT_ENOUGH], shown


def test_every_seed_at_delta_800_means_every_seed(tmp_path):
    holds, fails, short = tmp_path / "a", tmp_path / "b", tmp_path / "c"
    for seed in TEN:
        to_24 = [M // 2 * (i + 1) for i in range(24)]
        incremental(holds, 800.0, 1.0, seed, 20 * M, to_24)
        incremental(fails, 800.0, 1.0, seed, 20 * M, to_24 if seed else to_24[:10])     # seed 0: 10 increments in 20M
        incremental(short, 800.0, 1.0, seed, 4 * M, to_24[:6])                      # repro-v2's 4M: not the horizon
    got, shown = verdicts("delta-800-every-seed-24", holds, fails, short)
    assert got == [HOLDS, DOES_NOT_HOLD, NOT_ENOUGH], shown
    assert "9 of 10 seeds" in shown[1] and "95% CI" in shown[1]                   # the interval, as information


def test_the_spread_needs_a_seed_short_of_depth_24_at_20M(tmp_path):
    holds, fails, short = tmp_path / "a", tmp_path / "b", tmp_path / "c"
    to_24 = [M // 2 * (i + 1) for i in range(24)]
    for seed in TEN:
        incremental(holds, 500.0, 1.0, seed, 20 * M, to_24 if seed else to_24[:10])
        incremental(fails, 500.0, 1.0, seed, 20 * M, [s * (20 + seed) // 20 for s in to_24])  # slow and fast, all get there
        incremental(short, 500.0, 1.0, seed, 20 * M if seed else 4 * M, to_24 if seed else to_24[:6])
    got, shown = verdicts("spread-over-seeds-wide", holds, fails, short)
    assert got == [HOLDS, DOES_NOT_HOLD, NOT_ENOUGH], shown


def test_beating_stationary_is_read_at_the_same_step(tmp_path):
    holds, fails, short = tmp_path / "a", tmp_path / "b", tmp_path / "c"
    to_24 = [100_000 * (i + 1) for i in range(24)]
    for seed in SEEDS:
        incremental(holds, 500.0, 1.0, seed, 20 * M, to_24, final_length=2800.0)
        incremental(fails, 500.0, 1.0, seed, 20 * M, to_24, final_length=1200.0)   # 2.7x random play: not near-optimal
        incremental(short, 500.0, 1.0, seed, 20 * M, to_24, final_length=2800.0)
        for sweep in (holds, fails):
            stationary(sweep, 24.0, seed, 20 * M, every=2 * M)
        stationary(short, 24.0, seed, 6 * M)                                   # repro-v2's 6M: not the same step
    got, shown = verdicts("incremental-beats-stationary-24", holds, fails, short)
    assert got == [HOLDS, DOES_NOT_HOLD, NOT_ENOUGH], shown


def test_no_forgetting_is_optimal_play_at_every_depth_from_one_budget(tmp_path):
    holds, fails, early = tmp_path / "a", tmp_path / "b", tmp_path / "c"
    depths = (0.0, 4.0, 8.0, 12.0, 16.0, 20.0, 24.0)
    for seed in SEEDS:
        for sweep in (holds, fails, early):
            incremental(sweep, 500.0, 1.0, seed, 20 * M, [100_000 * (i + 1) for i in range(24)])
        name = f"delta500-eta1-seed{seed}"
        recall(holds / name, {d: 2700.0 for d in depths}, step=20 * M)
        recall(fails / name, {**{d: 2700.0 for d in depths}, 4.0: 2300.0}, step=20 * M)   # 85%: kept, but not optimal
        recall(early / name, {d: 2700.0 for d in depths}, step=4 * M)          # a policy from 4M: another budget
    got, shown = verdicts("no-forgetting", holds, fails, early)
    assert got == [HOLDS, DOES_NOT_HOLD, NOT_ENOUGH], shown


def test_eta4_adapts_late_but_adapts(tmp_path):
    holds, fails, short = tmp_path / "a", tmp_path / "b", tmp_path / "c"
    for seed in SEEDS:
        for sweep, late, every in ((holds, 8 * M, M), (fails, 100_000, 100_000), (short, 8 * M, M)):
            incremental(sweep, 500.0, 1.0, seed, 20 * M, [M // 4 + 100_000 * i for i in range(24)])   # at 24 by 2.6M
            budget = 20 * M if sweep != short else 9 * M                       # short: eta 4 not at 24 when it ended
            incremental(sweep, 500.0, 4.0, seed, budget, [late + every * i for i in range(6) if late + every * i < budget])
    got, shown = verdicts("eta-4-adapts-late", holds, fails, short)
    assert got == [HOLDS, DOES_NOT_HOLD, NOT_ENOUGH], shown


def test_below_optimal_in_3d_is_above_random_play(tmp_path):
    holds, stuck, learning = tmp_path / "a", tmp_path / "b", tmp_path / "c"
    for seed in SEEDS:
        team3d(holds, "common", seed, 40 * M, full_at=10 * M, length_at_24=1800.0)
        team3d(stuck, "common", seed, 40 * M, full_at=10 * M, length_at_24=450.0)     # at random play: not the finding
        team3d(learning, "common", seed, 20 * M, full_at=10 * M, length_at_24=450.0)
    got, shown = verdicts("team-3d-common-below-optimal", holds, stuck, learning)
    assert got == [HOLDS, DOES_NOT_HOLD, NOT_ENOUGH], shown


def test_one_stays_home_while_the_other_goes(tmp_path):
    holds, both_home = tmp_path / "a", tmp_path / "b"
    for seed in SEEDS:
        team(holds, "common", seed, [40, 15], [10, 800])
        team(both_home, "common", seed, [40, 15], [10, 20])                    # held before: both stay home
    got, shown = verdicts("common-one-stops-visiting", holds, both_home)
    assert got == [HOLDS, DOES_NOT_HOLD], shown


def test_the_3d_common_reward_below_zero_and_the_2d_shaped_rewards_apart(tmp_path):
    below, level, apart, alike = (tmp_path / n for n in "abcd")
    for seed in SEEDS:
        team3d(below, "common", seed, 8 * M, full_at=4 * M, rewards=(-1.0, -1.0))
        team3d(level, "common", seed, 8 * M, full_at=4 * M, rewards=(0.5, 0.5))
        team(apart, "shaped", seed, [20, 19], [10, 20], rewards=[1.5, -0.5])
        team(alike, "shaped", seed, [20, 19], [10, 20], rewards=[0.1, 0.0])
    assert verdicts("team-3d-common-reward-below-zero", below, level)[0] == [HOLDS, DOES_NOT_HOLD]
    assert verdicts("shaped-rewards-differ", apart, alike)[0] == [HOLDS, DOES_NOT_HOLD]


def test_an_initial_depth_of_6_works(tmp_path):
    holds, fails = tmp_path / "a", tmp_path / "b"
    for seed in SEEDS:
        for sweep, steps in ((holds, [M * (i + 1) for i in range(18)]), (fails, [M])):
            increments = [(s, 6.0 + i, 7.0 + i) for i, s in enumerate(steps)]
            job(sweep, f"init6-seed{seed}", budget=20 * M, seed=seed, init_depth=6.0, delta=1000.0, eta=1.0,
                increments=increments, evals=[(s, 6.0, 1500.0) for s in range(M, 20 * M + 1, 2 * M)])
    assert verdicts("init-depth-6-works", holds, fails)[0] == [HOLDS, DOES_NOT_HOLD]


def test_eq_6_4_no_optimal_cell_and_a_higher_delta_more_efficient(tmp_path):
    flat, best = tmp_path / "a", tmp_path / "b"
    for seed in TEN:
        for delta, eta in ((500.0, 1.0), (500.0, 4.0), (2500.0, 1.0), (2500.0, 4.0)):
            # flat: every cell gets there in 4-5.8M, seed by seed; best: delta 2500, eta 4 in 1M, the others late
            to = 4 * M + seed * 200_000
            fast = M + seed * 10_000 if (delta, eta) == (2500.0, 4.0) else 12 * M + seed * 200_000
            for sweep, at in ((flat, to), (best, fast)):
                n = int(24 / eta)
                incremental(sweep, delta, eta, seed, 20 * M, [at - (n - i) * 10_000 for i in range(n)])
    assert verdicts("no-optimal-delta-eta", flat, best)[0] == [HOLDS, DOES_NOT_HOLD]     # four cells, the test's fewest
    assert verdict(flat, "higher-delta-more-efficient").verdict == NOT_ENOUGH            # the same times: no order
    assert verdict(best, "higher-delta-more-efficient").verdict == HOLDS
