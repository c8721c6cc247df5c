"""Portable floats: a job that gives the same bits on any x86-64 CPU with AVX2.

A job is bit for bit reproducible on one machine (a checkpoint resumes to the same
parameters), but not across CPUs: torch picks its vectorised kernels (Sleef's ``tanh`` and
``exp``, its reductions) by the instruction set it finds, and MKL, which does torch's matrix
products, picks its code path by instruction set and vendor. Self-play PPO turns a
last-bit difference into another learning outcome within a few hundred thousand steps.
Two settings, read when torch loads, remove both choices (measured: the same parameters
after ``sweeps/jobs/smoke-1v1.toml`` on an AMD EPYC with AVX2 and an Intel Xeon with
AVX-512; see ``docs/replication.md``):

- ``ATEN_CPU_CAPABILITY=avx2``: torch's AVX2 kernels on every machine that has AVX2,
  whether or not it has AVX-512;
- ``MKL_CBWR=COMPATIBLE``: MKL's conditional numerical reproducibility in the one mode it
  documents as the same on every vendor's CPU (its own per-instruction-set modes, even
  ``AVX2``, differ between Intel and AMD).

They cost speed (MKL's compatible path is slower), so they are a job setting,
``portable_floats`` (default off), and a process setting: they must be in the environment
before torch is imported. :func:`portable_environment` gives a child process's
environment; ``slimebot train`` sets them before it imports torch; :func:`check_process`
refuses to start a portable job in a process that lacks them. numpy's own SIMD dispatch
needs no pin: the game uses only exactly rounded operations (``+``, ``*``, ``sqrt``,
comparisons), which every instruction set computes alike, and ``slimebot fingerprint``
checks that withholding the instruction sets above AVX2 changes nothing.

The number of torch threads is part of a job's identity too: torch's parallel kernels and
MKL split their sums by thread, so 1 and 2 threads give different bits (measured).

This module imports neither numpy nor torch, so that a launcher can use it before either
is loaded.
"""

from __future__ import annotations

import ctypes
import os
import platform
import sys
from pathlib import Path
from typing import Mapping

#: The environment that makes torch's and MKL's floating point the same on every x86-64 CPU with AVX2.
PORTABLE_ENVIRONMENT: dict[str, str] = {"ATEN_CPU_CAPABILITY": "avx2", "MKL_CBWR": "COMPATIBLE"}

#: ``mkl_cbwr_get``'s branch codes (MKL's ``mkl_cbwr.h``), for the record a job logs.
_MKL_BRANCHES = {0: "OFF", 1: "OFF", 2: "AUTO", 3: "COMPATIBLE", 4: "SSE2", 6: "SSSE3", 7: "SSE4_1", 8: "SSE4_2",
                 9: "AVX", 10: "AVX2", 12: "AVX512", 13: "AVX512_E1", 14: "AVX512_E2", 15: "AVX512_E3",
                 16: "AVX512_E4"}


def portable_environment(environ: Mapping[str, str] | None = None) -> dict[str, str]:
    """``environ`` (default: this process's) with the portable settings added, for a child process."""
    return {**(os.environ if environ is None else environ), **PORTABLE_ENVIRONMENT}


def pin_this_process() -> None:
    """Put the portable settings in this process's environment, before torch is imported.

    Raises ``RuntimeError`` if torch is already imported without them: torch and MKL read
    them once, when they load, so setting them later would change nothing."""
    if "torch" in sys.modules and not environment_is_portable():
        raise RuntimeError("portable floats must be set before torch is imported: start the process with "
                           + " ".join(f"{k}={v}" for k, v in PORTABLE_ENVIRONMENT.items()))
    os.environ.update(PORTABLE_ENVIRONMENT)


def environment_is_portable(environ: Mapping[str, str] | None = None) -> bool:
    environ = os.environ if environ is None else environ
    return all(environ.get(k, "").upper() == v.upper() for k, v in PORTABLE_ENVIRONMENT.items())


def cpu_supports_portable_floats() -> tuple[bool, str]:
    """Whether this CPU is in the class the portable settings make alike (x86-64 with AVX2),
    and if not, why."""
    machine = platform.machine().lower()
    if machine not in ("x86_64", "amd64"):
        return False, f"portable floats cover x86-64 CPUs with AVX2; this is {platform.machine()}"
    flags = cpu_flags()
    if flags is not None and "avx2" not in flags:
        return False, "portable floats cover x86-64 CPUs with AVX2; this CPU has no AVX2"
    return True, ""


def cpu_flags() -> set[str] | None:
    """The CPU's feature flags from ``/proc/cpuinfo`` (Linux), or None where it cannot be read."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("flags"):
                return set(line.split(":", 1)[1].split())
    except OSError:
        pass
    return None


def cpu_name() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def float_state() -> dict[str, str]:
    """What decides this process's floating point, as a job logs it in ``/job``: the CPU,
    torch's kernel set, MKL's reproducibility mode, and whether the portable settings hold.
    Imports torch."""
    import torch

    torch_kernels = torch.backends.cpu.get_cpu_capability()
    flags = cpu_flags() or set()
    return {
        "cpu": cpu_name(),
        "machine": platform.machine(),
        "instruction_sets": " ".join(sorted(f for f in flags if f.startswith(("avx", "amx", "fma", "sse")))),
        "torch_kernels": torch_kernels,
        "mkl_cbwr": _mkl_branch(torch) or os.environ.get("MKL_CBWR", "unset"),
        "torch_threads": str(torch.get_num_threads()),
        "portable": "yes" if process_is_portable() else "no",
    }


def process_is_portable() -> bool:
    """Whether torch and MKL in this process run the portable settings (imports torch)."""
    import torch

    if torch.backends.cpu.get_cpu_capability() != "AVX2":
        return False
    branch = _mkl_branch(torch)
    return branch == "COMPATIBLE" if branch is not None else environment_is_portable()


def check_process(portable_floats: bool, job: str) -> None:
    """Refuse to run a job that asks for portable floats in a process that lacks them, or
    on a CPU they do not cover (a ``ValueError`` naming the fix)."""
    if not portable_floats:
        return
    supported, why = cpu_supports_portable_floats()
    if not supported:
        raise ValueError(f"job {job} sets portable_floats = true, but {why}: set it to false here "
                         "(the job then reproduces bit for bit on this machine only)")
    if not process_is_portable():
        raise ValueError(f"job {job} sets portable_floats = true, but this process was started without "
                         + " ".join(f"{k}={v}" for k, v in PORTABLE_ENVIRONMENT.items())
                         + " (slimebot's commands set them; from Python, set them before importing torch)")


def _mkl_branch(torch_module) -> str | None:
    """MKL's reproducibility branch in effect, read from the MKL inside torch where its
    symbol is exported (None elsewhere)."""
    library = Path(torch_module.__file__).parent / "lib" / "libtorch_cpu.so"
    try:
        get = ctypes.CDLL(str(library)).mkl_serv_cbwr_get
    except (OSError, AttributeError):
        return None
    get.restype, get.argtypes = ctypes.c_int, [ctypes.c_int]
    MKL_CBWR_BRANCH = 1
    return _MKL_BRANCHES.get(get(MKL_CBWR_BRANCH), "unknown")
