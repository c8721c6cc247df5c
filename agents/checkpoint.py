"""Checkpoint files: written atomically, verified by a checksum, with a fallback on load.

A checkpoint is one file ``checkpoints/ckpt-<step>.pt``: a header line naming the format,
the SHA-256 and the length of the payload, then the payload (``torch.save`` of a dict of
tensors, numpy arrays and numbers). It is written to a temporary file, fsynced, renamed
into place and the folder fsynced, so a crash leaves either the old set of checkpoints or
the new one, never a half-written file under the final name.

:func:`load_latest` returns the newest checkpoint that verifies. A file that fails the
check is reported (the error names it), renamed ``*.corrupt`` so that it is neither
retried nor overwritten, and the previous checkpoint is tried.
"""

from __future__ import annotations

import hashlib
import io
import os
import sys
from pathlib import Path
from typing import Any

import torch

from slimebot.runlog.errors import UserInputError
from slimebot.runlog.format import fsync_dir

MAGIC = b"SLIMEBOT-CHECKPOINT 1"
SUFFIX = ".pt"
KEEP = 3  # checkpoints kept on disk: the newest and two to fall back on


class CorruptCheckpointError(UserInputError):
    """A checkpoint file that fails its checksum or cannot be decoded; the message names it (the
    user can remove it, or the job folder)."""


def checkpoint_path(directory: Path, step: int) -> Path:
    return Path(directory) / f"ckpt-{step:012d}{SUFFIX}"


def list_checkpoints(directory: Path) -> list[Path]:
    """Checkpoint files, oldest first."""
    return sorted(Path(directory).glob(f"ckpt-*{SUFFIX}"))


def save_checkpoint(directory: Path, step: int, state: dict[str, Any], keep: int = KEEP) -> Path:
    """Write ``state`` as the checkpoint of ``step`` atomically; keep the newest ``keep``."""
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    buffer = io.BytesIO()
    torch.save(state, buffer)
    payload = buffer.getvalue()
    header = MAGIC + f" sha256={hashlib.sha256(payload).hexdigest()} length={len(payload)}\n".encode()
    path = checkpoint_path(directory, step)
    write_atomic(path, header + payload)
    for old in list_checkpoints(directory)[:-keep]:
        old.unlink(missing_ok=True)
    return path


def write_atomic(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path``: temporary file, fsync, rename, fsync of the folder."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp")
    with open(tmp, "wb") as f:
        f.write(data)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)
    fsync_dir(path.parent)


def load_checkpoint(path: Path) -> dict[str, Any]:
    """Read and verify one checkpoint; raises :class:`CorruptCheckpointError` naming the file."""
    path = Path(path)
    data = path.read_bytes()
    header, sep, payload = data.partition(b"\n")
    fields = dict(item.split(b"=", 1) for item in header.split(b" ")[2:] if b"=" in item)
    if not sep or not header.startswith(MAGIC) or b"sha256" not in fields or b"length" not in fields:
        raise CorruptCheckpointError(f"checkpoint {path} is corrupt: no valid header")
    if len(payload) != int(fields[b"length"]):
        raise CorruptCheckpointError(f"checkpoint {path} is corrupt: {len(payload)} bytes, header says {int(fields[b'length'])}")
    if hashlib.sha256(payload).hexdigest().encode() != fields[b"sha256"]:
        raise CorruptCheckpointError(f"checkpoint {path} is corrupt: checksum mismatch")
    try:
        return torch.load(io.BytesIO(payload), weights_only=False)
    except Exception as err:  # a verified payload that does not decode: a bug or a foreign file
        raise CorruptCheckpointError(f"checkpoint {path} cannot be decoded: {type(err).__name__}: {err}") from err


def load_latest(directory: Path, report=None) -> tuple[dict[str, Any], Path] | None:
    """The newest checkpoint that verifies, with its path; None if there is none at all.

    Each corrupt file is reported through ``report`` (default: a line on stderr), renamed
    ``<name>.corrupt`` and skipped. If checkpoints exist but none verifies, or only
    ``*.corrupt`` ones are left (the same command run again), a
    :class:`CorruptCheckpointError` says so and how to start over: starting over by
    itself would throw away finished work silently.
    """
    report = report or (lambda message: print(f"slimebot: {message}", file=sys.stderr))
    errors: list[CorruptCheckpointError] = []
    paths = list_checkpoints(directory)
    for number, path in enumerate(reversed(paths)):
        try:
            state = load_checkpoint(path)
        except CorruptCheckpointError as err:
            errors.append(err)
            earlier = number + 1 < len(paths)
            report(f"{err}; " + ("falling back to the previous checkpoint" if earlier else "no earlier checkpoint"))
            os.replace(path, path.with_name(path.name + ".corrupt"))
            continue
        return state, path
    corrupt = sorted(Path(directory).glob(f"ckpt-*{SUFFIX}.corrupt"))
    if errors or corrupt:
        why = errors[0] if errors else f"{corrupt[-1].name} failed its check before"
        raise CorruptCheckpointError(
            f"no checkpoint in {directory} verifies ({why}), so the job cannot resume; to start it over from "
            f"step 0, move its folder {Path(directory).parent} aside (or delete it) and run again")
    return None
