"""One job in a process of its own: what a Dask task starts on its worker.

A Dask task runs in a thread of the Dask worker, where a job cannot get signals, would
share torch's threads with other tasks and could take the worker down with it. So the
task starts this module as a child process::

    python -m slimebot.orchestrator.job_process PROGRESS_FD  < spec.json

``spec.json``: ``{"config", "out_dir", "job_id", "job_function"}``. The child writes one
JSON line per progress report to the file descriptor ``PROGRESS_FD`` and, at the end,
``{"outcome": "done" | "interrupted"}``; an error is a traceback on stderr and exit
code 1. SIGTERM: the job checkpoints and stops (outcome ``interrupted``). If the Dask
worker dies, the kernel kills this child at once, so that the job, rerun elsewhere from
its checkpoint, never runs twice at the same time.
"""

from __future__ import annotations

import json
import os
import signal
import sys
from pathlib import Path

from slimebot.orchestrator.worker import ProgressReporter, StopFlag, limit_threads, resolve_job_function, terminate_with_parent


def main() -> int:
    limit_threads()
    terminate_with_parent(signal.SIGKILL)
    progress_pipe = os.fdopen(int(sys.argv[1]), "w", buffering=1)
    spec = json.load(sys.stdin)

    def send(message: dict) -> None:
        progress_pipe.write(json.dumps(message) + "\n")

    stop = StopFlag()  # a SIGTERM while the trainer loads: do not start the job
    function = resolve_job_function(spec["job_function"])
    if stop.set:
        outcome = "interrupted"
    else:
        reporter = ProgressReporter(lambda progress: send({"progress": progress}), stop)
        outcome = function(spec["config"], Path(spec["out_dir"]), spec["job_id"], reporter)
        reporter.flush()
    send({"outcome": outcome})
    progress_pipe.close()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
