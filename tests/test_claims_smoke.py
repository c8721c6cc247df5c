"""The central findings, guarded: the claims-smoke sweep (real jobs, real PPO, a few minutes on
2 cores) must keep deciding them as the reproduction run did. Jobs are deterministic, so a
verdict that flips means the game, the trainer or the checks changed."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

from results.claims import HOLDS, check_claims
from results.loaders import load_sweep

REPO = Path(__file__).resolve().parents[1]
CENTRAL = {
    "depth-0-learned": HOLDS,                    # Fig. 8.4
    "depth-24-no-progress": HOLDS,               # Fig. 8.2, against the depth-0 seeds as control
    "incremental-beats-stationary-24": HOLDS,    # Fig. 8.7a against Fig. 8.2
}


def test_the_central_findings_keep_their_verdicts(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "orchestrator.cli", "sweep", "run", str(REPO / "sweeps" / "claims-smoke.toml"),
                           "--results", str(tmp_path), "--workers", "2"], capture_output=True, text=True, timeout=1200)
    assert proc.returncode == 0, proc.stderr[-3000:]
    results = {r.id: r for r in check_claims(load_sweep(tmp_path / "claims-smoke"))}
    got = {claim: results[claim].verdict for claim in CENTRAL}
    assert got == CENTRAL, "\n".join(f"{c}: {results[c].verdict} ({results[c].reason}); {results[c].measured}" for c in CENTRAL)
