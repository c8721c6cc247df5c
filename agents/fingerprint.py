"""``slimebot fingerprint [--json] [--withhold]``: the bits this machine gives for two small jobs.

Two real jobs with ``portable_floats = true`` (a 1v1 of the ``fast`` preset and a shaped
2v2 of the ``parallel`` preset, each long enough to cross champion generations and depth
increments, so that a last-bit difference anywhere in the game or the trainer shows), each
run by ``slimebot train`` in a process of its own. A job's fingerprint is 16 hex digits of
a SHA-256 over its final parameters (every tensor of every saved model, by name, dtype,
shape and bytes) and its logged episode and evaluation lengths. The same fingerprint on
two machines means the same job, bit for bit, there.

``--withhold`` runs the jobs as a CPU without the instruction sets above AVX2 would:
numpy's AVX-512 loops, MKL's, oneDNN's and OpenBLAS's AVX-512 kernels turned off (torch's
are already, by the portable settings). On a CPU with AVX-512 an unchanged fingerprint
shows that it does not matter whether the CPU offers them.

``tests/test_fingerprint.py`` compares both with :data:`EXPECTED`, the values the project
committed; where they differ, this machine gives other bits than the one that made them.
After a deliberate change to the game or the trainer, print the new values with
``slimebot fingerprint`` and commit them.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import subprocess
import sys
import tempfile
import zipfile
from io import BytesIO
from pathlib import Path
from typing import Any

import tomli_w

from slimebot.agents.portable_floats import cpu_flags, portable_environment
from slimebot.runlog.format import EPISODE, EVAL, FINAL_DIR, JOB, LOG_DIR, read_log_dir

#: The fingerprint jobs: small, but through increments, champions and both modes.
JOBS: dict[str, dict[str, Any]] = {
    "fingerprint-1v1": {
        "mode": "1v1", "seed": 3, "total_steps": 49_152, "checkpoint_every": 16_384, "portable_floats": True,
        "curriculum": {"eta": 4.0, "delta": 50.0, "eval_every": 16_384, "eval_episodes": 8},
        "selfplay": {"champion_threshold": -9.0},  # every evaluation makes a champion
        "ppo": {"preset": "fast"},
    },
    "fingerprint-2v2": {
        "mode": "2v2", "seed": 5, "total_steps": 16_384, "checkpoint_every": 8_192, "portable_floats": True,
        "env": {"reward": "shaped"},
        "curriculum": {"eta": 6.0, "delta": 50.0, "eval_every": 4_096, "eval_episodes": 4},
        "selfplay": {"champion_threshold": -9.0},
        "ppo": {"preset": "parallel"},
    },
}

#: The fingerprints the project committed (``slimebot fingerprint`` on an x86-64 CPU with AVX2;
#: the compiled learner's bits since 0.7.0).
EXPECTED: dict[str, str] = {
    "fingerprint-1v1": "cf723661b8ff6a9a",
    "fingerprint-2v2": "bd1421fd148117d8",
}


def withheld_environment() -> dict[str, str]:
    """Settings that hide the instruction sets above AVX2 from numpy, MKL, oneDNN and OpenBLAS."""
    try:
        from numpy._core import _multiarray_umath as numpy_simd  # type: ignore[attr-defined]
    except ImportError:  # numpy 1.x
        from numpy.core import _multiarray_umath as numpy_simd

    above_avx2 = [f for f in numpy_simd.__cpu_dispatch__
                  if numpy_simd.__cpu_features__.get(f) and (f.startswith(("AVX512", "AVX10")) or f == "X86_V4")]
    environment = {"MKL_ENABLE_INSTRUCTIONS": "AVX2", "ONEDNN_MAX_CPU_ISA": "AVX2", "OPENBLAS_CORETYPE": "Haswell"}
    if above_avx2:
        environment["NPY_DISABLE_CPU_FEATURES"] = " ".join(above_avx2)
    return environment


def above_avx2_offered() -> bool:
    """Whether this CPU has instruction sets above AVX2 that ``--withhold`` would hide."""
    return any(flag.startswith(("avx512", "avx10", "amx")) for flag in cpu_flags() or ())


def run_fingerprint_job(name: str, folder: Path, withhold: bool = False) -> dict[str, Any]:
    """Run one fingerprint job with ``slimebot train`` in a child process; its fingerprint and
    the floating-point state its log recorded."""
    job_file = folder / f"{name}.toml"
    job_file.write_text(tomli_w.dumps({"name": name, **JOBS[name]}))
    environment = portable_environment({**os.environ, **(withheld_environment() if withhold else {})})
    out = folder / name
    proc = subprocess.run([sys.executable, "-m", "slimebot.orchestrator.cli", "train", str(job_file), "--out", str(out), "--quiet"],
                          env=environment, capture_output=True, text=True)
    if proc.returncode != 0:
        raise RuntimeError(f"fingerprint job {name} failed (exit {proc.returncode}):\n{proc.stderr[-3000:]}")
    return {"fingerprint": job_digest(out), "floats": logged_floats(out)}


def job_digest(job_dir: Path) -> str:
    """16 hex digits over the job's final parameters and its logged episode and evaluation lengths."""
    import torch

    digest = hashlib.sha256()
    for model in sorted((job_dir / FINAL_DIR).glob("*.zip")):
        with zipfile.ZipFile(model) as archive:
            state = torch.load(BytesIO(archive.read("policy.pth")), map_location="cpu", weights_only=True)
        for key in sorted(state):
            tensor = state[key].contiguous()
            digest.update(f"{model.name}:{key}:{tensor.dtype}:{tuple(tensor.shape)}".encode())
            digest.update(tensor.numpy().tobytes())
    for record in read_log_dir(job_dir / LOG_DIR, [EPISODE, EVAL]):
        p = record.payload
        lengths = [p["length"]] if record.topic == EPISODE else p["lengths"]
        digest.update(json.dumps([record.topic, p["step"], lengths]).encode())
    return digest.hexdigest()[:16]


def logged_floats(job_dir: Path) -> dict[str, str]:
    """The ``/job`` record's floating-point state (its last segment's)."""
    floats: dict[str, str] = {}
    for record in read_log_dir(job_dir / LOG_DIR, [JOB]):
        floats = record.payload.get("wall", {}).get("floats", {})
    return floats


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--json", action="store_true", help="print the figures as one JSON object")
    parser.add_argument("--withhold", action="store_true",
                        help="run the jobs as on a CPU without the instruction sets above AVX2")


def main(args: argparse.Namespace) -> int:
    results: dict[str, Any] = {}
    with tempfile.TemporaryDirectory() as tmp:
        for name in JOBS:
            results[name] = run_fingerprint_job(name, Path(tmp), withhold=args.withhold)
            results[name]["expected"] = EXPECTED[name]
    if args.json:
        print(json.dumps(results, indent=2))
        return 0
    floats = next(iter(results.values()))["floats"]
    print(f"cpu: {floats.get('cpu')} ({floats.get('machine')}); torch kernels {floats.get('torch_kernels')}, "
          f"MKL {floats.get('mkl_cbwr')}, portable: {floats.get('portable')}"
          + (" (instruction sets above AVX2 withheld)" if args.withhold else ""))
    for name, result in results.items():
        same = "the committed value" if result["fingerprint"] == result["expected"] else f"committed: {result['expected'] or '-'}"
        print(f"{name}: {result['fingerprint']} ({same})")
    return 0
