"""``slimebot bench figures [--json]``: time and peak memory to regenerate every figure and
table of a full synthetic ``thesis-incremental`` sweep (4 deltas x 3 etas x 10 seeds = 120
jobs of 20M steps: every training episode, evaluation, increment and champion).

The synthetic logs are written once through :class:`slimebot.runlog.format.RunLog` (about
2.5 million episode messages; a few minutes on two cores) and cached in the temporary
folder; later runs reuse them. The measured command is ``slimebot figures`` in a child
process; its peak memory is the largest sum of the resident memory of it and its worker
processes, sampled every 20 ms; its CPU time (all its processes) is printed too, since
the wall time depends on what else the machine runs (the load average is printed).
It runs twice: cold (every segment decoded; the targets, under 60 s and under 2 GB,
apply to this run) and warm (the same output folder, so decoded segments come from its
cache, as when a researcher regenerates the figures of a running sweep).
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from multiprocessing import get_context
from pathlib import Path
from typing import Any

import numpy as np
import psutil

from slimebot.results.figures import THESIS_DELTAS, THESIS_ETAS
from slimebot.results.synthetic import job_config, job_id_of, simulate_incremental_run, write_job
from slimebot.runlog.errors import UserInputError
from slimebot.runlog.game import HORIZON_1V1

TARGET_SECONDS = 60.0
TARGET_PEAK_MB = 2048.0
GENERATOR_VERSION = "2"    # bump when the synthetic runs change, to refresh the cache
SAMPLE_S = 0.02


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument("--seeds", type=int, default=10, help="seeds per (delta, eta) (default: 10, the thesis's)")
    parser.add_argument("--steps", type=int, default=HORIZON_1V1, help="steps per job (default: 20M)")
    parser.add_argument("--cache", type=Path, default=Path(tempfile.gettempdir()) / "slimebot-bench-figures",
                        help="where the synthetic sweep is kept between runs")
    parser.add_argument("--workers", type=int, default=None, help="passed to slimebot figures (default: the number of cores)")


def _write_one(job_dir: str, config: dict) -> int:
    run = simulate_incremental_run(config, np.random.default_rng([int(config["seed"]), int(config["curriculum"]["delta"]),
                                                                 int(config["curriculum"]["eta"])]))
    write_job(Path(job_dir), config, run)
    return len(run.episode_step) + len(run.eval_step) + len(run.increments) + len(run.champions)


def synthetic_sweep(cache: Path, seeds: int, steps: int, log=print) -> tuple[Path, int]:
    """The cached synthetic sweep folder, written if missing; and its number of messages."""
    root = cache / f"v{GENERATOR_VERSION}-seeds{seeds}-steps{steps}"
    sweep = root / "thesis-incremental"
    marker = root / "complete.json"
    if marker.is_file():
        return sweep, json.loads(marker.read_text())["messages"]
    shutil.rmtree(root, ignore_errors=True)
    configs = [job_config(delta=d, eta=e, seed=s, total_steps=steps, name="thesis-incremental")
               for d in THESIS_DELTAS for e in THESIS_ETAS for s in range(seeds)]
    log(f"writing the synthetic sweep ({len(configs)} jobs x {steps:,} steps) to {sweep} (once; cached)")
    t0 = time.perf_counter()
    dirs = [str(sweep / job_id_of(c)) for c in configs]
    with ProcessPoolExecutor(max(1, min(os.cpu_count() or 1, 4)), mp_context=get_context("spawn")) as pool:
        messages = sum(pool.map(_write_one, dirs, configs))
    marker.write_text(json.dumps({"messages": messages, "jobs": len(configs), "seconds": time.perf_counter() - t0}))
    log(f"  {messages:,} messages in {time.perf_counter() - t0:.0f} s")
    return sweep, messages


def _measure(command: list[str]) -> tuple[float, float, float, str]:
    """Run ``command``; its wall time, CPU time (its process tree, user + system), peak
    memory of its process tree (MB) and its output."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    proc = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    parent = psutil.Process(proc.pid)
    peak = 0
    output: list[str] = []
    import threading

    reader = threading.Thread(target=lambda: output.extend(proc.stdout or ()), daemon=True)
    reader.start()
    while proc.poll() is None:
        try:
            tree = [parent, *parent.children(recursive=True)]
            peak = max(peak, sum(p.memory_info().rss for p in tree if p.is_running()))
        except psutil.Error:
            pass
        time.sleep(SAMPLE_S)
    seconds = time.perf_counter() - t0
    reader.join()
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    if proc.returncode != 0:
        raise RuntimeError(f"slimebot figures failed (exit {proc.returncode}):\n{''.join(output)[-2000:]}")
    return seconds, cpu, peak / 2**20, "".join(output)


def main(args: argparse.Namespace) -> int:
    if args.seeds < 1 or args.steps < 100_000:
        raise UserInputError("--seeds must be at least 1 and --steps at least 100000")
    log = (lambda *a: print(*a, file=sys.stderr)) if args.json else print
    sweep, messages = synthetic_sweep(args.cache, args.seeds, args.steps, log)
    out = Path(tempfile.mkdtemp(prefix="slimebot-bench-figures-out-"))
    runs: dict[str, dict[str, Any]] = {}
    try:
        command = [sys.executable, "-m", "slimebot.orchestrator.cli", "figures", "--results", str(sweep.parent),
                   "--sweep", sweep.name, "--out", str(out)]
        if args.workers:
            command += ["--workers", str(args.workers)]
        # cold: nothing decoded yet (the target); warm: again, with the decoded-segment cache
        for run in ("cold", "warm"):
            load_before = os.getloadavg()[0]
            seconds, cpu, peak_mb, _ = _measure(command)
            runs[run] = {"seconds": round(seconds, 2), "cpu_seconds": round(cpu, 2), "peak_rss_mb": round(peak_mb, 1),
                         "load_average": [round(load_before, 2), round(os.getloadavg()[0], 2)]}
        figures = len(list(out.glob("*.png")))
        pdfs = len(list(out.glob("*.pdf")))
    finally:
        shutil.rmtree(out, ignore_errors=True)
    jobs = len(THESIS_DELTAS) * len(THESIS_ETAS) * args.seeds
    cold = runs["cold"]
    result = {
        "jobs": jobs, "steps_per_job": args.steps, "messages": messages, **cold, "warm": runs["warm"],
        "png": figures, "pdf": pdfs, "cores": os.cpu_count(),
        "target_seconds": TARGET_SECONDS, "target_peak_mb": TARGET_PEAK_MB,
        "meets_targets": cold["seconds"] < TARGET_SECONDS and cold["peak_rss_mb"] < TARGET_PEAK_MB,
    }
    if args.json:
        print(json.dumps(result))
        return 0
    print(f"regenerated {figures} figures (PNG and {pdfs} PDF) and the eq. 6.4 table from {jobs} jobs x "
          f"{args.steps / 1e6:g}M steps ({messages:,} messages) on {os.cpu_count()} cores")
    for run, label in (("cold", "every segment decoded"), ("warm", "decoded segments cached")):
        r = runs[run]
        print(f"  {run} ({label}): {r['seconds']:6.1f} s wall, {r['cpu_seconds']:6.1f} s CPU (all processes), "
              f"peak {r['peak_rss_mb']:5.0f} MB; load average {r['load_average'][0]:.1f} -> {r['load_average'][1]:.1f}")
    print(f"  targets (cold): < {TARGET_SECONDS:g} s and < {TARGET_PEAK_MB:g} MB: "
          + ("met" if result["meets_targets"] else "MISSED"))
    return 0
