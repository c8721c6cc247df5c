"""The job queue: one SQLite database (WAL mode) in the sweep's results folder.

The queue is the one source of truth about a sweep: which jobs exist, which are done,
who is running which, and how far each one got. Every process that touches it (the
launchers, their local worker processes) opens its own connection; SQLite's write lock
makes each state change atomic, so a job is claimed by exactly one worker even with two
launchers on the same folder.

Leases
------
A worker that claims a job holds a *lease* on it: its owner id and an expiry time. The
worker renews the lease (a heartbeat) while the job runs. A worker that dies without a
word (SIGKILL, out of memory, a lost machine) stops renewing; once the lease has run out
the job may be claimed again, and it continues from its last checkpoint. Each claim
counts one attempt; a job whose attempts are used up is marked ``failed``.

States
------
``pending`` (waiting to run, or interrupted and waiting to resume), ``running`` (leased),
``done``, ``failed`` (attempts used up, or an error; ``error`` holds the end of it),
``cancelled`` (by ``slimebot sweep cancel``; ``retry`` puts it back to ``pending``).

SQLite needs working file locks and, in WAL mode, processes on one host: keep the
database on a local disk of the launcher's machine (remote Dask workers never open it;
the launcher writes on their behalf).
"""

from __future__ import annotations

import json
import os
import socket
import sqlite3
import time
import uuid
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable

from slimebot.runlog.config_keys import RESUMABLE_KEYS, job_identity
from slimebot.runlog.errors import UserInputError
from slimebot.runlog.format import QUEUE_FILENAME  # noqa: F401 (re-exported: the queue's file in a sweep folder)

STATES = ("pending", "running", "done", "failed", "cancelled")
FINISHED_STATES = ("done", "failed", "cancelled")
ERROR_TAIL_CHARS = 4000
# Claimable: pending, or running under a lease that has run out (its worker is gone);
# the one parameter is the time now.
_CLAIMABLE = "state = 'pending' OR (state = 'running' AND lease_expires < ?)"
# What each start of a job records: a try, and (after the first) the checkpoint it resumes from.
_A_START = "tries = tries + 1, resumed_from = CASE WHEN tries > 0 THEN COALESCE(checkpoint_step, 0) END"

# The progress fields a job reports (slimebot.agents.job.run_job's on_progress dict) that the
# queue keeps, with their column types.
PROGRESS_COLUMNS = {
    "steps_done": "INTEGER",
    "steps_total": "INTEGER",
    "depth": "REAL",
    "last_eval_length": "REAL",
    "champion_generation": "INTEGER",
    "steps_per_s": "REAL",
    "checkpoint_step": "INTEGER",
}

# Every start of a job, counted whatever ended the one before (a lost worker, an expired
# lease, a killed process, Ctrl-C; ``attempts`` counts only failures), and the checkpoint
# step the latest start resumed from. Added to queues made before they existed.
RESTART_COLUMNS = {
    "tries": "INTEGER NOT NULL DEFAULT 0",
    "resumed_from": "INTEGER",
}
# Where a running job's process is, when that is not its lease owner: a Dask launcher holds
# the leases of jobs that run on the cluster's workers (their addresses). Added to older queues.
PLACE_COLUMNS = {"runs_on": "TEXT"}

_SCHEMA = f"""
CREATE TABLE IF NOT EXISTS jobs (
    id TEXT PRIMARY KEY,
    position INTEGER NOT NULL,          -- order in the sweep file
    config TEXT NOT NULL,               -- the job's config, JSON (a JobConfig dict)
    state TEXT NOT NULL CHECK (state IN {STATES}),
    attempts INTEGER NOT NULL DEFAULT 0,
    {", ".join(f"{name} {kind}" for name, kind in RESTART_COLUMNS.items())},
    lease_owner TEXT,
    {", ".join(f"{name} {kind}" for name, kind in PLACE_COLUMNS.items())},
    lease_expires REAL,                 -- unix time; NULL when not leased
    heartbeat REAL,                     -- unix time of the last renewal
    {", ".join(f"{name} {kind}" for name, kind in PROGRESS_COLUMNS.items())},
    error TEXT,                         -- the end of the last error
    created REAL NOT NULL,
    started REAL,                       -- first claim
    finished REAL,
    updated REAL                        -- last progress report
);
CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
"""


def new_owner_id(kind: str, pid: int | None = None, token: str | None = None) -> str:
    """A unique, readable lease owner id: ``kind@host:pid:token`` (``pid``: this process's
    unless given; ``token``: random unless given)."""
    pid = os.getpid() if pid is None else pid
    return f"{kind}@{socket.gethostname()}:{pid}:{token or uuid.uuid4().hex[:6]}"


@dataclass
class SyncResult:
    """How a sweep file met its queue (:meth:`JobQueue.sync_jobs`), by job id."""

    was_empty: bool
    new: list[str] = field(default_factory=list)        # not in the queue (added if allowed)
    gone: list[str] = field(default_factory=list)       # queued, no longer in the file
    continued: list[str] = field(default_factory=list)  # done, budget raised: pending again
    removed: list[str] = field(default_factory=list)    # in the file, removed from the folder


@dataclass(frozen=True)
class JobRow:
    """One job as the queue holds it."""

    id: str
    position: int
    config: dict[str, Any]
    state: str
    attempts: int
    lease_owner: str | None
    lease_expires: float | None
    heartbeat: float | None
    steps_done: int | None
    steps_total: int | None
    depth: float | None
    last_eval_length: float | None
    champion_generation: int | None
    steps_per_s: float | None
    checkpoint_step: int | None
    error: str | None
    created: float
    started: float | None
    finished: float | None
    updated: float | None
    tries: int = 0
    resumed_from: int | None = None  # the checkpoint step the latest start resumed from
    runs_on: str | None = None  # a running job's place when not its lease owner (a Dask worker)

    @classmethod
    def from_sql(cls, row: sqlite3.Row) -> "JobRow":
        values = dict(row)
        values["config"] = json.loads(values["config"])
        return cls(**values)


class JobQueue:
    """A connection to one sweep's queue. Not shared between threads or processes:
    each opens its own (``JobQueue(path)`` is cheap)."""

    def __init__(self, path: Path | str, create: bool = False):
        self.path = Path(path)
        if create and not self.path.exists():
            _create_atomically(self.path)
        if not self.path.exists():
            raise FileNotFoundError(f"no job queue at {self.path} (run 'slimebot sweep run' first)")
        self._db = _connect(self.path)
        self._add_missing_columns()

    def _add_missing_columns(self) -> None:
        """A queue made by an older version gets the restart columns (its tries so far:
        its attempts) and the place column."""
        added = {**RESTART_COLUMNS, **PLACE_COLUMNS}
        if set(added) <= self._columns():
            return
        with self._transaction():
            missing = added.keys() - self._columns()  # re-read under the write lock
            for name in missing:
                self._db.execute(f"ALTER TABLE jobs ADD COLUMN {name} {added[name]}")
            if "tries" in missing:
                self._db.execute("UPDATE jobs SET tries = attempts")

    def _columns(self) -> set[str]:
        return {row[1] for row in self._db.execute("PRAGMA table_info(jobs)")}

    def close(self) -> None:
        self._db.close()

    def __enter__(self) -> "JobQueue":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def _transaction(self) -> "_Transaction":
        return _Transaction(self._db)

    # ---- the sweep's jobs -------------------------------------------------------------

    def set_meta(self, key: str, value: Any) -> None:
        with self._transaction():
            self._db.execute("INSERT OR REPLACE INTO meta (key, value) VALUES (?, ?)", (key, json.dumps(value)))

    def add_jobs(self, jobs: Iterable[tuple[str, dict[str, Any]]]) -> int:
        """Add ``(job_id, config)`` pairs as pending jobs; ids already present are left alone.

        Returns how many were added.
        """
        now = time.time()
        added = 0
        with self._transaction():
            start = self._db.execute("SELECT COALESCE(MAX(position) + 1, 0) FROM jobs").fetchone()[0]
            for job_id, config in jobs:
                cursor = self._db.execute(
                    "INSERT OR IGNORE INTO jobs (id, position, config, state, created) VALUES (?, ?, ?, 'pending', ?)",
                    (job_id, start + added, json.dumps(config, sort_keys=True), now),
                )
                added += cursor.rowcount
        return added

    def sync_jobs(self, jobs: list[tuple[str, dict[str, Any]]], add_new: bool) -> "SyncResult":
        """Bring the queue in line with a sweep's ``(job_id, config)`` pairs, in one
        transaction (two launchers starting together see one consistent queue).

        A sweep job is the queued job of the same id or, failing that, of the same
        :func:`~slimebot.runlog.config_keys.job_identity` (a folder whose ids were made when they still
        hashed ``total_steps``): it keeps the queued id. Where its
        :data:`~slimebot.runlog.config_keys.RESUMABLE_KEYS` changed, the queued config takes the new
        values, and a ``done`` job whose ``total_steps`` rose is ``pending`` again: it
        continues from its last checkpoint. A lower ``total_steps`` than a job has run, or
        a change under a launcher running the job now, is refused (``ValueError``).

        New jobs are added when the queue is empty or ``add_new``; jobs removed from the
        folder (:meth:`remove`) are never added back.
        """
        with self._transaction():
            rows = {row.id: row for row in self.jobs()}
            by_identity: dict[str, list[str]] = {}
            for row in rows.values():
                by_identity.setdefault(job_identity(row.config), []).append(row.id)
            removed = self.meta("removed", {})
            removed_identities = set(removed.values())
            result = SyncResult(was_empty=not rows)
            matched: set[str] = set()
            for job_id, config in jobs:
                identity = job_identity(config)
                queued = job_id if job_id in rows else None
                if queued is None and len(by_identity.get(identity, [])) == 1 and by_identity[identity][0] not in matched:
                    queued = by_identity[identity][0]
                if queued is None:
                    if job_id in removed or identity in removed_identities:
                        result.removed.append(job_id)
                    else:
                        result.new.append(job_id)
                    continue
                matched.add(queued)
                if self._resume_changed(rows[queued], config):
                    result.continued.append(queued)
            result.gone = sorted(set(rows) - matched)
            if not rows or add_new:
                self.add_jobs(job for job in jobs if job[0] in set(result.new))
        return result

    def _resume_changed(self, row: JobRow, sweep_config: dict[str, Any]) -> bool:
        """Give a queued job the sweep's values of its resumable keys (the rest of its
        queued config stays as it ran); whether a done job goes on (its budget rose)."""
        config = {**row.config, **{k: sweep_config[k] for k in RESUMABLE_KEYS if k in sweep_config}}
        if config == row.config:
            return False
        now = time.time()
        if row.state == "running" and (row.lease_expires or 0) >= now:
            raise UserInputError(f"job {row.id} is running under {row.lease_owner}: its "
                                 f"{', '.join(k for k in RESUMABLE_KEYS if config.get(k) != row.config.get(k))} "
                                 "cannot change until it stops (wait for it, or cancel it)")
        total, old_total = int(config["total_steps"]), int(row.config["total_steps"])
        ran = max(row.steps_done or 0, old_total if row.state == "done" else 0)
        if total < ran:
            raise UserInputError(f"job {row.id} has run {ran:,} steps, more than the sweep's total_steps = {total:,}; "
                                 "a budget can only grow (a shorter run is another sweep: another --results folder)")
        self._db.execute("UPDATE jobs SET config = ?, steps_total = ? WHERE id = ?",
                         (json.dumps(config, sort_keys=True), total, row.id))
        if row.state == "done" and total > old_total:  # it continues from its final checkpoint
            self._db.execute("UPDATE jobs SET state = 'pending', attempts = 0, finished = NULL WHERE id = ?", (row.id,))
            return True
        return False

    def meta(self, key: str, default: Any = None) -> Any:
        row = self._db.execute("SELECT value FROM meta WHERE key = ?", (key,)).fetchone()
        return default if row is None else json.loads(row[0])

    def meta_items(self, prefix: str) -> dict[str, Any]:
        """Every meta entry whose key starts with ``prefix``, by key, in key order."""
        rows = self._db.execute("SELECT key, value FROM meta WHERE key >= ? AND key < ? ORDER BY key",
                                (prefix, prefix + "\uffff"))
        return {row[0]: json.loads(row[1]) for row in rows}

    def remove(self, job_ids: Iterable[str]) -> list[str]:
        """Take jobs out of the queue for good (``slimebot sweep remove``): a sweep file
        that still lists them does not add them back. A running job must stop first."""
        wanted = list(job_ids)
        with self._transaction():
            unknown = sorted(set(wanted) - set(self.job_ids()))
            if unknown:
                raise UserInputError(f"unknown job id(s) {unknown}; 'slimebot sweep status' lists them")
            removed = self.meta("removed", {})
            for job_id in wanted:
                row = self.job(job_id)
                if row.state == "running" and (row.lease_expires or 0) >= time.time():
                    raise UserInputError(f"job {job_id} is running: cancel it first ('slimebot sweep cancel {job_id}')")
                removed[job_id] = job_identity(row.config)
                self._db.execute("DELETE FROM jobs WHERE id = ?", (job_id,))
            self.set_meta("removed", removed)
        return wanted

    def job_ids(self) -> list[str]:
        return [row[0] for row in self._db.execute("SELECT id FROM jobs ORDER BY position")]

    def jobs(self) -> list[JobRow]:
        return [JobRow.from_sql(row) for row in self._db.execute("SELECT * FROM jobs ORDER BY position")]

    def job(self, job_id: str) -> JobRow:
        row = self._db.execute("SELECT * FROM jobs WHERE id = ?", (job_id,)).fetchone()
        if row is None:
            raise KeyError(job_id)
        return JobRow.from_sql(row)

    def counts(self) -> dict[str, int]:
        """How many jobs are in each state."""
        counts = dict.fromkeys(STATES, 0)
        for row in self._db.execute("SELECT state, COUNT(*) FROM jobs GROUP BY state"):
            counts[row[0]] = row[1]
        return counts

    def unfinished(self) -> int:
        """Jobs that are pending or running."""
        return self._db.execute(
            "SELECT COUNT(*) FROM jobs WHERE state IN ('pending', 'running')"
        ).fetchone()[0]

    def claimable(self) -> int:
        """Jobs a worker could claim now: pending, or running under a lease that ran out."""
        return self._db.execute(f"SELECT COUNT(*) FROM jobs WHERE {_CLAIMABLE}", (time.time(),)).fetchone()[0]

    def claimable_ids(self) -> list[str]:
        """The ids of the jobs a worker could claim now, in the sweep's order."""
        rows = self._db.execute(f"SELECT id FROM jobs WHERE {_CLAIMABLE} ORDER BY position", (time.time(),))
        return [row[0] for row in rows]

    def running_owners(self) -> set[str]:
        """The owners holding a live lease."""
        rows = self._db.execute("SELECT lease_owner FROM jobs WHERE state = 'running' AND lease_expires >= ?", (time.time(),))
        return {row[0] for row in rows}

    # ---- leases -------------------------------------------------------------------------

    def claim(self, owner: str, lease_s: float, max_attempts: int, job_id: str | None = None) -> JobRow | None:
        """Lease the first claimable job (or the job ``job_id``) to ``owner``.

        Claimable: ``pending``, or ``running`` under a lease that has run out (its worker
        is gone). A job found with an expired lease and no attempts left becomes
        ``failed`` instead. Returns the claimed job, or ``None`` if there is none.
        """
        with self._transaction():
            now = time.time()
            self._fail_lost_jobs(now, max_attempts)
            where = f"({_CLAIMABLE})"
            args: list[Any] = [now]
            if job_id is not None:
                where += " AND id = ?"
                args.append(job_id)
            row = self._db.execute(f"SELECT id FROM jobs WHERE {where} ORDER BY position LIMIT 1", args).fetchone()
            if row is None:
                return None
            self._db.execute(
                f"""UPDATE jobs SET state = 'running', attempts = attempts + 1, lease_owner = ?, runs_on = NULL,
                   lease_expires = ?, heartbeat = ?, started = COALESCE(started, ?), {_A_START} WHERE id = ?""",
                (owner, now + lease_s, now, now, row["id"]),
            )
        return self.job(row["id"])

    def runs_on_place(self, job_id: str, owner: str, place: str) -> bool:
        """The owner's running job runs at ``place`` (a Dask worker's address), which
        ``sweep status`` and the live view show; whether the owner holds the job."""
        with self._transaction():
            cursor = self._db.execute("UPDATE jobs SET runs_on = ? WHERE id = ? AND lease_owner = ? AND state = 'running'",
                                      (place, job_id, owner))
        return cursor.rowcount == 1

    def restarted(self, job_id: str, owner: str) -> bool:
        """The owner starts its job again under the same lease (Dask reran its task after
        losing the worker): one more try, from the last checkpoint. Whether it holds the job."""
        with self._transaction():
            cursor = self._db.execute(f"UPDATE jobs SET {_A_START} WHERE id = ? AND lease_owner = ? AND state = 'running'",
                                      (job_id, owner))
        return cursor.rowcount == 1

    def _fail_lost_jobs(self, now: float, max_attempts: int) -> None:
        """Jobs whose lease ran out on their last attempt: failed, with the reason."""
        lost = self._db.execute(
            "SELECT id, attempts, lease_owner FROM jobs WHERE state = 'running' AND lease_expires < ? AND attempts >= ?",
            (now, max_attempts),
        ).fetchall()
        for row in lost:
            error = (
                f"worker {row['lease_owner']} was lost (its lease ran out) on attempt "
                f"{row['attempts']} of {max_attempts}"
            )
            self._set_finished(row["id"], "failed", error, now)

    def renew(self, job_id: str, owner: str, lease_s: float) -> str | None:
        """Extend ``owner``'s lease on a job (the heartbeat).

        Returns the job's state if ``owner`` still holds the job, else ``None`` (the job
        was cancelled, or taken back after the lease ran out): the worker must stop it.
        A cancelled job reports ``"cancelled"`` so the worker can tell.
        """
        now = time.time()
        with self._transaction():
            row = self._db.execute("SELECT state, lease_owner FROM jobs WHERE id = ?", (job_id,)).fetchone()
            if row is None or row["lease_owner"] != owner:
                return None
            if row["state"] == "running":
                self._db.execute(
                    "UPDATE jobs SET lease_expires = ?, heartbeat = ? WHERE id = ?", (now + lease_s, now, job_id)
                )
            return row["state"]

    def report_progress(self, job_id: str, owner: str, progress: dict[str, Any]) -> bool:
        """Store a job's latest progress (only the owner's); returns whether it still holds the job."""
        values = {name: progress[name] for name in PROGRESS_COLUMNS if progress.get(name) is not None}
        columns = "".join(f", {name} = ?" for name in values)
        with self._transaction():
            cursor = self._db.execute(
                f"UPDATE jobs SET updated = ?{columns} WHERE id = ? AND lease_owner = ? AND state = 'running'",
                (time.time(), *values.values(), job_id, owner),
            )
        return cursor.rowcount == 1

    def complete(self, job_id: str, owner: str) -> bool:
        """The owner finished the job."""
        return self._finish_owned(job_id, owner, "done", None)

    def fail(self, job_id: str, owner: str, error: str, max_attempts: int) -> str | None:
        """The owner's attempt ended in an error: back to ``pending`` while attempts are
        left, else ``failed``. Returns the new state (``None`` if not the owner)."""
        with self._transaction():
            row = self._owned(job_id, owner)
            if row is None:
                return None
            tail = error[-ERROR_TAIL_CHARS:]
            if row["attempts"] >= max_attempts:
                self._set_finished(job_id, "failed", tail, time.time())
                return "failed"
            self._db.execute(
                "UPDATE jobs SET state = 'pending', lease_owner = NULL, lease_expires = NULL, error = ? WHERE id = ?",
                (tail, job_id),
            )
            return "pending"

    def release(self, job_id: str, owner: str, count_attempt: bool = False) -> bool:
        """The owner stops the job without an error (interrupted, checkpointed): back to
        ``pending``, and the attempt is not counted unless ``count_attempt``."""
        with self._transaction():
            if self._owned(job_id, owner) is None:
                return False
            self._db.execute(
                f"""UPDATE jobs SET state = 'pending', lease_owner = NULL, lease_expires = NULL
                    {'' if count_attempt else ', attempts = MAX(attempts - 1, 0)'} WHERE id = ?""",
                (job_id,),
            )
            return True

    def release_owner(self, owner: str, error: str, max_attempts: int, count_attempt: bool = True) -> list[str]:
        """A worker is known to be dead (its supervisor saw it exit): end its lease now
        rather than waiting for it to run out, as a failed attempt (or, if not
        ``count_attempt``, as a release). Returns the ids of its jobs."""
        ids = [r["id"] for r in self._db.execute(
            "SELECT id FROM jobs WHERE lease_owner = ? AND state = 'running'", (owner,)
        )]
        for job_id in ids:
            if count_attempt:
                self.fail(job_id, owner, error, max_attempts)
            else:
                self.release(job_id, owner)
        return ids

    def _owned(self, job_id: str, owner: str) -> sqlite3.Row | None:
        return self._db.execute(
            "SELECT * FROM jobs WHERE id = ? AND lease_owner = ? AND state = 'running'", (job_id, owner)
        ).fetchone()

    def _finish_owned(self, job_id: str, owner: str, state: str, error: str | None) -> bool:
        with self._transaction():
            if self._owned(job_id, owner) is None:
                return False
            self._set_finished(job_id, state, error, time.time())
            return True

    def _set_finished(self, job_id: str, state: str, error: str | None, now: float) -> None:
        self._db.execute(
            """UPDATE jobs SET state = ?, lease_owner = NULL, lease_expires = NULL, finished = ?,
               error = COALESCE(?, error) WHERE id = ?""",
            (state, now, error, job_id),
        )

    # ---- the user's commands ------------------------------------------------------------

    def cancel(self, job_ids: Iterable[str] | None = None) -> list[str]:
        """Cancel pending and running jobs (all, or those named). A running job's worker
        sees it at its next heartbeat, checkpoints and stops. Returns the ids cancelled."""
        return self._move(job_ids, ("pending", "running"), "cancelled")

    def retry(self, job_ids: Iterable[str] | None = None) -> list[str]:
        """Put failed and cancelled jobs (all, or those named) back to pending with fresh
        attempts; they resume from their checkpoints. Returns the ids moved."""
        return self._move(job_ids, ("failed", "cancelled"), "pending")

    def _move(self, job_ids: Iterable[str] | None, from_states: tuple[str, ...], to_state: str) -> list[str]:
        wanted = None if job_ids is None else list(job_ids)
        with self._transaction():
            if wanted is not None:
                unknown = sorted(set(wanted) - set(self.job_ids()))
                if unknown:
                    raise UserInputError(f"unknown job id(s) {unknown}; 'slimebot sweep status' lists them")
            placeholders = ", ".join("?" for _ in from_states)
            rows = self._db.execute(f"SELECT id FROM jobs WHERE state IN ({placeholders})", from_states).fetchall()
            ids = [r["id"] for r in rows if wanted is None or r["id"] in wanted]
            for job_id in ids:
                if to_state == "pending":
                    self._db.execute(
                        "UPDATE jobs SET state = 'pending', attempts = 0, finished = NULL, lease_owner = NULL, "
                        "lease_expires = NULL WHERE id = ?", (job_id,))
                else:
                    # The lease owner is kept, so that a running worker's heartbeat sees it.
                    self._db.execute(
                        "UPDATE jobs SET state = ?, finished = ?, lease_expires = NULL WHERE id = ?",
                        (to_state, time.time(), job_id))
        return ids


def _connect(path: Path) -> sqlite3.Connection:
    # isolation_level=None: we issue BEGIN IMMEDIATE ourselves, so that every
    # read-then-write takes the write lock first and no two claims interleave.
    db = sqlite3.connect(path, timeout=60.0, isolation_level=None)
    db.row_factory = sqlite3.Row
    db.execute("PRAGMA journal_mode=WAL")
    db.execute("PRAGMA synchronous=NORMAL")  # a crash may lose the last WAL commits, never corrupt
    db.execute("PRAGMA busy_timeout=60000")
    return db


def _create_atomically(path: Path) -> None:
    """Make the queue's file with its tables under a temporary name, then link it into
    place, so that nobody ever opens a queue without tables; if another launcher linked
    its own first, theirs is kept."""
    temporary = path.with_name(f"{path.name}.new-{os.getpid()}-{uuid.uuid4().hex[:6]}")
    db = _connect(temporary)
    db.executescript(_SCHEMA)
    db.close()  # the last connection: the WAL is folded into the file and removed
    try:
        os.link(temporary, path)
    except FileExistsError:
        pass
    except OSError:  # a filesystem without hard links: a rename, complete if not exclusive
        if not path.exists():
            os.replace(temporary, path)
    finally:
        temporary.unlink(missing_ok=True)


class _Transaction:
    """``BEGIN IMMEDIATE`` ... ``COMMIT`` (or ``ROLLBACK`` on an exception); reentrant."""

    def __init__(self, db: sqlite3.Connection):
        self._db = db
        self._outer = False

    def __enter__(self) -> None:
        if not self._db.in_transaction:
            self._db.execute("BEGIN IMMEDIATE")
            self._outer = True

    def __exit__(self, exc_type, exc, tb) -> None:
        if not self._outer:
            return
        self._db.execute("ROLLBACK" if exc_type else "COMMIT")
