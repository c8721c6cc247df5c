"""How much of a late evaluation is arithmetic that keeping the bits fixes.

A late evaluation (``slimebot bench train --trained``'s policy of
``tests/fixtures/trained-1v1-depth24/`` at depth 24 against itself: 100 games of about
2,950 steps) is timed, then, in the same process, the same number of steps of its
arithmetic alone: per step, each of the two policies' actor (three ``addmm``, two
``tanh_``, one ``_softmax``: the ATen kernels the forward pass calls, on its parameters and
shapes) and one ``core.step`` of 100 games. Each line is one such pair, seconds apart, so a
shared host's drift moves both; the last line is the median share.

The share bounds what any change that keeps every bit can still take out of an
evaluation: the kernels' work stays (torch's ``tanh`` is MKL's, and its bits are the
results'); only the rest (Python, dispatch, sampling, buttons) can go.

    python tools/eval_arithmetic_share.py [--pairs 5]
    ATEN_CPU_CAPABILITY=avx2 MKL_CBWR=COMPATIBLE python tools/eval_arithmetic_share.py   # pinned
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from slimebot.agents.bench import BenchJob, TRAINED_POLICY  # noqa: E402
from slimebot.envs.core import SlimeVolleyCore  # noqa: E402
from slimebot.envs.curriculum import DepthCurriculum  # noqa: E402


def actor_arithmetic(policy: torch.nn.Module, n: int):
    """A function running the actor's kernels once on n rows, into tensors made here."""
    layers = [m for m in policy.mlp_extractor.policy_net if isinstance(m, torch.nn.Linear)] + [policy.action_net]
    x = torch.zeros(n, layers[0].in_features)
    outs = [torch.empty(n, m.out_features) for m in layers]
    weights = [(m.bias.detach(), m.weight.detach().t()) for m in layers]
    probs = torch.empty_like(outs[-1])
    softmax = torch.ops.aten._softmax.out

    def run() -> None:
        h = x
        for k, ((bias, weight_t), out) in enumerate(zip(weights, outs)):
            h = torch.addmm(bias, h, weight_t, out=out)
            if k < len(layers) - 1:
                h.tanh_()
        softmax(h, 1, False, out=probs)
    return run


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--pairs", type=int, default=5, help="evaluation and arithmetic pairs (default 5)")
    args = parser.parse_args()
    torch.set_num_threads(1)
    with BenchJob("1v1", "fast", trained=TRAINED_POLICY) as bench_job:
        job = bench_job.job
        n = job.config.curriculum.eval_episodes
        actors = [actor_arithmetic(job.learners[0].policy, n), actor_arithmetic(job.opponent.policies[0], n)]
        core = SlimeVolleyCore(n, job.games.core.config, DepthCurriculum(init_depth=24.0, stuck=True), seed=0)
        buttons = np.zeros((n, core.n_players, 5), dtype=np.int8)
        shares = []
        for _ in range(args.pairs):
            c = time.process_time()
            result = job.evaluate()
            evaluation_s = time.process_time() - c
            steps = int(result.lengths.max())
            c = time.process_time()
            with torch.inference_mode():
                for _ in range(steps):
                    for actor in actors:
                        actor()
                    core.step(buttons)
            arithmetic_s = time.process_time() - c
            shares.append(arithmetic_s / evaluation_s)
            print(f"evaluation {evaluation_s:.3f} s ({steps:,} steps, mean length {result.mean_length:,.0f}); "
                  f"its arithmetic alone {arithmetic_s:.3f} s: {shares[-1]:.0%}", flush=True)
    print(f"median share: {statistics.median(shares):.0%}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
