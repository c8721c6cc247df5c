"""Live scalars of a running job for TensorBoard (the job key ``tensorboard = true``).

The job's MCAP log is the record; this is a view of it while the job runs, for
``tensorboard --logdir RESULTS`` (every job of every sweep under it)::

    <job>/tensorboard/<agent>/   each learner's SB3 logger: train/* (losses, KL, clip
                                 fraction, ...), rollout/ep_len_mean, time/*
    <job>/tensorboard/job/       episode/length_mean (each rollout's ended episodes),
                                 curriculum/depth, eval/mean_length, eval/mean_score,
                                 selfplay/champion_generation

The x axis is the environment step. A job resumed from a checkpoint purges the events
after that step (``SummaryWriter(purge_step=...)``), so a curve never doubles back. It
writes only: whether it is on changes none of the job's outcomes. TensorBoard is an
optional dependency: ``pip install 'slimebot[tensorboard]'``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from stable_baselines3.common.logger import KVWriter

from slimebot.runlog.errors import UserInputError

TENSORBOARD_DIR = "tensorboard"
JOB_RUN = "job"
FLUSH_S = 5  # how stale the files may be while a job runs (SummaryWriter's default: 120 s)


MISSING = ("tensorboard = true needs the tensorboard package: pip install 'slimebot[tensorboard]' "
           "(or pip install tensorboard)")


def available() -> bool:
    """Whether the tensorboard package is installed here (without importing it)."""
    import importlib.util

    return importlib.util.find_spec("tensorboard") is not None


def _summary_writer():
    try:
        from torch.utils.tensorboard import SummaryWriter
    except ImportError:
        # the job asks for what this machine lacks: the CLI prints one line
        raise UserInputError(MISSING) from None
    return SummaryWriter


class TensorBoardStream:
    """One SummaryWriter per learner and one for the job, under ``folder``."""

    def __init__(self, folder: Path, agents: list[str], start_step: int):
        writer = _summary_writer()
        purge = start_step or None  # a resume hides what the previous run wrote past its checkpoint
        self.writers = {name: writer(str(Path(folder) / name), purge_step=purge, flush_secs=FLUSH_S)
                        for name in [*agents, JOB_RUN]}

    def output_format(self, agent: str) -> KVWriter:
        """An SB3 logger output writing the agent's dumped values (add it to its logger)."""
        return _LoggerOutput(self.writers[agent])

    def scalars(self, values: dict[str, Any], step: int) -> None:
        """The job's own scalars (those that are numbers) at ``step``."""
        _write(self.writers[JOB_RUN], values, {}, step)

    def close(self) -> None:
        for writer in self.writers.values():
            writer.close()


class _LoggerOutput(KVWriter):
    def __init__(self, writer):
        self.writer = writer

    def write(self, key_values: dict[str, Any], key_excluded: dict[str, tuple[str, ...]], step: int = 0) -> None:
        _write(self.writer, key_values, key_excluded, step)

    def close(self) -> None:
        self.writer.flush()


def _write(writer, values: dict[str, Any], excluded: dict[str, tuple[str, ...]], step: int) -> None:
    for key, value in values.items():
        if "tensorboard" in (excluded.get(key) or ()):
            continue
        if isinstance(value, (int, float)) and not isinstance(value, bool) and value == value:
            writer.add_scalar(key, value, step)
