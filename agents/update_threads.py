"""How many threads a job may update its learners in: ``SLIMEBOT_UPDATE_THREADS`` (1 if unset).

A 2v2 job updates its two teammates' PPOs after each rollout; with 2 threads it runs the two
updates at once (the compiled update releases the GIL). The bits are the same with one
thread or more (:meth:`slimebot.agents.learners.Learner.draw_update`), so the setting is not
part of a job's config or identity: it is the machine's, like the number of workers.

It shortens one team job, not a machine's work: with as many jobs as cores, one thread a job
gets more done in all. Use it where one job's wall time matters: a job that must end within
a time limit, or the longest job of a program on a cluster with cores to spare (the wall
time of the whole). Give each job that many cores (on two cores: ``--workers 1`` with 2
threads). One learner (1v1), a turn-based team, or an update that is not compiled or has
``target_kl`` runs in one thread whatever the setting.

Set it in the environment of the process that runs the jobs: the shell of ``slimebot train``
or ``slimebot sweep run`` (local workers inherit it), or each Dask worker's. The ``/job``
record's ``compute.update_threads`` says how many a job used.
"""

from __future__ import annotations

import os

from slimebot.runlog.errors import UserInputError

UPDATE_THREADS_VARIABLE = "SLIMEBOT_UPDATE_THREADS"


def update_threads_from_environment() -> int:
    """The variable as a thread count (1 if unset); a clear error if it is not a whole number >= 1."""
    text = os.environ.get(UPDATE_THREADS_VARIABLE, "1").strip()
    threads = int(text) if text.isdigit() else 0
    if threads < 1:
        raise UserInputError(f"{UPDATE_THREADS_VARIABLE}={text!r}: the update threads must be a whole number, 1 or more")
    return threads
