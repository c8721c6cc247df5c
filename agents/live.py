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
from typing import TYPE_CHECKING, Any

from slimebot.runlog.errors import UserInputError

if TYPE_CHECKING:
    from slimebot.agents.learners import LogOutput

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

    def log_output(self, agent: str) -> LogOutput:
        """A function writing the agent's logged values (``Learner.add_log_output`` takes it)."""
        writer = self.writers[agent]

        def write(values: dict[str, Any], excluded: dict[str, Any], step: int) -> None:
            _write(writer, values, excluded, step)

        return write

    def scalars(self, values: dict[str, Any], step: int) -> None:
        """The job's own scalars (those that are numbers) at ``step``."""
        _write(self.writers[JOB_RUN], values, {}, step)

    def close(self) -> None:
        for writer in self.writers.values():
            writer.close()


def _write(writer, values: dict[str, Any], excluded: dict[str, tuple[str, ...]], step: int) -> None:
    for key, value in values.items():
        if "tensorboard" in (excluded.get(key) or ()):
            continue
        if isinstance(value, (int, float)) and not isinstance(value, bool) and value == value:
            writer.add_scalar(key, value, step)
