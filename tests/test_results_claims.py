"""The claims table: every finding of chapter 8 decided from synthetic logs where it holds,
where it does not, and where the logs are too short or too few to say."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from results.claims import CLAIMS, DOES_NOT_HOLD, HOLDS, NOT_ENOUGH, check_claims, claims_markdown
from results.loaders import load_sweep
from results.synthetic import job_config, scripted_run, write_job

M = 1_000_000


def job(sweep, name, *, budget, evals=(), increments=(), mode="1v1", seed=0, stuck=False, init_depth=0.0,
        delta=500.0, eta=1.0, reward="common", lengths=None, contacts=None, region=None):
    """One synthetic job folder. Evaluations are (step, depth, mean length); without
    ``lengths`` the training episodes are ten of budget/10 steps each, so the log's last
    step is the budget (the job ended)."""
    lengths = [budget // 10] * 10 if lengths is None else lengths
    agents = 2 if mode == "2v2" else 1
    n = len(lengths)
    config = job_config(mode=mode, seed=seed, total_steps=budget, delta=delta, eta=eta, init_depth=init_depth,
                        stuck=stuck, reward=reward, checkpoint_every=budget)
    run = scripted_run(lengths, agents=agents, evals=evals, increments=increments,
                       contacts=None if contacts is None else np.tile(contacts, (n, 1)),
                       region_steps=None if region is None else np.tile(region, (n, 1)))
    write_job(sweep / name, config, run)


def evals_every(budget, depth, length_at, every=M // 2):
    """Evaluations every ``every`` steps at ``depth``; ``length_at(step)`` is the mean length."""
    return [(s, depth, float(length_at(s))) for s in range(every, budget + 1, every)]


def stationary(sweep, depth, seed, budget, learned_at=None, plateau=2600.0, before=450.0):
    """A stationary job whose evaluation jumps from ``before`` to ``plateau`` at ``learned_at``."""
    job(sweep, f"depth{depth:g}-seed{seed}", budget=budget, stuck=True, init_depth=depth, seed=seed,
        evals=evals_every(budget, depth, lambda s: plateau if learned_at is not None and s >= learned_at else before))


def incremental(sweep, delta, eta, seed, budget, depths_at=(), final_length=2800.0):
    """An incremental job whose depth grows by eta at each step of ``depths_at``."""
    increments, depth = [], 0.0
    for step in depths_at:
        increments.append((step, depth, min(24.0, depth + eta)))
        depth = min(24.0, depth + eta)

    def depth_at(s):
        return sum(eta for t in depths_at if t < s)

    evals = [(s, min(24.0, depth_at(s)), final_length if min(24.0, depth_at(s)) >= 24 else 800.0)
             for s in range(M // 2, budget + 1, M // 2)]
    job(sweep, f"delta{delta:g}-eta{eta:g}-seed{seed}", budget=budget, delta=delta, eta=eta, seed=seed,
        evals=evals, increments=increments)


def verdict(sweep, claim_id):
    results = {r.id: r for r in check_claims(load_sweep(sweep, workers=1))}
    return results[claim_id]


def depth0_control(sweep, budget=4 * M):
    for seed in range(3):
        stationary(sweep, 0.0, seed, budget, learned_at=M)


# --------------------------------------------------------------------------- 8.1.1


def assert_verdicts(claim: str, holds: Path, fails: Path, short: Path):
    """The claim holds on ``holds``, does not on ``fails``, lacks data on ``short``; the last result."""
    assert verdict(holds, claim).verdict == HOLDS
    assert verdict(fails, claim).verdict == DOES_NOT_HOLD
    result = verdict(short, claim)
    assert result.verdict == NOT_ENOUGH
    return result


def test_depth0_learned(tmp_path):
    holds, fails, short = tmp_path / "a", tmp_path / "b", tmp_path / "c"
    for seed in range(3):
        stationary(holds, 0.0, seed, 4 * M, learned_at=M * (seed + 1))
        stationary(fails, 0.0, seed, 4 * M, learned_at=None if seed else M)   # 1 of 3
        stationary(short, 0.0, seed, M, learned_at=None if seed else M)       # the rest could still learn by 4M
    result = assert_verdicts("depth-0-learned", holds, fails, short)
    assert result.reason.startswith("steps") and "budget" in result.reason
    one = tmp_path / "d"
    stationary(one, 0.0, 0, 4 * M, learned_at=M)
    assert verdict(one, "depth-0-learned").reason.startswith("seeds")


def test_depth24_no_progress_needs_a_depth0_control(tmp_path):
    holds, fails, short, no_control = (tmp_path / n for n in "abcd")
    for sweep in (holds, fails, short):
        depth0_control(sweep)                        # learned by 1M: the test needs 2M at depth 24
    for seed in range(3):
        stationary(holds, 24.0, seed, 4 * M)
        stationary(fails, 24.0, seed, 4 * M, learned_at=2 * M, plateau=1500.0)
        stationary(short, 24.0, seed, M)
        stationary(no_control, 24.0, seed, 4 * M)
    assert_verdicts("depth-24-no-progress", holds, fails, short)
    result = verdict(no_control, "depth-24-no-progress")
    assert result.verdict == NOT_ENOUGH and "control" in result.reason


def test_wider_is_slower(tmp_path):
    holds, fails, short = tmp_path / "a", tmp_path / "b", tmp_path / "c"
    for seed in range(2):
        for depth, at in ((0.0, M), (4.0, 2 * M), (6.0, 3 * M)):
            stationary(holds, depth, seed, 4 * M, learned_at=at)
        for depth, at in ((0.0, 3 * M), (4.0, 2 * M), (6.0, M)):
            stationary(fails, depth, seed, 4 * M, learned_at=at)
        for depth, at in ((0.0, M), (4.0, None), (6.0, None)):      # 4 and 6 both beyond the last step
            stationary(short, depth, seed, 4 * M, learned_at=at)
    assert_verdicts("wider-is-slower", holds, fails, short)


def test_depth8_barely(tmp_path):
    holds, fails, short = tmp_path / "a", tmp_path / "b", tmp_path / "c"
    for sweep in (holds, fails, short):
        depth0_control(sweep)
    for seed in range(2):
        stationary(holds, 8.0, seed, 4 * M, learned_at=M, plateau=1500.0)   # progress, but not solved
        stationary(fails, 8.0, seed, 4 * M, learned_at=M)
        stationary(short, 8.0, seed, M, learned_at=M, plateau=1500.0)
    assert_verdicts("depth-8-barely", holds, fails, short)


# --------------------------------------------------------------------------- 8.1.2

def test_incremental_reaches_24(tmp_path):
    holds, fails, short = tmp_path / "a", tmp_path / "b", tmp_path / "c"
    steps = [int(0.5 * M) * (i + 1) for i in range(24)]            # depth 24 at 12M
    for seed in range(3):
        incremental(holds, 500.0, 1.0, seed, 20 * M, steps)
        incremental(fails, 500.0, 1.0, seed, 20 * M, steps[:10])
        incremental(short, 500.0, 1.0, seed, 4 * M, steps[:6])
    result = assert_verdicts("incremental-reaches-24", holds, fails, short)
    assert "20M" in result.reason


def test_incremental_beats_stationary_24(tmp_path):
    holds, fails, short = tmp_path / "a", tmp_path / "b", tmp_path / "c"
    for seed in range(2):
        for sweep in (holds, fails):
            incremental(sweep, 500.0, 12.0, seed, 4 * M, [M, 2 * M])
        incremental(short, 500.0, 12.0, seed, 4 * M, [M])            # never at depth 24
        stationary(holds, 24.0, seed, 4 * M)
        stationary(fails, 24.0, seed, 4 * M, learned_at=M, plateau=2000.0)
        stationary(short, 24.0, seed, 4 * M)
    assert_verdicts("incremental-beats-stationary-24", holds, fails, short)


def test_eta1_fastest_at_delta500(tmp_path):
    holds, fails, running = tmp_path / "a", tmp_path / "b", tmp_path / "c"
    budget = 4 * M
    for seed in range(2):
        for sweep, by_eta in ((holds, {1.0: 2000, 4.0: 1000, 12.0: 500}), (fails, {1.0: 500, 4.0: 2000, 12.0: 1000})):
            for eta, length in by_eta.items():   # training episodes of this length, back to back
                job(sweep, f"delta500-eta{eta:g}-seed{seed}", budget=budget, delta=500.0, eta=eta, seed=seed,
                    lengths=[length] * (budget // length))
        for eta in (1.0, 4.0, 12.0):                 # half their budget done: still running
            job(running, f"delta500-eta{eta:g}-seed{seed}", budget=budget, delta=500.0, eta=eta, seed=seed,
                lengths=[1000] * (budget // 2000))
    assert_verdicts("eta-1-fastest-at-delta-500", holds, fails, running)


def test_eta12_fails_after_its_first_increment(tmp_path):
    holds, fails, short = tmp_path / "a", tmp_path / "b", tmp_path / "c"
    for seed in range(3):
        incremental(holds, 500.0, 12.0, seed, 20 * M, [M])
        incremental(fails, 500.0, 12.0, seed, 20 * M, [M, 3 * M])
        incremental(short, 500.0, 12.0, seed, 4 * M, [M])
    assert_verdicts("eta-12-fails-at-delta-500", holds, fails, short)


def test_higher_delta_less_sensitive(tmp_path):
    holds, fails, same, short = (tmp_path / n for n in "abcd")
    for seed in range(3):
        # final depths: at delta 500, eta 1 -> 24 and eta 12 -> 12; at delta 2500 both reach 24
        for sweep, (low, high), budget in ((holds, (500.0, 2500.0), 20 * M), (fails, (2500.0, 500.0), 20 * M),
                                           (short, (500.0, 2500.0), 4 * M)):
            incremental(sweep, low, 1.0, seed, budget, [int(0.1 * M) * (i + 1) for i in range(24)])
            incremental(sweep, low, 12.0, seed, budget, [M])
            incremental(sweep, high, 1.0, seed, budget, [int(0.1 * M) * (i + 1) for i in range(24)])
            incremental(sweep, high, 12.0, seed, budget, [M, 2 * M])
        for delta in (500.0, 2500.0):     # the same outcome at both deltas: no difference to find
            incremental(same, delta, 1.0, seed, 20 * M, [])
            incremental(same, delta, 12.0, seed, 20 * M, [M])
    result = assert_verdicts("higher-delta-less-sensitive", holds, fails, same)
    assert "interval" in result.reason
    result = verdict(short, "higher-delta-less-sensitive")   # the final depths at 4M may still change
    assert result.verdict == NOT_ENOUGH and "20M" in result.reason


def test_spread_over_seeds(tmp_path):
    holds, fails, few = tmp_path / "a", tmp_path / "b", tmp_path / "c"
    for seed, (wide, narrow) in enumerate(((2 * M, 5 * M), (3 * M, 6 * M), (8 * M, 7 * M))):
        incremental(holds, 500.0, 12.0, seed, 10 * M, [wide // 2, wide])
        incremental(fails, 500.0, 12.0, seed, 10 * M, [narrow // 2, narrow])
        if seed < 2:
            incremental(few, 500.0, 12.0, seed, 10 * M, [wide // 2, wide])
    result = assert_verdicts("spread-over-seeds-wide", holds, fails, few)
    assert result.reason.startswith("seeds")


def test_dip_past_the_players_diameter(tmp_path):
    holds, fails, short = tmp_path / "a", tmp_path / "b", tmp_path / "c"
    increments = [M, 2 * M, 3 * M, 4 * M]    # depths 1, 2, 3, then 4: past the diameter
    for seed in range(2):
        dip_job(holds / f"eta1-seed{seed}", seed, increments, lambda s: 500 if s > 4 * M else 1000)
        dip_job(fails / f"eta1-seed{seed}", seed, increments, lambda s: 1000)
        dip_job(short / f"eta1-seed{seed}", seed, increments[:2], lambda s: 1000)   # never past depth 3
    assert_verdicts("dip-past-diameter", holds, fails, short)


def dip_job(job_dir, seed, increments, length_at, budget=6 * M, every=10_000):
    """An eta-1 job whose training episodes end every ``every`` steps with length ``length_at(step)``."""
    from results.synthetic import SyntheticRun

    steps = np.arange(every, budget + 1, every)
    n = len(steps)
    run = SyntheticRun(episode_step=steps, episode_length=np.array([length_at(s) for s in steps]),
                       episode_depth=np.zeros(n), episode_reward=np.zeros((n, 1)), episode_contacts=np.zeros((n, 1)),
                       episode_region_steps=np.zeros((n, 1)), eval_step=np.zeros(0, dtype=np.int64),
                       eval_depth=np.zeros(0), eval_lengths=np.zeros((0, 4)),
                       increments=[(s, float(i), float(i + 1), 0.0) for i, s in enumerate(increments)])
    write_job(job_dir, job_config(seed=seed, total_steps=budget, eta=1.0, checkpoint_every=budget), run)


# --------------------------------------------------------------------------- 8.2

def team(sweep, reward, seed, contacts, region, length=2800, budget=2 * M):
    job(sweep, f"team2d-{reward}-seed{seed}", budget=budget, mode="2v2", stuck=True, reward=reward, seed=seed,
        lengths=[length] * (budget // length), contacts=contacts, region=region)


@pytest.mark.parametrize("claim, reward, good, bad", [
    ("common-contacts-diverge", "common", ([40, 15], [10, 800]), ([20, 19], [10, 800])),
    ("common-one-stops-visiting", "common", ([40, 15], [10, 800]), ([40, 15], [700, 800])),
    ("shaped-contacts-close", "shaped", ([20, 19], [10, 20]), ([40, 15], [10, 20])),
    ("shaped-region-visits-vanish", "shaped", ([20, 19], [10, 20]), ([20, 19], [300, 20])),
])
def test_team_2d_behaviour(tmp_path, claim, reward, good, bad):
    holds, fails, random_play, learning = (tmp_path / n for n in "abcd")
    for seed in range(2):
        team(holds, reward, seed, *good)
        team(fails, reward, seed, *bad)
        team(random_play, reward, seed, *good, length=450)
        team(learning, reward, seed, *bad, length=1500)   # rallies, not yet near-optimal: still learning
    assert verdict(holds, claim).verdict == HOLDS
    assert verdict(fails, claim).verdict == DOES_NOT_HOLD
    assert verdict(random_play, claim).verdict == NOT_ENOUGH
    assert verdict(learning, claim).verdict == NOT_ENOUGH


def team3d(sweep, reward, budget, full_at=None, length_at_24=2000.0):
    incs = [(full_at, 23.0, 24.0)] if full_at else []
    evals = [(s, 24.0 if full_at and s > full_at else 0.0, length_at_24 if full_at and s > full_at else 900.0)
             for s in range(M, budget + 1, M)]
    job(sweep, f"team3d-{reward}", budget=budget, mode="2v2", reward=reward, delta=1200.0, eta=1.0,
        evals=evals, increments=incs)


def test_team_3d(tmp_path):
    a, b, c, d = (tmp_path / n for n in "abcd")
    for reward in ("common", "shaped"):
        team3d(a, reward, 40 * M, full_at=10 * M)                      # reaches 24, stays at 2000: both hold
        team3d(b, reward, 40 * M)                                      # never reaches 24
        team3d(c, reward, 6 * M)                                       # too short to say
        team3d(d, reward, 6 * M, full_at=3 * M, length_at_24=2900.0)   # reaches 24 and plays near-optimal
    assert verdict(a, "team-reaches-24").verdict == HOLDS and verdict(a, "team-below-optimal").verdict == HOLDS
    assert verdict(b, "team-reaches-24").verdict == DOES_NOT_HOLD
    assert verdict(c, "team-reaches-24").verdict == NOT_ENOUGH and verdict(c, "team-below-optimal").verdict == NOT_ENOUGH
    assert verdict(d, "team-reaches-24").verdict == HOLDS and verdict(d, "team-below-optimal").verdict == DOES_NOT_HOLD


# --------------------------------------------------------------------------- the table

def test_every_claim_has_a_verdict_and_the_figures_command_writes_them(tmp_path):
    import subprocess
    import sys

    sweep = tmp_path / "runs" / "mixed"
    depth0_control(sweep)
    for seed in range(3):
        stationary(sweep, 24.0, seed, 4 * M)
        incremental(sweep, 500.0, 12.0, seed, 4 * M, [M, 2 * M])
    results = check_claims(load_sweep(sweep, workers=1))
    assert [r.id for r in results] == [c.id for c in CLAIMS]
    by_id = {r.id: r for r in results}
    assert by_id["depth-0-learned"].verdict == HOLDS and by_id["depth-24-no-progress"].verdict == HOLDS
    assert by_id["incremental-beats-stationary-24"].verdict == HOLDS
    assert by_id["common-contacts-diverge"].verdict == NOT_ENOUGH   # no team-2d jobs at all
    table = claims_markdown(results)
    assert table.count("\n| 8.") == len(CLAIMS)

    out = tmp_path / "fig"
    proc = subprocess.run([sys.executable, "-m", "orchestrator.cli", "figures", "--results", str(sweep), "--out", str(out),
                           "--format", "png", "--workers", "1"], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    written = json.loads((out / "claims.json").read_text())
    assert {c["id"]: c["verdict"] for c in written} == {r.id: r.verdict for r in results}
    report = (out / "report.md").read_text()
    assert "## The thesis's claims, checked against these logs" in report and "table-km" in report
    assert (out / "fig-km.png").is_file()
