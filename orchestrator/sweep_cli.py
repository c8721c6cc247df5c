"""``slimebot sweep run / status / retry / cancel``: a sweep of jobs, from its file to its results.

    slimebot sweep run SWEEP.toml [KEY=VALUE ...] --results DIR [--workers N | --dask tcp://HOST:PORT
                                                 | --dask local | --dask-scheduler-file PATH]
    slimebot sweep status --results DIR [--sweep NAME] [--json]
    slimebot sweep retry  --results DIR [--sweep NAME] [JOB_ID ...]
    slimebot sweep cancel --results DIR [--sweep NAME] (JOB_ID ... | --all)
    slimebot sweep remove --results DIR [--sweep NAME] JOB_ID ...

``run`` writes ``DIR/<sweep name>/``: the queue (``queue.sqlite``), a copy of the sweep
file (``sweep.toml``), the thesis's claims as registered at the first launch
(``claims-registered.json``, :mod:`slimebot.results.registry`: the program is judged under them)
and one folder per job. Running it again resumes: done jobs are
skipped, interrupted ones continue from their checkpoints. A sweep that grows:

- a raised ``total_steps`` (or a changed ``checkpoint_every``) is the
  same job (its id leaves these out): done jobs continue from their final checkpoints to
  the new budget, bit for bit the job run to it from the start;
- new jobs (seeds, grid values, ``[[jobs]]``) or jobs no longer in the file are refused
  unless ``--allow-changes``, which adds the new jobs and keeps every existing one;
- ``remove`` takes jobs out of the folder: their folders move to ``DIR/<sweep>/removed/``
  (kept, not deleted; the figures no longer see them) and the sweep file's runs skip them.

:func:`run_sweep` (``slimebot.orchestrator.run_sweep``) does what ``run`` does, from Python: for
notebooks and scripts that hold a Dask ``Client`` or cluster object.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

from slimebot.agents.update_threads import update_threads_from_environment
from slimebot.orchestrator.backend import DEFAULT_LEASE_S, DEFAULT_MAX_ATTEMPTS, Backend, make_backend
from slimebot.orchestrator.queue import QUEUE_FILENAME, JobQueue, SyncResult
from slimebot.orchestrator.status import find_sweeps, format_table, job_status, totals
from slimebot.runlog.config_keys import MOVED_KEYS, moved_keys_in, parse_overrides
from slimebot.runlog.errors import UserInputError

if TYPE_CHECKING:
    from slimebot.orchestrator.sweep import SweepFile

REMOVED_DIR = "removed"  # a sweep folder's removed jobs, kept aside
EXIT_INTERRUPTED = 130
EXIT_FAILED = 1


def add_arguments(parser: argparse.ArgumentParser) -> None:
    commands = parser.add_subparsers(dest="action", required=True, metavar="ACTION")

    run = commands.add_parser("run", help="run (or resume) every job of a sweep file")
    run.add_argument("sweep_file", type=Path, metavar="SWEEP.toml")
    run.add_argument("overrides", nargs="*", metavar="KEY=VALUE",
                     help="set a job key in every job of the sweep, as its [base] would (not a [grid] axis), "
                          "e.g. ppo.learning_rate=3e-4 total_steps=2_000_000")
    run.add_argument("--results", type=Path, required=True, help="results folder; the sweep goes to DIR/<sweep name>/")
    add_backend_arguments(run)
    run.add_argument("--allow-changes", action="store_true",
                     help="the sweep file's jobs changed since the folder was made: add the new jobs (the "
                          "existing ones are kept; a raised total_steps continues them)")
    run.add_argument("--quiet", action="store_true", help="no live progress, only the final table")

    status = commands.add_parser("status", help="every job's state, steps, depth and ETA")
    _add_results_arguments(status)
    status.add_argument("--json", action="store_true", help="print a JSON list of job objects")

    remove = commands.add_parser("remove", help="take jobs out of a sweep folder (their folders move to removed/)")
    _add_results_arguments(remove)
    remove.add_argument("job_ids", nargs="+", metavar="JOB_ID", help="the jobs to remove")

    retry = commands.add_parser("retry", help="put failed and cancelled jobs back in the queue")
    _add_results_arguments(retry)
    retry.add_argument("job_ids", nargs="*", metavar="JOB_ID", help="only these jobs (default: all)")

    cancel = commands.add_parser("cancel", help="cancel pending and running jobs (running ones checkpoint and stop)")
    _add_results_arguments(cancel)
    # no default of "all": a script's empty list of ids must not stop a whole sweep
    cancel.add_argument("job_ids", nargs="*", metavar="JOB_ID", help="the jobs to cancel")
    cancel.add_argument("--all", action="store_true", help="cancel every pending and running job of the sweep")


def add_backend_arguments(parser: argparse.ArgumentParser) -> None:
    """Where the jobs run and how hard the queue tries: ``sweep run``'s and ``search run``'s options."""
    parser.add_argument("--workers", type=int, default=None,
                        help=f"local worker processes, or the workers of --dask local (default: the number of "
                             f"cores, {os.cpu_count()})")
    parser.add_argument("--dask", metavar="ADDRESS", default=None,
                        help="run on a Dask cluster: a scheduler address (tcp://HOST:PORT) whose workers share "
                             "the results folder, or 'local' for a LocalCluster on this machine")
    parser.add_argument("--dask-scheduler-file", metavar="PATH", type=Path, default=None,
                        help="run on the Dask cluster whose scheduler wrote PATH "
                             "('dask scheduler --scheduler-file PATH'; what HPC job scripts pass around)")
    parser.add_argument("--max-attempts", type=int, default=DEFAULT_MAX_ATTEMPTS,
                        help=f"attempts per job before it is failed (default {DEFAULT_MAX_ATTEMPTS})")
    parser.add_argument("--lease-seconds", type=float, default=DEFAULT_LEASE_S,
                        help=f"how long a silent worker keeps its job before another may take it (default {DEFAULT_LEASE_S:g})")


def _add_results_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--results", type=Path, required=True, help="a results folder, or one sweep's folder")
    parser.add_argument("--sweep", default=None, help="only this sweep (a folder name under --results)")


def main(args: argparse.Namespace) -> int:
    return {"run": run, "status": status, "retry": retry, "cancel": cancel, "remove": remove}[args.action](args)


# ---- run ------------------------------------------------------------------------------


def run(args: argparse.Namespace) -> int:
    backend = backend_from_args(args)
    overrides = parse_overrides(args.overrides)
    sweep, sweep_dir, db_path, continued = _open_sweep(args.sweep_file, args.results, args.allow_changes, backend,
                                                       overrides)
    statuses, interrupted = _run_backend(backend, db_path, sweep_dir, progress=not args.quiet, continued=continued)
    print(format_table(statuses, title=f"sweep {sweep.name} ({sweep_dir})"))
    if interrupted:
        print("interrupted: running jobs were checkpointed; run the same command again to resume", file=sys.stderr)
        return EXIT_INTERRUPTED
    return EXIT_FAILED if totals(statuses)["failed"] else 0


def run_sweep(sweep_path: Path | str, results: Path | str, client: Any = None, *, workers: int | None = None,
              max_attempts: int = DEFAULT_MAX_ATTEMPTS, lease_seconds: float = DEFAULT_LEASE_S, allow_changes: bool = False,
              progress: bool = True, overrides: dict[str, Any] | None = None) -> dict[str, dict[str, Any]]:
    """Run (or resume) every job of a sweep file, as ``slimebot sweep run`` does; returns
    each job's final status (``slimebot sweep status --json``'s fields), by job id.

    ``client``: a ``distributed.Client``, a Dask cluster object (``LocalCluster``,
    dask-jobqueue's ``SLURMCluster``, ...; an adaptive one grows with the sweep), a
    scheduler address, ``"local"``, or ``None`` for ``workers`` local processes. What the
    caller passes stays open. Ctrl-C (a notebook's interrupt) checkpoints the running jobs,
    then raises ``KeyboardInterrupt``; calling it again resumes. ``overrides``: dotted job
    keys set in every job (``{"ppo.learning_rate": 3e-4}``), as the command line's ``KEY=VALUE``.
    """
    backend = _backend(client, workers, lease_seconds, max_attempts)
    sweep, sweep_dir, db_path, continued = _open_sweep(Path(sweep_path), Path(results), allow_changes, backend,
                                                       overrides)
    statuses, interrupted = _run_backend(backend, db_path, sweep_dir, progress, continued)
    if interrupted:
        raise KeyboardInterrupt(f"sweep {sweep.name}: running jobs were checkpointed; run it again to resume")
    return {s["id"]: s for s in statuses}


def _open_sweep(sweep_file: Path, results: Path, allow_changes: bool, backend: Backend,
                overrides: dict[str, Any] | None = None) -> tuple[SweepFile, Path, Path, list[str]]:
    """Read and check the sweep file, make or check its folder and queue, and say so; the
    last item: the done jobs continued to a raised ``total_steps``."""
    # Only here: reading a sweep file validates its jobs (JobConfig, which imports the compiled
    # game and numba); sweep status, cancel, retry and remove read only the queue, and start faster.
    from slimebot.orchestrator.sweep import read_sweep_file

    sweep = read_sweep_file(sweep_file, overrides)  # every job validated before anything is written
    _check_extras(sweep, backend)
    sweep_dir = results.resolve() / sweep.name  # absolute: Dask workers elsewhere see the same path
    db_path = sweep_dir / QUEUE_FILENAME
    sync = _prepare_queue(sweep, sweep_dir, db_path, allow_changes)
    with JobQueue(db_path) as queue:
        counts = queue.counts()
    changes = [f"{len(sync.new)} new"]
    if sync.continued:
        changes.append(f"{len(sync.continued)} continued to a raised total_steps")
    if sync.removed:
        changes.append(f"{len(sync.removed)} removed, skipped")
    print(f"sweep {sweep.name}: {len(sweep.jobs)} jobs in {sweep_dir} ({', '.join(changes)}; "
          + ", ".join(f"{n} {state}" for state, n in counts.items() if n) + f"), {backend.describe()}")
    return sweep, sweep_dir, db_path, sync.continued


def _check_extras(sweep: SweepFile, backend: Backend) -> None:
    """Local workers use this machine's packages: a job asking for TensorBoard where it is
    not installed is refused now, not once per attempt of every job."""
    from slimebot.orchestrator.local import LocalBackend

    if isinstance(backend, LocalBackend) and any(job.config.get("tensorboard") for job in sweep.jobs):
        from slimebot.agents.live import MISSING, available

        if not available():
            raise UserInputError(f"{sweep.source}: {MISSING}")


def _run_backend(backend: Backend, db_path: Path, sweep_dir: Path, progress: bool,
                 continued: list[str]) -> tuple[list[dict[str, Any]], bool]:
    """Run the queue's jobs (with the live progress, if asked); every job's status after,
    and whether it was interrupted."""
    from slimebot.orchestrator.progress import LiveProgress

    live = LiveProgress(sys.stdout, continued=continued) if progress else None
    interrupted = backend.run(db_path, sweep_dir, on_tick=live)
    with JobQueue(db_path) as queue:
        if live is not None:
            live.close(queue)
        return [job_status(row) for row in queue.jobs()], interrupted


def backend_from_args(args: argparse.Namespace) -> Backend:
    """The backend the command line asks for."""
    dask = args.dask
    if args.dask_scheduler_file is not None:
        from slimebot.orchestrator.dask_backend import scheduler_address_from_file

        if dask is not None:
            raise UserInputError("give --dask or --dask-scheduler-file, not both")
        dask = scheduler_address_from_file(args.dask_scheduler_file)
    if dask is not None and dask != "local" and args.workers is not None:
        raise UserInputError(f"--workers sizes this machine's workers; the cluster at {dask} has its own "
                             "(start more 'dask worker' processes instead)")
    return _backend(dask, args.workers, args.lease_seconds, args.max_attempts)


def _backend(dask: Any, workers: int | None, lease_s: float, max_attempts: int) -> Backend:
    """Local worker processes (``dask`` is ``None``), or the Dask cluster ``dask`` names: a
    scheduler address, ``"local"``, a ``Client`` or a cluster object."""
    if max_attempts < 1:
        raise UserInputError(f"--max-attempts must be at least 1, got {max_attempts}")
    update_threads_from_environment()  # the jobs read it too: a bad value is refused before any starts
    if lease_s <= 0:
        raise UserInputError(f"--lease-seconds must be positive, got {lease_s}")
    workers = (os.cpu_count() or 1) if workers is None else workers
    if workers < 1:
        raise UserInputError(f"--workers must be at least 1, got {workers}")
    return make_backend("local" if dask is None else "dask", dask, workers=workers, lease_s=lease_s,
                        max_attempts=max_attempts)


def _prepare_queue(sweep: SweepFile, sweep_dir: Path, db_path: Path, allow_changes: bool) -> SyncResult:
    """Make or check the sweep's queue (raised budgets are taken in; new or dropped jobs
    only if ``allow_changes``)."""
    fresh = not db_path.exists()
    sweep_dir.mkdir(parents=True, exist_ok=True)
    with JobQueue(db_path, create=True) as queue:
        try:
            sync = queue.sync_jobs([(job.id, job.config) for job in sweep.jobs], add_new=allow_changes)
        except UserInputError as err:
            raise UserInputError(f"{sweep.source}: {err}") from None
        new, gone = sync.new, sync.gone
        if not sync.was_empty and (new or gone) and not allow_changes:
            raise UserInputError(
                f"{sweep.source}: the sweep's jobs changed since {sweep_dir} was made "
                f"({len(new)} new, {len(gone)} no longer in the file, e.g. {(new or gone)[0]}){_layout_hint(queue)}; "
                "rerun with --allow-changes to add the new jobs (the existing ones are kept, their logs and "
                "checkpoints as they are; a raised total_steps continues them), "
                "'slimebot sweep remove' takes jobs out, or use another --results folder")
        if fresh:
            queue.set_meta("sweep", {"name": sweep.name, "description": sweep.description})
    shutil.copyfile(sweep.source, sweep_dir / "sweep.toml")
    _write_hparams(sweep, sweep_dir, skip=set(sync.removed))
    from slimebot.results.registry import register   # the claims this program will be judged under, fixed at its launch
    register(sweep_dir, {job.id: int(job.config["total_steps"]) for job in sweep.jobs}, sweep.extension)
    return sync


def _write_hparams(sweep: SweepFile, sweep_dir: Path, skip: set[str]) -> None:
    """Each TensorBoard job's values of the keys the sweep varies, for TensorBoard's HPARAMS
    tab (:func:`slimebot.agents.live.write_hparams`); rewritten at each launch, as the keys
    a grown sweep varies may change."""
    live_jobs = [job for job in sweep.jobs if job.config.get("tensorboard") and job.id not in skip]
    if not live_jobs:
        return
    from slimebot.agents.live import TENSORBOARD_DIR, available, varied_keys, write_hparams
    from slimebot.runlog.config_keys import dotted_items

    if not available():  # a Dask sweep whose workers have TensorBoard, launched from a machine without it
        return
    keys = varied_keys([job.config for job in sweep.jobs if job.id not in skip])
    for job in live_jobs:
        flat = dotted_items(job.config)
        write_hparams(sweep_dir / job.id / TENSORBOARD_DIR, {key: flat.get(key) for key in keys})


def _layout_hint(queue: JobQueue) -> str:
    """Why every id changed when the folder was made before the job config's keys moved."""
    rows = queue.jobs()
    if rows and moved_keys_in(rows[0].config):
        return (f" (the folder was made before slimebot 0.2.0 moved {', '.join(MOVED_KEYS)} to [curriculum], "
                "which changed every job id; finish it with the version that made it)")
    return ""


# ---- status, retry, cancel ------------------------------------------------------------


def status(args: argparse.Namespace) -> int:
    listing = []
    for sweep_dir in find_sweeps(args.results, args.sweep):
        with JobQueue(sweep_dir / QUEUE_FILENAME) as queue:
            statuses = [job_status(row) for row in queue.jobs()]
        listing.append((sweep_dir, statuses))
    if args.json:
        print(json.dumps([{"sweep": d.name, **s} for d, statuses in listing for s in statuses], indent=1))
    else:
        print("\n\n".join(format_table(statuses, title=f"sweep {d.name} ({d})") for d, statuses in listing))
    return 0


def retry(args: argparse.Namespace) -> int:
    return _move(args, "retry", "back to pending; 'slimebot sweep run' on the sweep file runs them")


def cancel(args: argparse.Namespace) -> int:
    if bool(args.job_ids) == args.all:
        raise UserInputError("cancel: name the jobs to cancel (JOB_ID ...) or pass --all, not both" if args.all else
                             "cancel: no job named; name the jobs to cancel (JOB_ID ...), or pass --all to cancel "
                             "every pending and running job")
    return _move(args, "cancel", "cancelled (running ones stop at their next heartbeat)")


def _move(args: argparse.Namespace, verb: str, outcome: str) -> int:
    with JobQueue(_one_sweep(args) / QUEUE_FILENAME) as queue:
        moved = getattr(queue, verb)(args.job_ids or None)
    print(f"{len(moved)} job(s) {outcome}" + "".join(f"\n  {job_id}" for job_id in moved))
    return 0


def _one_sweep(args: argparse.Namespace) -> Path:
    sweeps = find_sweeps(args.results, args.sweep)
    if len(sweeps) > 1:
        names = ", ".join(d.name for d in sweeps)
        raise UserInputError(f"{args.results} holds several sweeps ({names}); choose one with --sweep NAME")
    return sweeps[0]


def remove(args: argparse.Namespace) -> int:
    """Out of the queue first (refused for a running job, before anything moves), then each
    job's folder aside into ``removed/``, where nothing reads it as a job of the sweep."""
    sweep_dir = _one_sweep(args)
    with JobQueue(sweep_dir / QUEUE_FILENAME) as queue:
        removed = queue.remove(args.job_ids)
    aside = sweep_dir / REMOVED_DIR
    for job_id in removed:
        if (sweep_dir / job_id).exists():
            aside.mkdir(exist_ok=True)
            target = aside / job_id
            if target.exists():  # removed before, run again, removed again: keep both
                target = aside / f"{job_id}.{time.strftime('%Y%m%d-%H%M%S')}"
            os.replace(sweep_dir / job_id, target)
    print(f"{len(removed)} job(s) removed from sweep {sweep_dir.name}; their folders are kept in {aside}"
          + "".join(f"\n  {job_id}" for job_id in removed))
    return 0

