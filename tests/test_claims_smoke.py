"""The central findings, guarded: the claims-smoke sweep (real jobs, real PPO, a few minutes on
2 cores) must keep showing them, seed by seed, as the reproduction run did. Jobs are
deterministic, so an outcome that flips means the game, the trainer or the checks changed.

Two seeds decide no share claim (a share needs its 95% interval above one half: 6 of 6 seeds
at the least), so the test reads each seed's outcome, not the verdict."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

from results.claims import check_claims
from results.loaders import load_sweep

REPO = Path(__file__).resolve().parents[1]
CENTRAL = ("depth-0-learned", "depth-24-no-progress", "incremental-beats-stationary-24")


def test_the_central_findings_keep_their_verdicts(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "orchestrator.cli", "sweep", "run", str(REPO / "sweeps" / "claims-smoke.toml"),
                           "--results", str(tmp_path), "--workers", "2"], capture_output=True, text=True, timeout=1200)
    assert proc.returncode == 0, proc.stderr[-3000:]
    results = {r.id: r for r in check_claims(load_sweep(tmp_path / "claims-smoke"))}
    shown = "\n".join(f"{c}: {results[c].verdict} ({results[c].reason}); {results[c].measured}" for c in CENTRAL)
    assert all(v is not None for v in results["depth-0-learned"].values["reached_at"].values()), shown   # Fig. 8.4
    assert all(v < 1000 for v in results["depth-24-no-progress"].values["best_eval"].values()), shown     # Fig. 8.2
    assert results["incremental-beats-stationary-24"].values["ratio"] >= 2.0, shown                     # Fig. 8.7a
