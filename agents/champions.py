"""The champion store: the frozen self-play opponents, one numbered generation each.

``champions/gen-0001/``, ``gen-0002/``, ... each hold one stable-baselines3 model per
learning agent, named after it (1v1: ``learner.zip``; 2v2: ``teammate-1.zip`` and
``teammate-2.zip``, the pair saved together), loadable with ``PPO.load``. A generation is
written to a temporary folder and renamed into place, so it is complete or absent.

The job keeps the current champion's weights in memory and in its checkpoints; the store
is the permanent record (for replays and for picking opponents later).
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path
from typing import Sequence

from stable_baselines3 import PPO

from slimebot.agents.checkpoint import fsync_dir


def write_models(folder: Path, models: Sequence[tuple[str, PPO]]) -> Path:
    """Save each (name, model) as ``folder/<name>.zip``, the folder complete or absent."""
    folder = Path(folder)
    folder.parent.mkdir(parents=True, exist_ok=True)
    tmp = folder.with_name(f".{folder.name}.tmp")
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir()
    for name, model in models:
        model.save(tmp / f"{name}.zip")
        with open(tmp / f"{name}.zip", "rb+") as f:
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

    def save(self, generation: int, models: Sequence[tuple[str, PPO]]) -> Path:
        """Write generation ``generation``: one ``<name>.zip`` per (name, model)."""
        return write_models(self.path(generation), models)

    def discard_after(self, generation: int) -> None:
        """Remove generations newer than ``generation`` (written after the checkpoint resumed from)."""
        for g in self.generations():
            if g > generation:
                shutil.rmtree(self.path(g))
        for tmp in self.directory.glob(".gen-*.tmp"):
            shutil.rmtree(tmp, ignore_errors=True)
