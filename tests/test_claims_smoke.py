"""The central findings decided from real training logs, the same on every machine.

``tests/fixtures/claims-smoke/`` holds the logs of ``sweeps/claims-smoke.toml`` (real jobs,
real PPO, 9.6M steps), run once and committed (``python tools/claims_smoke_fixture.py``
makes them again; the sweep sets ``portable_floats``, so any x86-64 machine with AVX2
makes the same ones). The claims are decided from those logs on every change: a verdict
that moves means the loaders or the checks changed, never the machine or a seed's luck.
After a deliberate change of a check, update the expected verdicts here and say so in
the reproduction report's history.
"""

from __future__ import annotations

from pathlib import Path

from slimebot.results.claims import HOLDS, NOT_ENOUGH, check_claims
from slimebot.results.loaders import load_sweep

FIXTURE = Path(__file__).resolve().parent / "fixtures" / "claims-smoke"

# What the fixture's logs decide, seed by seed (two seeds decide no share claim: a share needs
# its 95% interval clear of one half, so those verdicts stay "not enough data"): depth 0's
# seed 0 passes 2,500 at 0.803M and seed 8 does not within its 1M steps; depth 24 from
# scratch stays at random play for twice that; incremental training plays 2.7x longer at
# depth 24 than depth 24 from scratch at the same step.
CENTRAL = {
    "depth-0-learned": NOT_ENOUGH,               # Fig. 8.4
    "depth-24-no-progress": NOT_ENOUGH,          # Fig. 8.2, against the depth-0 seeds as control
    "incremental-beats-stationary-24": HOLDS,    # Fig. 8.7a against Fig. 8.2
}


def test_the_central_findings_keep_their_verdicts_on_the_committed_logs():
    sweep = load_sweep(FIXTURE)
    assert not sweep.problems and len(sweep.jobs) == 6
    results = {r.id: r for r in check_claims(sweep)}
    shown = "\n".join(f"{c}: {results[c].verdict} ({results[c].reason}); {results[c].measured}" for c in CENTRAL)
    assert {claim: results[claim].verdict for claim in CENTRAL} == CENTRAL, shown
    reached = {job.split("-")[2]: step for job, step in results["depth-0-learned"].values["reached_at"].items()}
    assert reached == {"seed0": 802_816, "seed8": None}, shown
    assert results["depth-24-no-progress"].values["control_step"] == 802_816, shown
    assert sorted(round(v) for v in results["depth-24-no-progress"].values["best_eval"].values()) == [404, 409], shown
    assert round(results["incremental-beats-stationary-24"].values["ratio"], 2) == 2.70, shown
