"""The champion store: the frozen self-play opponents, one numbered generation each.

``champions/gen-0001/``, ``gen-0002/``, ... each hold one stable-baselines3 model per
learning agent, named after it (1v1: ``learner.zip``; 2v2: ``teammate-1.zip`` and
``teammate-2.zip``, the pair saved together), written by the learner's own ``save``
(:class:`slimebot.agents.learners.Learner`: a stable-baselines3 ``.zip``, loadable with ``PPO.load``). A generation is
written to a temporary folder and renamed into place, so it is complete or absent.

The job keeps the current champion's weights in memory and in its checkpoints; the store
is the permanent record (for replays and for picking opponents later).
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path
from typing import TYPE_CHECKING, Sequence

from slimebot.agents.checkpoint import fsync_dir

if TYPE_CHECKING:  # the store only calls a learner's save: reading champions needs no trainer
    from slimebot.agents.learners import Learner


def write_models(folder: Path, learners: Sequence[Learner]) -> Path:
    """Save each learner's model as ``folder/<name>.zip``, the folder complete or absent."""
    folder = Path(folder)
    folder.parent.mkdir(parents=True, exist_ok=True)
    tmp = folder.with_name(f".{folder.name}.tmp")
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir()
    for learner in learners:
        learner.save(tmp / f"{learner.name}.zip")
        with open(tmp / f"{learner.name}.zip", "rb+") as f:
            os.fsync(f.fileno())
    shutil.rmtree(folder, ignore_errors=True)
    os.replace(tmp, folder)
    fsync_dir(folder.parent)
    return folder


def generation_name(generation: int) -> str:
    return f"gen-{generation:04d}"


class ChampionStore:
    def __init__(self, directory: Path | str):
        self.directory = Path(directory)

    def path(self, generation: int) -> Path:
        return self.directory / generation_name(generation)

    def generations(self) -> list[int]:
        """The generations on disk, in order."""
        if not self.directory.is_dir():
            return []
        return sorted(int(p.name.split("-")[1]) for p in self.directory.glob("gen-[0-9]*") if p.is_dir())

    def save(self, generation: int, learners: Sequence[Learner]) -> Path:
        """Write generation ``generation``: one ``<name>.zip`` per learner."""
        return write_models(self.path(generation), learners)

    def discard_after(self, generation: int) -> None:
        """Remove generations newer than ``generation`` (written after the checkpoint resumed from)."""
        for g in self.generations():
            if g > generation:
                shutil.rmtree(self.path(g))
        for tmp in self.directory.glob(".gen-*.tmp"):
            shutil.rmtree(tmp, ignore_errors=True)
