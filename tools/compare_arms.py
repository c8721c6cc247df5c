"""Two arms of the stationary depth-0 cell, compared: ``python tools/compare_arms.py --a BUNDLE... --b BUNDLE...``.

Each arm is one program's bundles (or one sweep folder). Of each arm's stationary depth-0 jobs,
each seed's steps to its first evaluation of 2,500 (``--length``), censored at its last step:
the Kaplan-Meier median with its 95% interval, and a two-sided log-rank test of the two arms.
The rule, fixed before the data by the program that asks (thesis-v3-multibinary-depth0's
``program.toml``): the arms differ where p < 0.05 (``--alpha``), the one with the lower median
being the faster; otherwise these seeds cannot tell them apart, which is not evidence that
the arms are the same. The times and the test are the claims' own (``Facts.first_reaching``,
``kaplan_meier``, ``logrank_p``), so this reads the logs as the registered claims do.
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))   # this checkout's slimebot

from slimebot.results.bundle import open_results  # noqa: E402
from slimebot.results.claims import NEAR_OPTIMAL, Facts  # noqa: E402
from slimebot.results.experiments import STATIONARY  # noqa: E402
from slimebot.results.figures import millions  # noqa: E402
from slimebot.results.stats import logrank_p  # noqa: E402
from slimebot.results.survival import kaplan_meier  # noqa: E402

ALPHA = 0.05


@dataclass(frozen=True)
class Arm:
    """One arm's right-censored times: each seed's step (or last step) and whether it got there."""

    name: str
    seeds: list[int]
    steps: np.ndarray
    observed: np.ndarray


@dataclass(frozen=True)
class Comparison:
    p: float
    faster: str | None    # the arm with the lower median where p < alpha, else None

    def verdict(self, a: Arm, b: Arm) -> str:
        if self.faster is None:
            return f"{a.name} and {b.name} cannot be told apart (log-rank p = {self.p:.3g})"
        return f"the arms differ: {self.faster} is faster (log-rank p = {self.p:.3g})"


def arm_of(paths: list[Path], length: float) -> Arm:
    """The stationary depth-0 jobs of one program's bundles (or sweep folder), as censored times."""
    sweep, _, _ = open_results(paths, workers=1)
    facts = Facts(sweep)
    jobs = facts.jobs(STATIONARY, curriculum__init_depth=0.0)
    if not jobs:
        raise SystemExit(f"{', '.join(map(str, paths))}: no stationary depth-0 jobs")
    steps, observed = facts.times(jobs, lambda j: facts.first_reaching(j, length))
    seeds = [int(facts.flat[j]["seed"]) for j in jobs]
    return Arm(sweep.name, seeds, steps, observed)


def compare(a: Arm, b: Arm, alpha: float = ALPHA) -> Comparison:
    """The log-rank test of the two arms' times; the faster arm by Kaplan-Meier median where p < alpha."""
    p = logrank_p(a.steps, a.observed, b.steps, b.observed)
    if not p < alpha:
        return Comparison(p, None)
    median_a = kaplan_meier(a.steps, a.observed).median
    median_b = kaplan_meier(b.steps, b.observed).median
    return Comparison(p, a.name if median_a < median_b else b.name)


def describe(arm: Arm) -> str:
    # claims.km_text formats the same estimate but counts "(7/10 got there)" after it; this line
    # leads with the count and ends with every seed's time
    def step(v: float) -> str:
        return millions(v) if np.isfinite(v) else "not reached"
    est = kaplan_meier(arm.steps, arm.observed)
    per_seed = ", ".join(f"seed {s} {millions(t)}" + ("" if got else " (did not)")
                         for s, t, got in sorted(zip(arm.seeds, arm.steps, arm.observed)))
    return (f"{arm.name}: {int(arm.observed.sum())} of {len(arm.seeds)} seeds got there; Kaplan-Meier median "
            f"{step(est.median)} [{step(est.low)}, {step(est.high)}]; {per_seed}")


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    parser.add_argument("--a", nargs="+", type=Path, required=True, help="the first arm's bundles (or sweep folder)")
    parser.add_argument("--b", nargs="+", type=Path, required=True, help="the second arm's bundles (or sweep folder)")
    parser.add_argument("--length", type=float, default=NEAR_OPTIMAL, help="the evaluation mean length to reach")
    parser.add_argument("--alpha", type=float, default=ALPHA)
    args = parser.parse_args(argv)
    a, b = arm_of(args.a, args.length), arm_of(args.b, args.length)
    print(f"steps to the first evaluation of {args.length:g}, censored at a seed's last step")
    print(describe(a))
    print(describe(b))
    print(compare(a, b, args.alpha).verdict(a, b))
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
