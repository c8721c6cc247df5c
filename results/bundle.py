"""Results bundles: a sweep's data in one file that ``slimebot figures`` reads as it reads the logs.

``slimebot figures --results DIR --bundle FILE`` (or :func:`write_bundle`) writes, from a sweep
folder, one zip file (``*.bundle.zip``) holding what every figure, table and claim reads:

- every record of the topics the figures read (:data:`slimebot.results.loaders.FIGURE_TOPICS`):
  each ``/eval``, ``/curriculum/increment``, ``/selfplay/champion`` and ``/eval/recall`` record,
  and the per-episode series (``/train/episode``) at one row per episode. That is the finest
  binning and the only one that gives the same outputs: the figures draw a rolling mean over
  the last 100 episodes at every episode's end and the claims read episode windows around each
  increment, so any coarser bin would move a curve or a verdict. Stored as columns (steps and
  times as differences, each compressed with LZMA): about 5 bytes an episode (the test
  fixture's 18,674 episodes and 96 evaluations take 0.11 MB);
- each job's config (``job.toml``), its first ``/job`` record (versions, host, CPU, floats), its
  segments, whether it finished and the problems its logs had;
- the sweep's ``claims-registered.json``;
- the final policies (``final/*.zip``) while they add up to at most ``--policies-mb``.

``slimebot figures --results FILE [FILE ...]`` reads bundles: the decoded tables are rebuilt
column by column, dtype by dtype, and joined by the loaders' own
:func:`~slimebot.results.loaders.assemble_sweep`, so the report, ``claims.json`` and the
figures are those the logs give. Several bundles are parts of one program, run on different
machines at different times: they merge into one sweep (:func:`open_results`) when they are
of one sweep name and one registration, and no job is in two of them.
"""

from __future__ import annotations

import datetime as dt
import io
import json
import platform
import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from slimebot.results.loaders import FIGURE_TOPICS, JobLog, Problem, ProblemKind, Sweep, assemble_sweep, load_sweep
from slimebot.runlog.errors import UserInputError
from slimebot.runlog.format import FINAL_DIR, JOB, LOG_DIR, closed_segments, read_segment

FORMAT = 1
MANIFEST = "bundle.json"
SUFFIX = ".bundle.zip"
REGISTRATION = "claims-registered.json"    # as slimebot.results.registry names it (that module imports this one)
DIFFERENCED = ("step", "log_time_ns", "episode")   # increasing integer columns: stored as differences
DEFAULT_POLICIES_MB = 10.0


@dataclass
class Part:
    """One bundle's origin: a part of a program, where and when it ran."""

    name: str
    bundled_at: str
    bundled_on: str
    jobs: list[str]
    machines: str       # each host and CPU the jobs' /job records name, with the job count


def is_bundle(path: Path) -> bool:
    return path.is_file() and zipfile.is_zipfile(path) and MANIFEST in zipfile.ZipFile(path).namelist()


# ----------------------------------------------------------------------------- writing

def job_logs(sweep: Sweep) -> list[JobLog]:
    """The sweep split back into its jobs' decoded logs (the form :func:`assemble_sweep` joins)."""
    grid = ["job_id", *sweep.grid_keys]
    jobs = sweep.jobs.set_index("job_id")
    logs = []
    for job in sweep.jobs["job_id"]:
        tables = {topic: sweep.job_topic(topic, job).drop(columns=grid).reset_index(drop=True)
                  for topic in sweep.loaded if job in sweep.spans.get(topic, {})}
        problems = [p for p in sweep.problems if job in p.path.parts]
        logs.append(JobLog(job, sweep.path / job, sweep.configs[job], list(range(1, int(jobs.loc[job, "segments"]) + 1)),
                           tables, bool(jobs.loc[job, "finished"]), problems))
    return logs


def _job_record(job_dir: Path) -> dict | None:
    """The job's first ``/job`` record, without the config (job.toml has it)."""
    for path in closed_segments(job_dir / LOG_DIR):
        try:
            found = read_segment(path, [JOB])
        except Exception:   # a damaged first segment: the next one's record
            continue
        if JOB in found:
            return {k: v for k, v in found[JOB].payloads[0].items() if k != "config"}
    return None


def _encode(column: np.ndarray, name: str) -> tuple[np.ndarray, str]:
    if name in DIFFERENCED and column.dtype.kind == "i" and len(column):
        return np.diff(column, prepend=np.zeros(1, column.dtype)), "diff"
    return column, "plain"


def _decode(stored: np.ndarray, encoding: str) -> np.ndarray:
    return np.cumsum(stored, dtype=stored.dtype) if encoding == "diff" else stored


def _array_bytes(array: np.ndarray) -> bytes:
    buffer = io.BytesIO()
    np.save(buffer, array, allow_pickle=False)
    return buffer.getvalue()


def write_bundle(sweep: Sweep, out: Path | str, part: str = "", policies_mb: float = DEFAULT_POLICIES_MB,
                 log=print) -> Path:
    """Bundle a sweep loaded from its folder (:func:`~slimebot.results.loaders.load_sweep`, the
    figures' topics) into ``out``; returns its path."""
    sweep_dir, out = sweep.path, Path(out)
    if not sweep_dir.is_dir():
        raise UserInputError(f"{sweep_dir} is not a sweep folder: a bundle is made from a sweep's logs")
    out.parent.mkdir(parents=True, exist_ok=True)
    columns: dict[tuple[str, str, str], list[np.ndarray]] = {}   # (topic, column, dtype) -> each job's values
    manifest_jobs = []
    budget = int(policies_mb * 1e6)
    policies: list[tuple[str, Path]] = []
    for log_ in job_logs(sweep):
        tables = {}
        for topic, table in log_.tables.items():
            described, objects = [], {}
            for name in table.columns:
                values = table[name].to_numpy()
                if values.dtype == object:
                    objects[name] = [_plain(v) for v in values]
                    described.append([name, "object", "json"])
                    continue
                stored, encoding = _encode(values, name)
                columns.setdefault((topic, name, values.dtype.str), []).append(stored)
                described.append([name, values.dtype.str, encoding])
            tables[topic] = {"rows": len(table), "columns": described, "objects": objects}
        for model in sorted((sweep_dir / log_.job_id / FINAL_DIR).glob("*.zip")):
            if model.stat().st_size <= budget:
                budget -= model.stat().st_size
                policies.append((log_.job_id, model))
        manifest_jobs.append({"id": log_.job_id, "config": log_.config, "segments": log_.segments,
                              "finished": log_.finished, "job_record": _job_record(sweep_dir / log_.job_id),
                              "problems": [_problem_dict(p) for p in log_.problems], "tables": tables})
    registration = sweep_dir / REGISTRATION
    index = [[topic, name, dtype] for topic, name, dtype in columns]
    manifest = {"format": FORMAT, "sweep": sweep.name, "topics": list(sweep.loaded), "arrays": index,
                "part": {"name": part or sweep.name, "bundled_at": dt.datetime.now(dt.timezone.utc).isoformat(timespec="seconds"),
                         "bundled_on": platform.node() or "unknown", "source": str(sweep_dir.resolve())},
                "registration": json.loads(registration.read_text()) if registration.is_file() else None,
                "jobs": manifest_jobs, "policies": [f"{job}/{model.name}" for job, model in policies]}
    partial = out.with_name(out.name + ".part")
    with zipfile.ZipFile(partial, "w", compression=zipfile.ZIP_LZMA) as zf:
        zf.writestr(MANIFEST, json.dumps(manifest, allow_nan=True))
        for i, key in enumerate(columns):
            zf.writestr(f"arrays/{i:05d}.npy", _array_bytes(np.concatenate(columns[key])))
        for job, model in policies:
            zf.write(model, f"policies/{job}/{model.name}", compress_type=zipfile.ZIP_STORED)
    partial.replace(out)
    left = len([m for j in sweep.jobs["job_id"] for m in (sweep_dir / j / FINAL_DIR).glob("*.zip")]) - len(policies)
    log(f"bundle {out}: {len(manifest_jobs)} job(s), {sum(len(sweep.tables.get(t, ())) for t in sweep.loaded):,} records, "
        f"{len(policies)} final policies" + (f" ({left} left out: over --policies-mb {policies_mb:g})" if left else "")
        + f", {out.stat().st_size / 1e6:.2f} MB")
    return out


def _plain(value):
    """A value of an object column as JSON keeps it (numpy numbers as Python's)."""
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    return value


def _problem_dict(problem: Problem) -> dict:
    return {"kind": problem.kind.value, "path": str(problem.path), "detail": problem.detail,
            "segments": list(problem.segments)}


# ----------------------------------------------------------------------------- reading

def read_bundle(path: Path | str) -> tuple[dict, list[JobLog]]:
    """A bundle's manifest and its jobs' decoded logs, as :func:`slimebot.results.loaders.load_job` gives them."""
    path = Path(path)
    try:
        zf = zipfile.ZipFile(path)
        manifest = json.loads(zf.read(MANIFEST))
    except (OSError, zipfile.BadZipFile, KeyError, json.JSONDecodeError) as err:
        raise UserInputError(f"{path} is not a results bundle ({err}); make one with slimebot figures --bundle") from None
    if manifest.get("format") != FORMAT:
        raise UserInputError(f"{path}: bundle format {manifest.get('format')!r}; this slimebot reads format {FORMAT}")
    arrays = {tuple(key): np.load(io.BytesIO(zf.read(f"arrays/{i:05d}.npy")), allow_pickle=False)
              for i, key in enumerate(manifest["arrays"])}
    taken = {key: 0 for key in arrays}
    logs = []
    for job in manifest["jobs"]:
        tables = {}
        for topic, described in job["tables"].items():
            n, data = described["rows"], {}
            for name, dtype, encoding in described["columns"]:
                if encoding == "json":
                    column = np.empty(n, dtype=object)
                    for i, value in enumerate(described["objects"][name]):
                        column[i] = value
                else:
                    key = (topic, name, dtype)
                    column = _decode(arrays[key][taken[key]:taken[key] + n], encoding)
                    taken[key] += n
                data[name] = column
            tables[topic] = pd.DataFrame(data)
        problems = [Problem(ProblemKind(p["kind"]), Path(p["path"]), p["detail"], tuple(p["segments"]))
                    for p in job["problems"]]
        logs.append(JobLog(job["id"], Path(manifest["part"]["source"]) / job["id"], job["config"], job["segments"],
                           tables, job["finished"], problems))
    return manifest, logs


def open_results(paths: list[Path], workers: int | None = None, cache_dir: Path | None = None,
                 ) -> tuple[Sweep, dict | None, list[Part]]:
    """One sweep from bundles (merged: parts of one program) or from one sweep folder, with its
    registration and, for bundles, each part's origin."""
    if len(paths) == 1 and Path(paths[0]).is_dir():
        from slimebot.results import registry

        return load_sweep(paths[0], workers=workers, cache_dir=cache_dir), registry.load(paths[0]), []
    not_bundles = [str(p) for p in paths if not is_bundle(Path(p))]
    if not_bundles:
        raise UserInputError(f"{', '.join(not_bundles)}: not a results bundle; --results takes one sweep folder, "
                             f"or one or more bundles ({SUFFIX}) of one program")
    read = [(Path(p), *read_bundle(p)) for p in paths]
    names = {m["sweep"] for _, m, _ in read}
    if len(names) > 1:
        raise UserInputError(f"the bundles are of different sweeps ({', '.join(sorted(names))}): merge only the parts "
                             "of one program")
    registration = merged_registration([(p, m["registration"]) for p, m, _ in read])
    logs, seen, parts = [], {}, []
    for path, manifest, job_logs_ in read:
        for log_ in job_logs_:
            if log_.job_id in seen:
                raise UserInputError(f"job {log_.job_id} is in two bundles ({seen[log_.job_id]} and {path}): a job runs "
                                     "in one part only; bundle each part's jobs once")
            seen[log_.job_id] = path
            logs.append(log_)
        parts.append(Part(manifest["part"]["name"], manifest["part"]["bundled_at"], manifest["part"]["bundled_on"],
                          [j["id"] for j in manifest["jobs"]], _machines(manifest)))
    sweep = assemble_sweep(read[0][0], logs, read[0][1]["topics"])
    sweep.name = names.pop()   # the sweep's, not the file's
    return sweep, registration, parts


def merged_registration(registrations: list[tuple[Path, dict | None]]) -> dict | None:
    """The parts' one registration: the same digest in every part (their plans joined), else an error
    naming the parts that differ."""
    digests = {(r or {}).get("digest") for _, r in registrations}
    if len(digests) > 1:
        shown = ", ".join(f"{p.name}: {(r or {}).get('digest', 'none')}" for p, r in registrations)
        raise UserInputError(f"the bundles were registered under different claims ({shown}); parts of one program "
                             "share one registration")
    first = registrations[0][1]
    if first is None:
        return None
    merged = dict(first, plan={})
    for _, r in registrations:
        merged["plan"].update(r.get("plan") or {})
    return merged


def _machines(manifest: dict) -> str:
    """Where a part's jobs ran: each host and CPU their /job records name, with the job count."""
    seen: dict[str, int] = {}
    for job in manifest["jobs"]:
        wall = (job.get("job_record") or {}).get("wall", {})
        where = f"{wall.get('host', '?')} ({wall.get('floats', {}).get('cpu', 'CPU not recorded')})"
        seen[where] = seen.get(where, 0) + 1
    return "; ".join(f"{where}: {n} job(s)" for where, n in seen.items())


def truncated(sweep: Sweep, budgets: dict[str, int], dropped: set[str] = frozenset()) -> Sweep:
    """The sweep as it was when each job of ``budgets`` stood at that budget (its later records
    left out, its ``total_steps`` set back) and without the ``dropped`` jobs: the data without an
    extension."""
    logs = []
    for log_ in job_logs(sweep):
        if log_.job_id in dropped:
            continue
        if log_.job_id in budgets:
            cut = budgets[log_.job_id]
            log_.tables = {t: table[table["step"] <= cut].reset_index(drop=True) if "step" in table else table
                           for t, table in log_.tables.items()}
            log_.config = dict(log_.config, total_steps=cut)
            log_.finished = True
        logs.append(log_)
    return assemble_sweep(sweep.path, logs, list(sweep.loaded))


def describe_parts(parts: list[Part], sweep: Sweep) -> str:
    """The report's lines on the parts: which jobs each holds, when its jobs logged, on which machines."""
    lines = ["| part | jobs | first and last record (UTC) | bundled | machines (the jobs' /job records) |",
             "|---|---:|---|---|---|"]
    for part in parts:
        times = [sweep.job_topic(t, j)["log_time_ns"] for t in sweep.loaded for j in part.jobs if j in sweep.spans.get(t, {})]
        stamps = pd.concat(times) if times else pd.Series(dtype="int64")
        when = (f"{_utc(stamps.min())} to {_utc(stamps.max())}" if len(stamps) else "no records")
        lines.append(f"| {part.name} | {len(part.jobs)} | {when} | {part.bundled_at} on {part.bundled_on} | "
                     f"{part.machines} |")
    return "\n".join(lines)


def _utc(ns) -> str:
    return dt.datetime.fromtimestamp(int(ns) / 1e9, dt.timezone.utc).strftime("%Y-%m-%d %H:%M")
