"""The job function the orchestrator runs in practice: one ``slimebot.agents.job.run_job`` call.

A module of its own so that importing it loads the trainer (torch included): a worker
imports it before it claims its first job, so a stop signal never falls into the seconds
that loading takes, between the claim and the job's own signal handling.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Callable

from slimebot.agents.config import JobConfig
from slimebot.agents.job import JobInterrupted, run_job


def run_training_job(config: dict[str, Any], out_dir: Path, job_id: str, on_progress: Callable[[dict], None]) -> str:
    """Run or resume one training job; ``"done"``, or ``"interrupted"`` (checkpointed on SIGTERM/SIGINT)."""
    # Validated when the sweep was read; here only checked to be a complete resolved config.
    job_config = JobConfig.from_resolved(config, source=f"job {job_id} (from the sweep queue)")
    try:
        run_job(job_config, Path(out_dir), job_id=job_id, on_progress=on_progress)
    except JobInterrupted as stop:
        # The job checkpointed where it stopped: that is where it will resume.
        on_progress({"steps_done": stop.steps_done, "checkpoint_step": stop.steps_done})
        return "interrupted"
    return "done"
