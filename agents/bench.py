"""``slimebot bench train [--json]``: training steps per second of each PPO preset, on one core.

For each preset, a real job (the trainer of :mod:`slimebot.agents.job`, logging included) plays at
depth 0 against a champion (a frozen copy of the learner, so the opponent costs its
forward pass as in a real run), with one torch thread:

- ``steps_per_s``: game steps per CPU second of rollouts plus PPO updates, after one
  warm-up rollout and evaluation (on a fresh checkout they compile the kernels). CPU
  seconds of this process (one torch thread, so one core) rather than wall seconds,
  because the machines this runs on are shared: with the core to itself the two agree;
  ``wall_steps_per_s`` is the wall-clock figure;
- ``steps_per_s_with_eval``: the same with the recipe's evaluation added at its
  frequency (every 100,000 steps, 100 episodes in 1v1, 30 in 2v2): one evaluation is
  timed, and its time is charged per 100,000 steps.

1v1 runs each preset, and 2v2 (two PPO teammates updated after every rollout) each too:
``--json`` prints ``{"1v1": {PRESET: FIGURES, ...}, "2v2": {...}}``, the figures by mode,
then preset (:func:`figures_by_mode` reads too the older shape, 1v1 presets at the top and
2v2 under ``"2v2"``, of a saved file or a ``--baseline-source`` tree). Evaluation cost
depends on how long episodes last; here the learners are untrained, so this is its cost at
the start of training. ``--trained`` adds the case late in training, under the key
``"trained"``: the ``fast`` preset in 1v1 at depth
24 from :data:`TRAINED_POLICY` (a policy trained incrementally to depth 24 whose episodes
last thousands of steps), against itself as the champion, so that the rollouts' episodes
and the evaluation are as long as a run's late ones. It alternates ``--rounds`` rounds with
the same preset at depth 0 in the same process (:func:`bench_late_training`) and reports
the median over the rounds of the late rate with evaluation as a share of depth 0's
(``share_of_depth0_with_eval``): a shared host's speed drifts by tens of percent within a
minute, and two measurements seconds apart drift together.

When both modes of a preset are measured, a last line projects the thesis's program
(``sweeps/thesis-*.toml``, 129 jobs, 2.98 billion steps) onto the development machine's 2
cores (:data:`slimebot.results.projection.DEVELOPMENT_CORES`) as if every job ran at that preset's
rates with evaluation (jobs packed longest first, :func:`slimebot.results.projection.project`;
the queue's and Dask's small overheads left out:
``slimebot bench sweep --project`` has them).

``--baseline-source DIR`` compares with another source tree (today's code, say: a
``git worktree add`` of an older commit): each (mode, preset) runs in a fresh process of
each tree in turn, ``--repeats`` times each, alternating (baseline, this tree, baseline,
...), so that both see the same machine; the line shows both figures of each run and the
ratio of their medians. The machine's load changes from one run to the next: read the
ratios, not the absolute rates. With ``--trained`` the late-training case is compared
too, last, with each run's share of depth 0 (an older tree's from its one round). Set
``ATEN_CPU_CAPABILITY`` or ``MKL_CBWR`` in the environment and both trees' runs inherit them.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from slimebot.agents.config import PRESETS, JobConfig
from slimebot.results.projection import DEVELOPMENT_CORES, project, shipped_program
from slimebot.runlog.errors import UserInputError
from slimebot.runlog.game import MODES

MIN_BENCH_STEPS = 16_384  # game steps timed per preset (whole rollouts, at least this many)
# A 1v1 `fast` policy trained to depth 24 (tests/fixtures/trained-1v1-depth24/README.md: how it was made).
TRAINED_POLICY = Path(__file__).resolve().parents[1] / "tests" / "fixtures" / "trained-1v1-depth24" / "learner.zip"
TRAINED = "trained"  # the key of --trained's figures, beside the modes'
LATE_ROUNDS = 5  # --trained: alternate rounds of the late and the start case (--rounds)
SOURCE_ROOT = Path(__file__).resolve().parents[1]  # this tree, as --baseline-source names the other


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--json", action="store_true", help="print the figures as one JSON object")
    parser.add_argument("--presets", nargs="+", default=list(PRESETS), choices=list(PRESETS), help="presets to measure")
    parser.add_argument("--modes", nargs="+", default=list(MODES), choices=MODES, help="modes to measure")
    parser.add_argument("--baseline-source", type=Path, metavar="DIR",
                        help="another source tree (e.g. a worktree of an older commit) to measure alternately with this one")
    parser.add_argument("--trained", action="store_true",
                        help="also measure the fast preset late in training: a trained policy at depth 24, long episodes")
    parser.add_argument("--repeats", type=int, default=2, metavar="N",
                        help="with --baseline-source: runs of each tree per (mode, preset) (default 2)")
    parser.add_argument("--rounds", type=int, default=LATE_ROUNDS, metavar="N",
                        help=f"with --trained: alternate rounds of late training and depth 0 (default {LATE_ROUNDS})")


class BenchJob:
    """One (mode, preset) job in a temporary folder, timed a round at a time (:meth:`measure`).

    A real job (:class:`slimebot.agents.job.TrainingJob`, its log included) whose champion is
    the learners themselves (a frozen copy: the opponent costs its forward pass as in a real
    run); with ``trained`` (a model zip), its policy plays at depth 24, the depth kept. One
    warm-up rollout and one warm-up evaluation before the first round: the first call of a
    compiled kernel in a process loads it from the cache, or compiles it on a fresh
    checkout, and an untimed call keeps that out of the figures. Use it as a context manager.
    """

    def __init__(self, mode: str, preset: str, trained: Path | None = None):
        from slimebot.agents.job import TrainingJob

        job_dict: dict[str, Any] = {"name": f"bench-{mode}-{preset}", "mode": mode, "total_steps": 10**9,
                                    "ppo": {"preset": preset}}
        if trained is not None:
            job_dict["curriculum"] = {"init_depth": 24.0, "stuck": True, "delta": 3000.0}
        self.config = JobConfig.from_dict(job_dict)
        self._folder = tempfile.TemporaryDirectory()
        self.job = TrainingJob(self.config, Path(self._folder.name), "bench")
        self.job.start()  # a fresh job in the temporary folder: its job.toml, its log
        if trained is not None:
            self.job.learners[0].load_policy(trained)
        self.job.opponent.policies = [learner.frozen_policy() for learner in self.job.learners]
        self.job.rollout_and_update()  # warm-up
        self.job.evaluate()

    def __enter__(self) -> "BenchJob":
        return self

    def __exit__(self, *exc: object) -> None:
        self.job.release_threads()
        self.job.log.abandon()
        self._folder.cleanup()

    def measure(self, min_steps: int = MIN_BENCH_STEPS) -> dict[str, Any]:
        """Whole rollouts (with their updates) of at least ``min_steps`` steps, then one
        evaluation; the figures of the module's docstring."""
        job, config = self.job, self.config
        rollouts = max(1, -(-min_steps // config.steps_per_rollout))
        start_steps, t0, c0 = job.counters.steps_done, time.perf_counter(), time.process_time()
        for _ in range(rollouts):
            job.rollout_and_update()
        train_wall, train_s = time.perf_counter() - t0, time.process_time() - c0
        steps = job.counters.steps_done - start_steps
        t1, c1 = time.perf_counter(), time.process_time()
        result = job.evaluate()
        eval_wall, eval_s = time.perf_counter() - t1, time.process_time() - c1
        per_eval = config.curriculum.eval_every
        return {
            "steps_per_s": steps / train_s,
            "steps_per_s_with_eval": per_eval / (per_eval * train_s / steps + eval_s),
            "eval_s": eval_s,
            "wall_steps_per_s": steps / train_wall,
            "wall_steps_per_s_with_eval": per_eval / (per_eval * train_wall / steps + eval_wall),
            "eval_episodes": config.curriculum.eval_episodes,
            "eval_mean_length": result.mean_length,
            "n_games": config.env.n_games,
            "steps_per_rollout": config.steps_per_rollout,
        }


def bench_preset(mode: str, preset: str, min_steps: int = MIN_BENCH_STEPS, trained: Path | None = None) -> dict[str, Any]:
    """One (mode, preset) measured once (:class:`BenchJob`)."""
    with BenchJob(mode, preset, trained) as bench_job:
        return bench_job.measure(min_steps)


def bench_late_training(rounds: int = LATE_ROUNDS, min_steps: int = MIN_BENCH_STEPS) -> dict[str, Any]:
    """The ``fast`` preset in 1v1 late in training (:data:`TRAINED_POLICY` at depth 24) and at
    the start (untrained, depth 0), measured in alternate rounds in one process.

    Returns the late case's figures (medians over the rounds) with ``"depth0"``, the start's,
    and ``"share_of_depth0_with_eval"``: the median over the rounds of each round's late rate
    with evaluation over the start's. A round's two measurements are seconds apart, so a
    machine that slows down or speeds up between rounds (a shared host) moves both.
    """
    with BenchJob("1v1", "fast") as start, BenchJob("1v1", "fast", trained=TRAINED_POLICY) as late:
        pairs = [(start.measure(min_steps), late.measure(min_steps)) for _ in range(rounds)]
    shares = [late_round["steps_per_s_with_eval"] / start_round["steps_per_s_with_eval"] for start_round, late_round in pairs]
    return {**_medians([late_round for _, late_round in pairs]), "depth0": _medians([start_round for start_round, _ in pairs]),
            "share_of_depth0_with_eval": statistics.median(shares), "shares": shares}


def _medians(rounds: list[dict[str, Any]]) -> dict[str, Any]:
    """Each figure's median over the rounds (the counts are the same in every round)."""
    return {key: statistics.median(r[key] for r in rounds) for key in rounds[0]}


def figures_by_mode(figures: dict[str, Any]) -> dict[str, dict[str, Any]]:
    """``slimebot bench train --json``'s figures as mode -> preset -> figures (``"trained"``
    left out). Figures of the older shape (1v1 presets at the top level, 2v2 ones under
    ``"2v2"``: a file saved before 0.3.0, or an older ``--baseline-source`` tree's output)
    are read into this one; the two agree where only 2v2 was measured."""
    if all(key in MODES or key == TRAINED for key in figures):
        return {mode: figures[mode] for mode in MODES if mode in figures}
    one_v_one = {preset: result for preset, result in figures.items() if preset not in ("2v2", TRAINED)}
    return {"1v1": one_v_one, **({"2v2": figures["2v2"]} if "2v2" in figures else {})}


def project_thesis_program(rates: dict[str, float], cores: int = DEVELOPMENT_CORES) -> dict[str, float]:
    """The thesis's program on ``cores`` cores with every job at ``rates`` (steps/s by mode)."""
    projected = project(shipped_program("thesis"), lambda job: rates[job.mode], [cores])
    return {"cores": cores, "steps": projected["steps"], "core_hours": projected["core_hours"],
            "wall_hours": projected["wall_hours"][cores]}


def _projection_lines(figures: dict[str, dict[str, Any]], key: str = "steps_per_s_with_eval") -> dict[str, dict[str, float]]:
    """Per preset measured in both modes (``figures`` by mode, then preset), :func:`project_thesis_program` at its rates."""
    both = [preset for preset in figures.get("1v1", {}) if preset in figures.get("2v2", {})]
    return {preset: project_thesis_program({mode: figures[mode][preset][key] for mode in ("1v1", "2v2")})
            for preset in both}


def _projection_text(preset: str, projection: dict[str, float]) -> str:
    return (f"thesis program ({projection['steps'] / 1e9:.2f} billion steps) at the {preset} preset's rates: "
            f"{projection['core_hours']:,.1f} core-hours, {projection['wall_hours']:,.1f} h on {projection['cores']} cores")


def run_in_source(source: Path, mode: str, preset: str, trained: bool = False) -> dict[str, Any]:
    """One (mode, preset) of ``slimebot bench train`` run by the source tree ``source``, in a
    fresh process; with ``trained``, its ``--trained`` figures instead (``mode`` and
    ``preset`` 1v1 ``fast``), with their share of depth 0's: a tree from before 0.6.0 measures
    one round, and the share is that round's, from the same run's 1v1 ``fast`` figures."""
    # a tree from before the packages moved under slimebot.* (0.3.0) has a top-level orchestrator
    pyproject = source / "pyproject.toml"
    moved = pyproject.is_file() and '"slimebot.orchestrator"' in pyproject.read_text()
    code = f"import sys; from {'slimebot.' if moved else ''}orchestrator.cli import main; sys.exit(main())"
    command = [sys.executable, "-c", code, "bench", "train", "--json", "--presets", preset, "--modes", mode]
    env = {**os.environ, "PYTHONPATH": str(source)}
    done = subprocess.run(command + (["--trained"] if trained else []), cwd=source, env=env, capture_output=True, text=True)
    if done.returncode:
        raise RuntimeError(f"bench train in {source} failed:\n{done.stderr}")
    figures = json.loads(done.stdout)
    if not trained:
        return figures_by_mode(figures)[mode][preset]
    late = figures[TRAINED]
    if "share_of_depth0_with_eval" not in late:
        start = figures_by_mode(figures)[mode][preset]
        late["share_of_depth0_with_eval"] = late["steps_per_s_with_eval"] / start["steps_per_s_with_eval"]
    return late


def compare(args: argparse.Namespace) -> int:
    """Each (mode, preset) in the baseline tree and in this one, alternately, ``--repeats`` times
    each; with ``--trained``, the late-training case (1v1 ``fast``) too, last."""
    baseline = args.baseline_source.resolve()
    if not (baseline / "agents" / "bench.py").is_file():
        raise UserInputError(f"--baseline-source {baseline} is not a slimebot source tree (no agents/bench.py)")
    keys = ("steps_per_s", "steps_per_s_with_eval")
    out: dict[str, Any] = {"baseline_source": str(baseline), "source": str(SOURCE_ROOT), "cases": {}}
    medians: dict[str, dict[str, Any]] = {"baseline": {}, "new": {}}

    def side_by_side(label: str, run, case_keys: tuple[str, ...]) -> dict[str, Any]:
        runs: dict[str, list[dict[str, Any]]] = {"baseline": [], "new": []}
        for _ in range(args.repeats):
            runs["baseline"].append(run(baseline))
            runs["new"].append(run(SOURCE_ROOT))
        case = {side: {key: [r[key] for r in side_runs] for key in case_keys} for side, side_runs in runs.items()}
        case["ratio"] = {key: statistics.median(case["new"][key]) / statistics.median(case["baseline"][key])
                         for key in case_keys}
        out["cases"][label] = case
        if not args.json:
            def runs_text(side: str, key: str) -> str:
                return " ".join(f"{x:,.0f}" for x in case[side][key])
            print(f"{label:<13} training: {runs_text('baseline', 'steps_per_s')} -> {runs_text('new', 'steps_per_s')} "
                  f"steps/s ({case['ratio']['steps_per_s']:.2f}x); with evaluation: "
                  f"{runs_text('baseline', 'steps_per_s_with_eval')} -> {runs_text('new', 'steps_per_s_with_eval')} "
                  f"({case['ratio']['steps_per_s_with_eval']:.2f}x)", flush=True)
        return case

    for mode in args.modes:
        for preset in args.presets:
            case = side_by_side(f"{mode} {preset}", lambda source: run_in_source(source, mode, preset), keys)
            for side in ("baseline", "new"):
                medians[side].setdefault(mode, {})[preset] = {key: statistics.median(case[side][key]) for key in keys}
    if args.trained:
        share = "share_of_depth0_with_eval"
        case = side_by_side("1v1 fast trained", lambda source: run_in_source(source, "1v1", "fast", trained=True),
                            (*keys, "eval_s", share))
        if not args.json:
            def both(key: str, form: str) -> str:
                return " -> ".join(" ".join(format(x, form) for x in case[side][key]) for side in ("baseline", "new"))
            print(f"  evaluation s per 100,000 steps: {both('eval_s', '.2f')}; "
                  f"late with evaluation as a share of depth 0: {both(share, '.0%')}", flush=True)
    out["projection"] = {side: _projection_lines(medians[side]) for side in medians}
    if args.json:
        print(json.dumps(out, indent=2))
    else:
        for side in ("baseline", "new"):
            for preset, projection in out["projection"][side].items():
                print(f"{side}: {_projection_text(preset, projection)}")
    return 0


def main(args: argparse.Namespace) -> int:
    import torch

    if args.baseline_source is not None:
        return compare(args)
    torch.set_num_threads(1)
    figures: dict[str, Any] = {}
    for mode in args.modes:
        for preset in args.presets:
            result = bench_preset(mode, preset)
            figures.setdefault(mode, {})[preset] = result
            if not args.json:
                print(f"{mode} {preset:<9} {result['n_games']:>3} games: {result['steps_per_s']:>9,.0f} steps/s training, "
                      f"{result['steps_per_s_with_eval']:>9,.0f} with evaluation "
                      f"({result['eval_episodes']} episodes in {result['eval_s']:.2f} s per {100_000:,} steps)", flush=True)
    if args.trained:
        result = figures[TRAINED] = bench_late_training(args.rounds)
        if not args.json:
            start = result["depth0"]
            print(f"1v1 fast, trained at depth 24 (medians of {args.rounds} rounds alternating with depth 0): "
                  f"{result['steps_per_s']:>9,.0f} steps/s training, {result['steps_per_s_with_eval']:>9,.0f} with "
                  f"evaluation (mean evaluation length {result['eval_mean_length']:,.0f}; {result['eval_s']:.2f} s per "
                  f"{100_000:,} steps); at depth 0 {start['steps_per_s']:,.0f} and {start['steps_per_s_with_eval']:,.0f} "
                  f"({start['eval_s']:.2f} s); late with evaluation {result['share_of_depth0_with_eval']:.0%} of depth 0 "
                  f"(rounds: {', '.join(f'{x:.0%}' for x in result['shares'])})", flush=True)
    if args.json:  # the figures alone: `slimebot bench sweep --project --train-figures` reads them
        print(json.dumps(figures, indent=2))
    else:
        for preset, projection in _projection_lines(figures).items():
            print(_projection_text(preset, projection))
    return 0
