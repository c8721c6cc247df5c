"""Searches beyond the grid: random or Optuna (TPE) trials over any job keys, run as jobs of
the sweep queue, with early stopping on the evaluation length.

A search file (TOML)::

    [search]
    name = "search-lr"                  # the folder under --results (default: the file's stem)
    description = "learning rate and delta"
    trials = 16                         # how many configurations to try
    sampler = "random"                  # "random" (seeded, no extra package) or "optuna" (TPE; the search extra)
    seed = 0                            # the sampler's seed
    objective = "final"                 # "final": the last evaluation's mean length; "best": the highest one

    [search.pruning]                    # early stopping at each evaluation of a running trial
    rule = "median"                     # "median", "threshold" or "none"
    after_trials = 2                    # median: completed trials needed before any is pruned
    after_steps = 0                     # evaluations before this step never prune (nor ever the one at step 0)
    threshold = 0.0                     # threshold: prune an evaluation length below this

    [base]                              # a job config, exactly as a sweep's [base]
    mode = "1v1"
    total_steps = 2_000_000

    [space]                             # any job key (dotted, as [grid] and KEY=VALUE take) -> a distribution
    "ppo.learning_rate" = {log_uniform = [1e-4, 1e-2]}
    "curriculum.delta" = {uniform = [500, 2500]}
    "ppo.n_epochs" = {int = [3, 10]}
    "env.reward" = {choice = ["common", "shaped"]}   # a 2v2 key

Ask and tell through the queue
------------------------------
The search's folder is a sweep folder (``DIR/<name>/``: ``queue.sqlite``, one folder per
job, a copy of the file as ``search.toml``), and each trial is a job of its queue, run by the
same workers (local processes or Dask) as a sweep's, with the same ids, logs and checkpoints.
The driver (:class:`SearchDriver`) runs in the launcher, called by the backend at every tick:
it *asks* the sampler for a configuration, records the trial (its number, parameters and
resolved config, in the queue's ``meta`` table) and only then enqueues its job; when the job
is done it *tells* the sampler the objective, read from the job's ``/eval`` records
(:func:`slimebot.results.loaders.load_job`). The sampler keeps no state of its own: each ask
is a function of the seed, the trial's number and the trials told so far, so a search rerun
after its driver was killed asks what it would have asked. Rerunning the same command resumes:
the finished trials are told again from their logs, a recorded trial that never reached the
queue is enqueued, and the queue continues interrupted jobs from their checkpoints (a lost
worker's lease runs out and another worker takes the job, as in any sweep). Raising
``trials`` continues a finished search; any other change of the file is refused (its trials
would answer another question): use another ``--results`` folder.

Pruning
-------
At each evaluation of a running trial (read from its log, up to its last flushed chunk), the
rule compares its mean length at that step ``s`` with the completed trials': ``median`` prunes
it when it is below the median, over the completed trials, of each one's length at ``s`` (its
last evaluation at or before ``s``), once ``after_trials`` trials have completed;
``threshold`` prunes it below ``threshold``. A pruned trial is recorded as pruned, then its
job is cancelled through the queue: its worker sees the cancel at its next heartbeat,
checkpoints and stops (the job shows ``cancelled`` in ``slimebot sweep status``; the search
shows ``pruned``). Only the latest evaluation of a trial is judged.
"""

from __future__ import annotations

import argparse
import contextlib
import fcntl
import hashlib
import json
import os
import re
import shutil
import statistics
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Iterator

import numpy as np

from slimebot.orchestrator.queue import QUEUE_FILENAME, JobQueue, JobRow
from slimebot.runlog.config_keys import read_toml
from slimebot.runlog.errors import UserInputError, closest

if TYPE_CHECKING:
    from slimebot.orchestrator.backend import Backend
    from slimebot.orchestrator.sweep import SweepJob

SEARCH_TABLES = ("search", "base", "space")
SEARCH_KEYS = ("name", "description", "trials", "sampler", "seed", "objective", "pruning")
PRUNING_KEYS = ("rule", "after_trials", "after_steps", "threshold")
SAMPLERS = ("random", "optuna")
OBJECTIVES = ("final", "best")
RULES = ("median", "threshold", "none")
DISTRIBUTIONS = ("log_uniform", "uniform", "int", "choice")
SEARCH_FILE = "search.toml"     # the copy of the search file in its folder
TRIAL_KEY = "trial:"            # the queue's meta keys of the trials: trial:000042
LOCK_FILE = "search.lock"       # held by the one driver of a search folder
_NAME_PATTERN = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._-]*$")
PRUNE_CHECK_S = 2.0             # a running trial's log is read at most this often


# ---- the search file ----------------------------------------------------------------------


@dataclass(frozen=True)
class Dimension:
    """One key of ``[space]``: a job key and the distribution its values are drawn from."""

    key: str
    kind: str               # one of DISTRIBUTIONS
    values: tuple           # (low, high), or the choices

    def sample(self, rng: np.random.Generator) -> Any:
        if self.kind == "choice":
            return self.values[int(rng.integers(len(self.values)))]
        low, high = self.values
        if self.kind == "int":
            return int(rng.integers(low, high + 1))
        if self.kind == "log_uniform":
            return float(np.exp(rng.uniform(np.log(low), np.log(high))))
        return float(rng.uniform(low, high))

    def extremes(self) -> tuple:
        """The values whose validation covers every value the dimension can give."""
        return self.values

    def optuna_distribution(self) -> Any:
        import optuna

        if self.kind == "choice":
            return optuna.distributions.CategoricalDistribution(list(self.values))
        if self.kind == "int":
            return optuna.distributions.IntDistribution(*self.values)
        low, high = self.values
        return optuna.distributions.FloatDistribution(low, high, log=self.kind == "log_uniform")


@dataclass(frozen=True)
class Pruning:
    rule: str = "median"
    after_trials: int = 2
    after_steps: int = 0
    threshold: float = 0.0


@dataclass(frozen=True)
class SearchFile:
    """A validated search file."""

    name: str
    description: str
    source: Path
    trials: int
    sampler: str
    seed: int
    objective: str
    pruning: Pruning
    space: tuple[Dimension, ...]
    base: dict[str, Any] = field(repr=False)

    def trial_job(self, number: int, params: dict[str, Any]) -> SweepJob:
        """Trial ``number``'s job: ``[base]`` with ``params`` set, built and validated as a
        sweep's ``[[jobs]]`` entry (id ``trial0042-<hash of its config>``)."""
        from slimebot.orchestrator.sweep import parse_sweep  # imports the trainer's config (numba): only here

        data = {"sweep": {"name": self.name}, "base": self.base, "jobs": [{"name": f"trial{number:04d}"}]}
        return parse_sweep(data, source=self.source, overrides=params).jobs[0]

    def fingerprint(self) -> str:
        """What the trials' answers depend on: everything but ``trials``, name and description."""
        content = {"base": self.base, "space": [asdict(d) for d in self.space], "sampler": self.sampler,
                   "seed": self.seed, "objective": self.objective, "pruning": asdict(self.pruning)}
        return hashlib.sha1(json.dumps(content, sort_keys=True, default=str).encode()).hexdigest()[:12]


def read_search_file(path: Path | str) -> SearchFile:
    """Read and validate a search file (every dimension's extremes built into a job and
    validated by the job config's own checks). Raises ``UserInputError`` naming the file and
    the key, ``FileNotFoundError`` if there is no such file."""
    path = Path(path)
    return parse_search(read_toml(path, "search file"), source=path)


def parse_search(data: dict[str, Any], source: Path) -> SearchFile:
    _known(data, SEARCH_TABLES, source, "a search file has")
    header = _table(data, "search", source)
    _known(header, SEARCH_KEYS, source, "[search] takes")
    pruning_table = _table(header, "pruning", source, "[search.pruning]")
    _known(pruning_table, PRUNING_KEYS, source, "[search.pruning] takes")
    name = header.get("name", source.stem)
    if not isinstance(name, str) or not _NAME_PATTERN.match(name):
        raise UserInputError(f"{source}: [search] name = {name!r} must be a folder name (letters, digits, '.', '_', '-')")
    description = header.get("description", "")
    if not isinstance(description, str):
        raise UserInputError(f"{source}: [search] description must be a string, not {type(description).__name__}")
    pruning = Pruning(
        rule=_one_of(pruning_table, "rule", RULES, Pruning.rule, source, "[search.pruning]"),
        after_trials=_integer(pruning_table, "after_trials", Pruning.after_trials, 0, source, "[search.pruning]"),
        after_steps=_integer(pruning_table, "after_steps", Pruning.after_steps, 0, source, "[search.pruning]"),
        threshold=_number(pruning_table, "threshold", Pruning.threshold, source, "[search.pruning]"),
    )
    space = tuple(_dimension(key, spec, source) for key, spec in _table(data, "space", source).items())
    if not space:
        raise UserInputError(f"{source}: [space] is empty; give it at least one job key, e.g. "
                             "\"ppo.learning_rate\" = {log_uniform = [1e-4, 1e-2]}")
    search = SearchFile(
        name=name, description=description, source=source,
        trials=_integer(header, "trials", None, 1, source, "[search]"),
        sampler=_one_of(header, "sampler", SAMPLERS, "random", source, "[search]"),
        seed=_integer(header, "seed", 0, 0, source, "[search]"),
        objective=_one_of(header, "objective", OBJECTIVES, "final", source, "[search]"),
        pruning=pruning, space=space, base=_table(data, "base", source),
    )
    for dimension in space:  # the one validation: the job config's, at each end of each dimension
        for value in dimension.extremes():
            try:
                search.trial_job(0, {dimension.key: value})
            except UserInputError as err:
                # the job config's own words, without the sweep's "<file> with KEY=VALUE, job <id>: " before them
                words = str(err).split(", job ", 1)[-1].split(": ", 1)[-1]
                raise UserInputError(f"{source}: [space] {dimension.key} = {value!r}: {words}") from None
    if search.sampler == "optuna":
        _require_optuna(source)
    return search


def _dimension(key: str, spec: Any, source: Path) -> Dimension:
    where = f"{source}: [space] {key}"
    if key == "name" or not isinstance(spec, dict) or len(spec) != 1:
        raise UserInputError(f"{where} must be one distribution, e.g. {{log_uniform = [1e-4, 1e-2]}}, "
                             f"{{uniform = [a, b]}}, {{int = [a, b]}} or {{choice = [...]}}; got {spec!r}")
    ((kind, values),) = spec.items()
    if kind not in DISTRIBUTIONS:
        hint = closest(kind, DISTRIBUTIONS)
        raise UserInputError(f"{where}: unknown distribution {kind!r}{f' (did you mean {hint!r}?)' if hint else ''}; "
                             f"choose one of {list(DISTRIBUTIONS)}")
    if not isinstance(values, list) or not values:
        raise UserInputError(f"{where}: {kind} takes a list, not {values!r}")
    if kind == "choice":
        if not all(isinstance(v, (str, int, float, bool)) for v in values) or len(set(map(repr, values))) != len(values):
            raise UserInputError(f"{where}: choice takes distinct strings, numbers or booleans, not {values!r}")
        return Dimension(key, kind, tuple(values))
    numeric = (int,) if kind == "int" else (int, float)
    if len(values) != 2 or not all(isinstance(v, numeric) and not isinstance(v, bool) for v in values):
        raise UserInputError(f"{where}: {kind} takes [low, high] ({'integers' if kind == 'int' else 'numbers'}), "
                             f"not {values!r}")
    low, high = values
    if not low < high or (kind == "log_uniform" and low <= 0):
        raise UserInputError(f"{where}: {kind} needs low < high{' and low > 0' if kind == 'log_uniform' else ''}, "
                             f"got {values!r}")
    return Dimension(key, kind, (low, high) if kind == "int" else (float(low), float(high)))


def _known(table: dict[str, Any], allowed: tuple[str, ...], source: Path, what: str) -> None:
    for key in table:
        if key not in allowed:
            hint = closest(key, allowed)
            raise UserInputError(f"{source}: unknown key {key!r}{f' (did you mean {hint!r}?)' if hint else ''}; "
                                 f"{what} {list(allowed)}")


def _table(data: dict[str, Any], key: str, source: Path, name: str | None = None) -> dict[str, Any]:
    value = data.get(key, {})
    if not isinstance(value, dict):
        raise UserInputError(f"{source}: {name or f'[{key}]'} must be a table, not {value!r}")
    return value


def _one_of(table: dict[str, Any], key: str, choices: tuple[str, ...], default: str, source: Path, where: str) -> str:
    value = table.get(key, default)
    if value not in choices:
        raise UserInputError(f"{source}: {where} {key} = {value!r}; choose one of {list(choices)}")
    return value


def _integer(table: dict[str, Any], key: str, default: int | None, low: int, source: Path, where: str) -> int:
    value = table.get(key, default)
    if value is None:
        raise UserInputError(f"{source}: {where} needs {key} (an integer of at least {low})")
    if not isinstance(value, int) or isinstance(value, bool) or value < low:
        raise UserInputError(f"{source}: {where} {key} = {value!r} must be an integer of at least {low}")
    return value


def _number(table: dict[str, Any], key: str, default: float, source: Path, where: str) -> float:
    value = table.get(key, default)
    if not isinstance(value, (int, float)) or isinstance(value, bool):
        raise UserInputError(f"{source}: {where} {key} = {value!r} must be a number")
    return float(value)


def _require_optuna(source: Path) -> None:
    try:
        import optuna  # noqa: F401
    except ImportError:
        raise UserInputError(f"{source}: sampler = \"optuna\" needs optuna: pip install -c constraints.txt "
                             "-e \".[search]\" (or use sampler = \"random\")") from None


# ---- trials -------------------------------------------------------------------------------


@dataclass
class Trial:
    """One trial as the search folder records it (the queue's ``meta`` table, ``trial:NNNNNN``)."""

    number: int
    job_id: str
    params: dict[str, Any]
    config: dict[str, Any]                          # the job's resolved config, recorded before it is enqueued
    value: float | None = None                      # the objective, once told
    evals: dict[str, float] = field(default_factory=dict)  # step (as text: JSON keys) -> mean eval length
    pruned: dict[str, float] | None = None          # {"step", "length", "bar"} where it was pruned

    @property
    def meta_key(self) -> str:
        return f"{TRIAL_KEY}{self.number:06d}"


def load_trials(queue: JobQueue) -> list[Trial]:
    return [Trial(**record) for record in queue.meta_items(TRIAL_KEY).values()]


def trial_state(trial: Trial, row: JobRow | None) -> str:
    """``waiting`` (recorded, not yet started), ``running``, ``done``, ``pruned``, ``failed``, ``cancelled``."""
    if trial.pruned is not None:
        return "pruned"
    if row is None or row.state == "pending":
        return "waiting"
    return row.state


def read_evals(job_dir: Path, running: bool) -> dict[int, float]:
    """A job's evaluations from its log: step -> mean episode length (a running job's up to
    its last flushed chunk)."""
    from slimebot.results.loaders import load_job
    from slimebot.runlog.format import EVAL

    if not job_dir.is_dir():
        return {}
    table = load_job(job_dir, topics=[EVAL], include_open=running).tables.get(EVAL)
    if table is None or "step" not in table:  # none yet (an open segment's first chunk may hold no evaluation)
        return {}
    return {int(step): float(length) for step, length in zip(table["step"], table["mean_length"])}


def objective(evals: dict[int, float], kind: str) -> float | None:
    if not evals:
        return None
    return evals[max(evals)] if kind == "final" else max(evals.values())


def length_at(evals: dict[str, float], step: int) -> float | None:
    """A trial's evaluation length at ``step``: its last evaluation at or before it."""
    before = [int(s) for s in evals if int(s) <= step]
    return evals[str(max(before))] if before else None


def prune_bar(pruning: Pruning, step: int, completed: list[Trial]) -> float | None:
    """The length a trial's evaluation at ``step`` must reach, or ``None`` where nothing is pruned."""
    if pruning.rule == "none" or step <= 0 or step < pruning.after_steps:
        return None
    if pruning.rule == "threshold":
        return pruning.threshold
    lengths = [length for t in completed if (length := length_at(t.evals, step)) is not None]
    if len(lengths) < max(pruning.after_trials, 1):
        return None
    return float(statistics.median(lengths))


def suggest(search: SearchFile, number: int, told: list[tuple[Trial, str]]) -> dict[str, Any]:
    """Trial ``number``'s parameters: a function of the seed, the number and the trials told
    so far (``(trial, state)`` pairs: done, pruned or failed), so a resumed search asks again
    what it asked before."""
    if search.sampler == "random":
        rng = np.random.default_rng([search.seed, number])
        return {d.key: d.sample(rng) for d in search.space}
    import optuna

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    distributions = {d.key: d.optuna_distribution() for d in search.space}
    seed = int(np.random.SeedSequence([search.seed, number]).generate_state(1)[0])
    study = optuna.create_study(direction="maximize", sampler=optuna.samplers.TPESampler(seed=seed))
    states = {"done": optuna.trial.TrialState.COMPLETE, "pruned": optuna.trial.TrialState.PRUNED}
    for trial, state in told:
        study.add_trial(optuna.trial.create_trial(
            state=states.get(state, optuna.trial.TrialState.FAIL), value=trial.value if state == "done" else None,
            params=trial.params, distributions=distributions,
            intermediate_values={int(s): v for s, v in trial.evals.items()}))
    return study.ask(distributions).params


# ---- the driver ---------------------------------------------------------------------------


class SearchDriver:
    """Asks, records, enqueues, prunes and tells; called with the queue at every tick of the
    backend (and once before it starts). Keeps ``parallel`` trials in the queue at once."""

    def __init__(self, search: SearchFile, search_dir: Path, parallel: int):
        self.search, self.search_dir, self.parallel = search, search_dir, parallel
        self.trials: list[Trial] | None = None
        self._checked: dict[str, tuple[float, int]] = {}  # job id -> (when its log was read, its steps then)

    def __call__(self, queue: JobQueue) -> None:
        if self.trials is None:  # the first tick of this launch: every finished trial is told again from its log
            self.trials = load_trials(queue)
            for trial in self.trials:
                trial.value = None
        rows = {row.id: row for row in queue.jobs()}
        for trial in self.trials:
            row = rows.get(trial.job_id)
            if row is None:  # recorded, but the driver stopped before it reached the queue
                queue.add_jobs([(trial.job_id, trial.config)])
            elif trial.pruned is not None and row.state in ("pending", "running"):
                queue.cancel([trial.job_id])  # pruned, but the driver stopped before its cancel
            elif row.state == "done" and trial.value is None:
                self._tell(queue, trial)
            elif row.state == "running" and trial.pruned is None and self.search.pruning.rule != "none":
                last = self._checked.get(trial.job_id, (0.0, -1))
                if time.monotonic() - last[0] >= PRUNE_CHECK_S and (row.steps_done or 0) > last[1]:
                    self._checked[trial.job_id] = (time.monotonic(), row.steps_done or 0)
                    self._maybe_prune(queue, trial)
        rows = {row.id: row for row in queue.jobs()}
        in_queue = sum(trial_state(t, rows.get(t.job_id)) in ("waiting", "running") for t in self.trials)
        while len(self.trials) < self.search.trials and in_queue < self.parallel:
            self._ask(queue, rows)
            in_queue += 1

    def finished(self, queue: JobQueue) -> bool:
        rows = {row.id: row for row in queue.jobs()}
        return self.trials is not None and len(self.trials) >= self.search.trials and not any(
            trial_state(t, rows.get(t.job_id)) in ("waiting", "running") for t in self.trials)

    def _ask(self, queue: JobQueue, rows: dict[str, JobRow]) -> None:
        assert self.trials is not None
        told = [(t, state) for t in self.trials
                if (state := trial_state(t, rows.get(t.job_id))) in ("done", "pruned", "failed")]
        number = len(self.trials)
        params = suggest(self.search, number, told)
        job = self.search.trial_job(number, params)
        trial = Trial(number, job.id, params, job.config)
        queue.set_meta(trial.meta_key, asdict(trial))  # recorded first: a driver killed now re-enqueues it
        queue.add_jobs([(job.id, job.config)])
        self.trials.append(trial)

    def _tell(self, queue: JobQueue, trial: Trial) -> None:
        evals = read_evals(self.search_dir / trial.job_id, running=False)
        trial.evals = {str(step): length for step, length in sorted(evals.items())}
        trial.value = objective(evals, self.search.objective)
        queue.set_meta(trial.meta_key, asdict(trial))

    def _maybe_prune(self, queue: JobQueue, trial: Trial) -> None:
        assert self.trials is not None
        evals = read_evals(self.search_dir / trial.job_id, running=True)
        if not evals:
            return
        step = max(evals)
        completed = [t for t in self.trials if t.value is not None]
        bar = prune_bar(self.search.pruning, step, completed)
        if bar is None or evals[step] >= bar:
            return
        trial.evals = {str(s): length for s, length in sorted(evals.items())}
        trial.pruned = {"step": step, "length": evals[step], "bar": bar}
        queue.set_meta(trial.meta_key, asdict(trial))  # recorded first: pruned, not failed, whatever stops it
        queue.cancel([trial.job_id])


# ---- the folder: run and status -----------------------------------------------------------


def trial_table(search_dir: Path) -> tuple[list[dict[str, Any]], dict[str, Any] | None]:
    """Every trial's row (number, job id, state, objective, pruning, parameters) and the best
    done trial's (``None`` while none is done). A done trial not yet told (its driver was
    stopped) is read from its log."""
    with JobQueue(search_dir / QUEUE_FILENAME) as queue:
        trials, rows = load_trials(queue), {row.id: row for row in queue.jobs()}
        objective_kind = queue.meta("search", {}).get("objective", "final")
    table: list[dict[str, Any]] = []
    for trial in trials:
        row = rows.get(trial.job_id)
        state = trial_state(trial, row)
        value = trial.value
        if state == "done" and value is None:
            value = objective(read_evals(search_dir / trial.job_id, running=False), objective_kind)
        table.append({"trial": trial.number, "job_id": trial.job_id, "state": state, "objective": value,
                      "steps_done": (row.steps_done or 0) if row else 0, "pruned": trial.pruned,
                      "params": trial.params})
    done = [t for t in table if t["state"] == "done" and t["objective"] is not None]
    best = max(done, key=lambda t: t["objective"]) if done else None
    return table, best


def format_trials(search_dir: Path, table: list[dict[str, Any]], best: dict[str, Any] | None, trials: int | None) -> str:
    keys = list(table[0]["params"]) if table else []
    header = ("trial", "job", "state", "objective", "steps", *keys)
    rows = [(str(t["trial"]), t["job_id"], t["state"] + (f" at {t['pruned']['step']:,} ({t['pruned']['length']:.0f} < "
                                                           f"{t['pruned']['bar']:.0f})" if t["pruned"] else ""),
             "-" if t["objective"] is None else f"{t['objective']:.1f}", f"{t['steps_done']:,}",
             *(_value(t["params"].get(k)) for k in keys)) for t in table]
    widths = [max(len(r[i]) for r in [header, *rows]) for i in range(len(header))]
    lines = [f"search {search_dir.name} ({search_dir}): {len(table)}{f' of {trials}' if trials else ''} trials"]
    lines += ["  ".join(cell.ljust(w) for cell, w in zip(row, widths)).rstrip() for row in [header, *rows]]
    if best is None:
        lines.append("best: none yet (no trial is done)")
    else:
        lines.append(f"best: trial {best['trial']} (job {best['job_id']}), objective {best['objective']:.1f}")
        lines += [f"  {key} = {json.dumps(value)}" for key, value in best["params"].items()]
    return "\n".join(lines)


def _value(value: Any) -> str:
    return f"{value:.4g}" if isinstance(value, float) else str(value)


@contextlib.contextmanager
def _only_driver(search_dir: Path) -> Iterator[None]:
    """Hold the one driver's place of a search folder: an exclusive ``flock`` on its lock
    file, which the kernel releases however the driver ends."""
    with open(search_dir / LOCK_FILE, "a+") as lock:
        try:
            fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise UserInputError(f"another 'slimebot search run' drives {search_dir} now; wait for it "
                                 "(or stop it), then run this again") from None
        yield


def run_search(search: SearchFile, results: Path, backend: Backend, parallel: int,
               progress: bool = True) -> tuple[Path, bool]:
    """Run (or resume) a search to its last trial; its folder, and whether it was interrupted."""
    from slimebot.orchestrator.progress import LiveProgress

    search_dir = results.resolve() / search.name  # absolute: Dask workers elsewhere see the same path
    search_dir.mkdir(parents=True, exist_ok=True)
    db_path = search_dir / QUEUE_FILENAME
    with _only_driver(search_dir):
        with JobQueue(db_path, create=True) as queue:
            _check_folder(search, search_dir, queue)
        shutil.copyfile(search.source, search_dir / SEARCH_FILE)
        driver = SearchDriver(search, search_dir, parallel)
        live = LiveProgress(sys.stdout) if progress else None

        def tick(queue: JobQueue) -> None:
            driver(queue)
            if live is not None:
                live(queue)

        while True:
            with JobQueue(db_path) as queue:
                driver(queue)
                if driver.finished(queue):
                    if live is not None:
                        live.close(queue)
                    return search_dir, False
            if backend.run(db_path, search_dir, on_tick=tick):
                return search_dir, True


def _check_folder(search: SearchFile, search_dir: Path, queue: JobQueue) -> None:
    """A new folder becomes this search's; an existing one must be this search's, unchanged
    but for ``trials``."""
    recorded = queue.meta("search")
    if recorded is None:
        if queue.job_ids():
            raise UserInputError(f"{search_dir} holds a sweep, not a search: use another --results folder")
        queue.set_meta("search", {"name": search.name, "description": search.description,
                                  "fingerprint": search.fingerprint(), "objective": search.objective})
    elif recorded.get("fingerprint") != search.fingerprint():
        raise UserInputError(f"{search.source}: the search changed since {search_dir} was made (only trials may "
                             "change: a raised trials continues it); use another --results folder")


def find_searches(results: Path, name: str | None = None) -> Iterator[Path]:
    from slimebot.orchestrator.status import find_sweeps

    found = False
    for folder in find_sweeps(results, name):
        with JobQueue(folder / QUEUE_FILENAME) as queue:
            if queue.meta("search") is None:
                continue
        found = True
        yield folder
    if not found:
        raise FileNotFoundError(f"no search under {results} (a search folder is made by "
                                "'slimebot search run SEARCH.toml --results DIR')")


# ---- the command line ---------------------------------------------------------------------


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """``slimebot search run SEARCH.toml --results DIR [...]`` and ``slimebot search status --results DIR``."""
    from slimebot.orchestrator.sweep_cli import add_backend_arguments

    commands = parser.add_subparsers(dest="action", required=True, metavar="ACTION")
    run = commands.add_parser("run", help="run (or resume) a search: its trials as jobs of a queue")
    run.add_argument("search_file", type=Path, metavar="SEARCH.toml")
    run.add_argument("--results", type=Path, required=True, help="results folder; the search goes to DIR/<name>/")
    add_backend_arguments(run)
    run.add_argument("--parallel", type=int, default=None,
                     help="trials run at once (default: --workers, else the number of cores)")
    run.add_argument("--quiet", action="store_true", help="no live progress, only the final table")
    status = commands.add_parser("status", help="every trial's state and objective, and the best configuration")
    status.add_argument("--results", type=Path, required=True, help="a results folder, or one search's folder")
    status.add_argument("--search", default=None, help="only this search (a folder name under --results)")
    status.add_argument("--json", action="store_true", help="print the trials and the best as JSON")


def main(args: argparse.Namespace) -> int:
    if args.action == "run":
        return _run(args)
    listing = [(folder, *trial_table(folder)) for folder in find_searches(args.results, args.search)]
    if args.json:
        print(json.dumps([{"search": d.name, "trials": table, "best": best} for d, table, best in listing], indent=1))
    else:
        print("\n\n".join(format_trials(d, table, best, None) for d, table, best in listing))
    return 0


def _run(args: argparse.Namespace) -> int:
    from slimebot.orchestrator.sweep_cli import EXIT_FAILED, EXIT_INTERRUPTED, backend_from_args

    backend = backend_from_args(args)
    search = read_search_file(args.search_file)
    parallel = args.parallel or args.workers or os.cpu_count() or 1
    if parallel < 1:
        raise UserInputError(f"--parallel must be at least 1, got {parallel}")
    print(f"search {search.name}: {search.trials} trials ({search.sampler} sampler, {parallel} at once, "
          f"pruning {search.pruning.rule}), {backend.describe()}")
    search_dir, interrupted = run_search(search, args.results, backend, parallel, progress=not args.quiet)
    table, best = trial_table(search_dir)
    print(format_trials(search_dir, table, best, search.trials))
    if interrupted:
        print("interrupted: running trials were checkpointed; run the same command again to resume", file=sys.stderr)
        return EXIT_INTERRUPTED
    return EXIT_FAILED if any(t["state"] == "failed" for t in table) else 0
