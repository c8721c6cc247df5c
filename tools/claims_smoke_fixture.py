"""Make ``tests/fixtures/claims-smoke/``: the logs of the claims-smoke sweep, run once.

    python tools/claims_smoke_fixture.py                # runs the sweep (about 16 minutes on 2 cores), then copies
    python tools/claims_smoke_fixture.py --from RUNS    # copies from RUNS/claims-smoke, a finished run

The sweep (``sweeps/claims-smoke.toml``) sets ``portable_floats``, so any x86-64 machine
with AVX2 makes the same logs; a new trainer makes other ones, and then
``tests/test_claims_smoke.py``'s expected verdicts may need updating with them. Only what
the figures and claims read is kept: each job's ``job.toml`` and ``log/`` segments.
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
SWEEP = REPO / "sweeps" / "claims-smoke.toml"
FIXTURE = REPO / "tests" / "fixtures" / "claims-smoke"


def copy_logs(sweep_dir: Path, fixture: Path) -> None:
    if fixture.exists():
        shutil.rmtree(fixture)
    for job_toml in sorted(sweep_dir.glob("*/job.toml")):
        job = fixture / job_toml.parent.name
        shutil.copytree(job_toml.parent / "log", job / "log")
        shutil.copyfile(job_toml, job / "job.toml")
        print(f"{job.relative_to(REPO)}")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--from", dest="source", type=Path, help="a results folder holding a finished claims-smoke run")
    args = parser.parse_args()
    if args.source is not None:
        copy_logs(args.source / "claims-smoke", FIXTURE)
        return 0
    with tempfile.TemporaryDirectory() as tmp:
        subprocess.run([sys.executable, "-m", "slimebot.orchestrator.cli", "sweep", "run", str(SWEEP), "--results", tmp,
                        "--workers", "2"], check=True)
        copy_logs(Path(tmp) / "claims-smoke", FIXTURE)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
