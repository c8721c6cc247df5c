"""The compiled learner: a job's forward passes, sampling, rollouts, evaluations and PPO
updates as numba kernels, with numeric rules that give the same bits on every CPU.

The rules, for every kernel here (and the game's step, :mod:`slimebot.envs.jit`):

- no fast-math: each ``+ - * /`` is one IEEE-754 operation in the written order, with
  no reassociation and no FMA contraction, so no CPU's vector width or fused
  multiply-add can change a result;
- every sum runs in one fixed order, written as a loop; loops that vectorize do so
  across independent outputs (the columns of a layer), never across the terms of one sum;
- no BLAS, MKL or C-library transcendental: ``tanh``, ``exp``, ``log`` are
  :mod:`slimebot.agents.kernels.numerics`'s, built from ``+ - * /``;
- float32 storage and products as torch's, so results agree with torch's to float rounding.

The kernels are cached by numba (``cache=True``) and call compiled functions of other
files (:mod:`~slimebot.agents.kernels.numerics`, the game's step in ``envs/core.py``).
numba renews a cached function when its own file changes, not when a function it calls
in another file does, so a kernel could go on running an old ``tanh`` or an old game.
:func:`renew_stale_caches` closes that gap: it keeps a digest of every source file the
kernels compile from, and when the digest moves it touches the kernels' files, which
makes numba recompile each kernel on its next call (and rewrite its cache).
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

from slimebot.envs import core, jit

_HERE = Path(__file__).resolve().parent


def _sources() -> list[Path]:
    """Every file whose compiled functions the kernels call, in a fixed order."""
    return sorted(_HERE.glob("*.py")) + [Path(core.__file__), Path(jit.__file__)]


def renew_stale_caches() -> None:
    """Touch the kernels' source files when any file they compile from has changed since the
    last check (digest in ``__pycache__/sources.sha256``), so that numba recompiles them.

    Where the folder is not writable the check is skipped; numba then caches nothing beside
    these files either (it falls back to a user folder: delete it after editing the game)."""
    digest = hashlib.sha256()
    for path in _sources():
        if path.exists():
            digest.update(path.name.encode() + b"\0" + path.read_bytes())
    stamp_file = _HERE / "__pycache__" / "sources.sha256"
    try:
        if stamp_file.exists() and stamp_file.read_text() == digest.hexdigest():
            return
        for path in _HERE.glob("*.py"):
            os.utime(path)
        stamp_file.parent.mkdir(exist_ok=True)
        tmp = stamp_file.with_suffix(f".{os.getpid()}.tmp")
        tmp.write_text(digest.hexdigest())
        tmp.replace(stamp_file)
    except OSError:
        pass


renew_stale_caches()
