"""Live scalars of a running job for TensorBoard (the job key ``tensorboard = true``).

The job's MCAP log is the record; this is a view of it while the job runs, for
``tensorboard --logdir RESULTS`` (every job of every sweep under it)::

    <job>/tensorboard/<agent>/   each learner's SB3 logger: train/* (losses, KL, clip
                                 fraction, ...), rollout/ep_len_mean, time/* (time/fps:
                                 the steps per second since this run of the job started,
                                 as SB3's learn reports it)
    <job>/tensorboard/job/       episode/length_mean (each rollout's ended episodes),
                                 curriculum/depth, eval/mean_length, eval/mean_score,
                                 selfplay/champion_generation
    <job>/tensorboard/           a sweep's job: its values of the keys the sweep varies,
                                 for TensorBoard's HPARAMS tab (:func:`write_hparams`)

The x axis is the environment step. A job resumed from a checkpoint purges the events
after that step (``SummaryWriter(purge_step=...)``), so a curve never doubles back. It
writes only: whether it is on changes none of the job's outcomes. Every logged value that
is a number is written, numpy's scalars too (``train/approx_kl`` is an ``np.float32``),
except what SB3 keeps from TensorBoard itself (``train/n_updates``, ``exclude="tensorboard"``).
TensorBoard is an optional dependency: ``pip install 'slimebot[tensorboard]'``.
"""

from __future__ import annotations

import json
import numbers
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

from slimebot.runlog.config_keys import dotted_items
from slimebot.runlog.errors import UserInputError

if TYPE_CHECKING:
    from slimebot.agents.learners import LogOutput

TENSORBOARD_DIR = "tensorboard"
JOB_RUN = "job"
FLUSH_S = 5  # how stale the files may be while a job runs (SummaryWriter's default: 120 s)
HPARAMS_SUFFIX = ".hparams"  # the event file of a sweep job's hparams, replaced when the sweep changes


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
        self.start_step, self.started = start_step, time.monotonic()

    def log_output(self, agent: str) -> LogOutput:
        """A function writing the agent's logged values (``Learner.add_log_output`` takes it).

        The trainer collects its own rollouts, so SB3's ``learn`` never logs ``time/fps``
        nor ``time/time_elapsed``: they are measured here, as ``learn`` measures them (from
        the start of this run of the job, a resume counting from its checkpoint's step).
        """
        writer = self.writers[agent]

        def write(values: dict[str, Any], excluded: dict[str, Any], step: int) -> None:
            elapsed = time.monotonic() - self.started
            wall = {"time/time_elapsed": elapsed}
            if elapsed > 0:
                wall["time/fps"] = (step - self.start_step) / elapsed
            _write(writer, {**wall, **values}, excluded, step)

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
        number = scalar(value)
        if number is not None:
            writer.add_scalar(key, number, step)


def scalar(value: Any) -> float | None:
    """``value`` as a float if it is one number (Python's, numpy's or a 0-d array or tensor,
    not a bool), else ``None``; a NaN is left out (TensorBoard would draw a gap as 0)."""
    if hasattr(value, "ndim") and getattr(value, "ndim") == 0 and hasattr(value, "item"):
        value = value.item()  # a 0-d numpy array or torch tensor
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        return None
    number = float(value)
    return number if number == number else None


# ---- a sweep's hparams ------------------------------------------------------------------


def varied_keys(configs: list[dict[str, Any]]) -> list[str]:
    """The job keys (dotted) whose values differ across a sweep's jobs (their resolved
    configs), the job's ``name`` left out: what its grid (and its explicit jobs) vary."""
    flat = [dotted_items(config) for config in configs]
    keys = sorted(set().union(*flat) - {"name"}) if flat else []
    return [key for key in keys if len({json.dumps(f.get(key), sort_keys=True) for f in flat}) > 1]


def write_hparams(folder: Path, hparams: dict[str, Any]) -> None:
    """Write one job's hparams (its values of the sweep's :func:`varied_keys`) into its
    ``tensorboard/`` folder, replacing what an earlier launch wrote there.

    TensorBoard's HPARAMS tab then lists the sweep's jobs with these keys as columns and
    the job's own scalars (``job/eval/mean_length``, ``learner/train/approx_kl``, ...) as
    metrics, to group, sort and filter them by what the grid varies.
    """
    from torch.utils.tensorboard.summary import hparams as hparams_summaries

    writer_class = _summary_writer()
    folder = Path(folder)
    for old in folder.glob(f"events.out.tfevents.*{HPARAMS_SUFFIX}"):
        old.unlink()
    # TensorBoard's hparams take numbers, strings and bools: a list (a net_arch) as its text
    values = {k: v if isinstance(v, (bool, int, float, str)) else json.dumps(v) for k, v in hparams.items()}
    _, session_start, _ = hparams_summaries(values, {})
    writer = writer_class(str(folder), filename_suffix=HPARAMS_SUFFIX)
    writer.file_writer.add_summary(session_start)
    writer.close()
