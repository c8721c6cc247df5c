"""Sweep files: expansion, stable ids, the shipped sweeps, and bad input (a clear error,
nothing written)."""

from __future__ import annotations

from pathlib import Path

import pytest

from slimebot.orchestrator.cli import main as slimebot
from slimebot.orchestrator.sweep import read_sweep_file

SWEEPS = Path(__file__).resolve().parent.parent / "sweeps"

GOOD = """
[sweep]
name = "grid"
[base]
mode = "1v1"
total_steps = 4096
[base.curriculum]
eval_every = 4096
[grid]
"curriculum.delta" = [500, 1500]
curriculum.eta = [1.0, 4.0]
seed = [3]
[[jobs]]
name = "long"
total_steps = 8192
"""


def write(tmp_path: Path, text: str, name: str = "sweep.toml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def test_grid_and_explicit_jobs_expand_with_stable_readable_ids(tmp_path):
    sweep = read_sweep_file(write(tmp_path, GOOD))
    ids = sweep.job_ids
    assert [i.rsplit("-", 1)[0] for i in ids] == [
        "delta500-eta1-seed3", "delta500-eta4-seed3", "delta1500-eta1-seed3", "delta1500-eta4-seed3", "long"]
    assert read_sweep_file(write(tmp_path, GOOD, "again.toml")).job_ids == ids  # same file, same ids
    first = sweep.jobs[3].config
    assert (first["curriculum"]["delta"], first["curriculum"]["eta"], first["seed"], first["name"]) == (1500.0, 4.0, 3, ids[3])
    assert sweep.jobs[4].config["total_steps"] == 8192 and sweep.jobs[4].config["curriculum"]["delta"] == 1500.0
    longer = read_sweep_file(write(tmp_path, GOOD.replace("total_steps = 4096", "total_steps = 8192"), "longer.toml"))
    assert longer.job_ids == ids  # a budget is not in the id: a raised one continues the same jobs
    changed = read_sweep_file(write(tmp_path, GOOD.replace("eval_every = 4096", "eval_every = 2048"), "changed.toml"))
    assert set(changed.job_ids).isdisjoint(ids)  # any other change of a job's config is a new job


@pytest.mark.parametrize("name, jobs", [("thesis-stationary", 5), ("thesis-incremental", 120), ("thesis-team-2d", 2),
                                        ("thesis-team-3d", 2), ("smoke", None), ("demo", None)])
def test_shipped_sweeps_are_valid(name, jobs):
    sweep = read_sweep_file(SWEEPS / f"{name}.toml")
    assert sweep.name == name
    if jobs is not None:
        assert len(sweep.jobs) == jobs
    if name == "thesis-incremental":
        configs = [job.config for job in sweep.jobs]
        assert {c["total_steps"] for c in configs} == {20_000_000}
        assert {(c["curriculum"]["delta"], c["curriculum"]["eta"]) for c in configs} == {
            (d, e) for d in (500.0, 800.0, 1500.0, 2500.0) for e in (1.0, 4.0, 12.0)}
        assert sorted({c["seed"] for c in configs}) == list(range(10))
    if name == "smoke":
        assert {job.config["mode"] for job in sweep.jobs} == {"1v1", "2v2"}


BAD = [
    # (what, the sweep text, words the error must contain)
    ("unknown sweep table", GOOD + "\n[grids]\nseed = [1]\n", ["sweep.toml", "grids", "sweep file has"]),
    ("unknown [sweep] key", GOOD.replace('name = "grid"', 'name = "grid"\nworkers = 2'), ["workers", "allowed", "description"]),
    ("unknown base key", GOOD.replace("total_steps = 4096", "total_step = 4096"), ["total_step", "total_steps"]),
    ("wrong type", GOOD.replace("total_steps = 4096", 'total_steps = "many"'), ["total_steps", "integer"]),
    ("impossible value", GOOD.replace("curriculum.eta = [1.0, 4.0]", "curriculum.eta = [1.0, -4.0]"), ["curriculum.eta", "range"]),
    ("axis not a list", GOOD.replace("seed = [3]", "seed = 3"), ["[grid] seed", "list"]),
    ("empty axis", GOOD.replace("seed = [3]", "seed = []"), ["[grid] seed", "empty"]),
    ("unknown axis key", GOOD.replace("seed = [3]", '"curriculum.deltaa" = [3]'), ["curriculum.deltaa", "delta"]),
    ("bad choice", GOOD.replace('mode = "1v1"', 'mode = "3v3"'), ["mode", "'1v1', '2v2'"]),
    ("not TOML", "[sweep\n", ["not valid TOML"]),
]


@pytest.mark.parametrize("what, text, words", BAD, ids=[b[0] for b in BAD])
def test_bad_sweep_files_fail_clearly_and_write_nothing(tmp_path, capsys, what, text, words):
    path = write(tmp_path, text)
    results = tmp_path / "runs"
    assert slimebot(["sweep", "run", str(path), "--results", str(results), "--workers", "1"]) == 2
    error = capsys.readouterr().err
    assert error.count("\n") == 1 and "Traceback" not in error
    for word in [str(path), *words]:
        assert word in error, f"{what}: {word!r} not in {error!r}"
    assert not results.exists()


def test_bad_options_and_missing_folders(tmp_path, capsys):
    path = write(tmp_path, GOOD)
    assert slimebot(["sweep", "run", str(path), "--results", str(tmp_path / "r"), "--workers", "0"]) == 2
    assert "--workers must be at least 1" in capsys.readouterr().err
    assert slimebot(["sweep", "run", str(path), "--results", str(tmp_path / "r"), "--dask", "localhost"]) == 2
    assert "tcp://HOST:8786" in capsys.readouterr().err
    assert slimebot(["sweep", "run", str(path), "--results", str(tmp_path / "r"), "--dask", "tcp://127.0.0.1:1",
                     "--workers", "2"]) == 2
    assert "has its own" in capsys.readouterr().err
    scheduler_file = tmp_path / "scheduler.json"
    assert slimebot(["sweep", "run", str(path), "--results", str(tmp_path / "r"),
                     "--dask-scheduler-file", str(scheduler_file)]) == 2
    assert "no such file" in capsys.readouterr().err
    scheduler_file.write_text('{"address": "tcp://127.0.0.1:1"}')
    assert slimebot(["sweep", "run", str(path), "--results", str(tmp_path / "r"), "--dask", "local",
                     "--dask-scheduler-file", str(scheduler_file)]) == 2
    assert "not both" in capsys.readouterr().err
    assert slimebot(["sweep", "run", str(tmp_path / "nope.toml"), "--results", str(tmp_path / "r")]) == 2
    assert "nope.toml does not exist" in capsys.readouterr().err
    assert slimebot(["sweep", "status", "--results", str(tmp_path / "r")]) == 2
    assert "no sweep under" in capsys.readouterr().err
    assert not (tmp_path / "r").exists()


def test_sweep_run_takes_overrides_of_any_job_key(tmp_path, capsys):
    from test_orchestrator_run import tiny_sweep

    sweep = tiny_sweep(tmp_path, [0], total_steps=1_024)
    results = tmp_path / "runs"
    assert slimebot(["sweep", "run", str(sweep), "ppo.learning_rate=1e-3", "--results", str(results), "--quiet",
                     "--workers", "1"]) == 0
    (job,) = [p for p in (results / "tiny").iterdir() if p.name.startswith("seed0")]
    assert "learning_rate = 0.001" in (job / "job.toml").read_text()  # the job ran with it
    assert slimebot(["sweep", "run", str(sweep), "seed=3", "--results", str(results)]) == 2
    assert "seed is an axis of its [grid]" in capsys.readouterr().err


def test_a_near_miss_of_a_sweep_name_is_suggested(tmp_path, capsys):
    from slimebot.orchestrator.queue import JobQueue
    from slimebot.results.synthetic import job_config, job_id_of, simulate_incremental_run, write_job

    (tmp_path / "lr").mkdir()
    JobQueue(tmp_path / "lr" / "queue.sqlite", create=True).close()
    config = job_config(delta=500.0, eta=1.0, seed=0, total_steps=100_000, checkpoint_every=50_000, name="lr")
    write_job(tmp_path / "lr" / job_id_of(config), config, simulate_incremental_run(config))
    assert slimebot(["sweep", "status", "--results", str(tmp_path), "--sweep", "lrr"]) == 2
    assert "no sweep 'lrr' under" in (err := capsys.readouterr().err) and "(did you mean 'lr'?)" in err
    assert slimebot(["figures", "--results", str(tmp_path), "--sweep", "lrr", "--out", str(tmp_path / "f")]) == 2
    assert "(did you mean 'lr'?)" in capsys.readouterr().err
    assert slimebot(["sweep", "status", "--results", str(tmp_path), "--sweep", "other"]) == 2
    assert "did you mean" not in capsys.readouterr().err  # nothing near: no guess
