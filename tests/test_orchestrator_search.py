"""Searches (slimebot.orchestrator.search): the file's validation, the samplers, the pruning
rules, and tiny searches through real worker processes: trials recorded, the best
reported, a killed driver resumed without a lost or doubled trial, a pruned trial."""

from __future__ import annotations

import dataclasses
import json
import signal
import subprocess
import tomllib
from pathlib import Path

import pytest

from slimebot.orchestrator.queue import JobQueue
from slimebot.orchestrator.search import (Pruning, Trial, load_trials, parse_search, prune_bar, read_search_file,
                                          suggest)
from tests.test_orchestrator_run import HELD_AT, TINY, assert_logged_once, slimebot, wait_for

ROOT = Path(__file__).resolve().parent.parent
# the tiny sweep's base job, evaluated and checkpointed every rollout pair (an evaluation after
# step 0 is in a closed segment by HELD_AT)
TINY_BASE = (TINY[TINY.index("[base]"):TINY.index("[grid]")]
             .replace("checkpoint_every = 4096", "checkpoint_every = 2048").replace("eval_every = 8192", "eval_every = 2048"))
TINY_SEARCH = """
[search]
name = "tiny"
trials = {trials}
seed = 3
[search.pruning]
{pruning}
""" + TINY_BASE.replace("{", "{{").replace("}", "}}").replace("{{total_steps}}", "{total_steps}") + """
[space]
"ppo.learning_rate" = {{log_uniform = [1e-4, 1e-2]}}
"ppo.n_epochs" = {{int = [1, 2]}}
"ppo.batch_size" = {{choice = [128, 256]}}
"""


def tiny_search(tmp_path: Path, trials: int, pruning: str = 'rule = "none"', total_steps: int = 6144) -> Path:
    path = tmp_path / "tiny-search.toml"
    path.write_text(TINY_SEARCH.format(trials=trials, pruning=pruning, total_steps=total_steps))
    return path


def search_command(search_file: Path, results: Path, *options: str) -> list[str]:
    return slimebot("search", "run", str(search_file), "--results", str(results), "--workers", "1",
                    "--lease-seconds", "4", "--quiet", *options)


def search_status(results: Path) -> dict:
    out = subprocess.run(slimebot("search", "status", "--results", str(results), "--json"), capture_output=True,
                         text=True, check=True, cwd=ROOT).stdout
    (search,) = json.loads(out)
    return search


# ---- the file -------------------------------------------------------------------------------


@pytest.mark.parametrize("change, words", [
    (("[search]", "[search]\ntirals = 3"), "unknown key 'tirals' (did you mean 'trials'?)"),
    (('"ppo.n_epochs"', '"ppo.n_epoch"'), "[space] ppo.n_epoch = 1: key 'ppo.n_epoch' is unknown"),
    (("log_uniform", "log_unifrom"), "[space] ppo.learning_rate: unknown distribution 'log_unifrom'"),
    (("[1e-4, 1e-2]", "[0.0, 1e-2]"), "[space] ppo.learning_rate: log_uniform needs low < high and low > 0"),
    (("[1, 2]", "[0, 2]"), "[space] ppo.n_epochs = 0: key 'ppo.n_epochs' = 0 is out of range"),
    (('rule = "none"', 'rule = "mean"'), "[search.pruning] rule = 'mean'; choose one of"),
    (("trials = 2", "trials = 0"), "[search] trials = 0 must be an integer of at least 1"),
])
def test_a_bad_search_file_is_one_line_naming_the_key(tmp_path, change, words):
    path = tiny_search(tmp_path, trials=2)
    path.write_text(path.read_text().replace(*change, 1))
    with pytest.raises(ValueError) as error:
        read_search_file(path)
    message = str(error.value)
    assert words in message and "\n" not in message and message.startswith(str(path))


def test_the_random_sampler_asks_from_the_seed_and_the_trial_number_only(tmp_path):
    search = read_search_file(tiny_search(tmp_path, trials=2))
    first = [suggest(search, n, []) for n in range(8)]
    assert first == [suggest(search, n, []) for n in range(8)]  # a resumed search asks the same
    assert len({json.dumps(p) for p in first}) == 8
    for params in first:
        assert 1e-4 <= params["ppo.learning_rate"] <= 1e-2 and params["ppo.n_epochs"] in (1, 2)
        assert params["ppo.batch_size"] in (128, 256)
    assert first != [suggest(dataclasses.replace(search, seed=4), n, []) for n in range(8)]


def test_the_optuna_sampler_asks_the_same_again_from_the_trials_told(tmp_path):
    pytest.importorskip("optuna")
    search = dataclasses.replace(read_search_file(tiny_search(tmp_path, trials=2)), sampler="optuna")
    told = [(Trial(n, f"job{n}", suggest(search, n, []), {}, value=100.0 * n, evals={"0": 10.0, "2048": 100.0 * n}),
             "done") for n in range(3)]
    again = suggest(search, 3, told)
    assert again == suggest(search, 3, told) and set(again) == {d.key for d in search.space}
    assert 1e-4 <= again["ppo.learning_rate"] <= 1e-2


def test_the_median_rule_prunes_below_the_completed_trials_median_at_the_step():
    completed = [Trial(n, f"job{n}", {}, {}, value=1.0, evals={"0": 50.0, "2048": length, "4096": 2 * length})
                 for n, length in enumerate([100.0, 200.0, 400.0])]
    median = Pruning(rule="median", after_trials=3)
    assert prune_bar(median, 2048, completed) == 200.0
    assert prune_bar(median, 3000, completed) == 200.0   # each trial's last evaluation at or before the step
    assert prune_bar(median, 4096, completed) == 400.0
    assert prune_bar(median, 0, completed) is None       # the untrained policy's evaluation never prunes
    assert prune_bar(median, 2048, completed[:2]) is None  # too few completed trials
    assert prune_bar(dataclasses.replace(median, after_steps=4096), 2048, completed) is None
    assert prune_bar(Pruning(rule="threshold", threshold=300.0), 2048, []) == 300.0
    assert prune_bar(Pruning(rule="none"), 2048, completed) is None


# ---- through real workers ---------------------------------------------------------------------


def test_a_search_runs_its_trials_reports_the_best_and_a_killed_driver_resumes_losing_none(tmp_path):
    results, search_file = tmp_path / "runs", tiny_search(tmp_path, trials=3)
    search_dir, db = results / "tiny", results / "tiny" / "queue.sqlite"

    def trial_0_done_and_trial_1_asked() -> bool:
        if not db.exists():
            return False
        with JobQueue(db) as queue:
            trials = load_trials(queue)
            return len(trials) >= 2 and queue.job(trials[0].job_id).state == "done"

    driver = subprocess.Popen(search_command(search_file, results), cwd=ROOT, stdout=subprocess.PIPE,
                              stderr=subprocess.PIPE, text=True)
    try:
        wait_for(trial_0_done_and_trial_1_asked, timeout=180, what="trial 0 done and trial 1 asked")
    finally:
        driver.send_signal(signal.SIGKILL)  # the driver dies without a word; its worker stops (its parent is gone)
        driver.communicate(timeout=60)
    with JobQueue(db) as queue:
        first_job = load_trials(queue)[0].job_id

    again = subprocess.run(search_command(search_file, results), cwd=ROOT, capture_output=True, text=True, timeout=240)
    assert again.returncode == 0, again.stderr
    search = search_status(results)
    trials = search["trials"]
    assert [t["trial"] for t in trials] == [0, 1, 2] and len({t["job_id"] for t in trials}) == 3
    assert [t["state"] for t in trials] == ["done"] * 3
    assert sorted(p.name for p in search_dir.iterdir() if p.name.startswith("trial")) == sorted(t["job_id"] for t in trials)
    with JobQueue(db) as queue:
        assert queue.job(first_job).tries == 1  # finished before the kill: told again from its log, not rerun
        assert sum(row.state == "done" for row in queue.jobs()) == 3
    searched = read_search_file(search_file)
    for trial in trials:  # each trial's parameters are the sampler's and its job runs them, every step logged once
        assert trial["params"] == suggest(searched, trial["trial"], [])
        config = tomllib.loads((search_dir / trial["job_id"] / "job.toml").read_text())
        assert config["ppo"]["learning_rate"] == trial["params"]["ppo.learning_rate"]
        assert_logged_once(search_dir / trial["job_id"])
    best = max(trials, key=lambda t: t["objective"])
    assert search["best"]["job_id"] == best["job_id"]
    assert f"best: trial {best['trial']} (job {best['job_id']}), objective {best['objective']:.1f}" in again.stdout
    assert f"ppo.learning_rate = {json.dumps(best['params']['ppo.learning_rate'])}" in again.stdout
    # the objective is the job's last evaluation, as its log holds it
    evals = [r for r in _records(search_dir / best["job_id"]) if r.topic == "/eval"]
    assert best["objective"] == evals[-1].payload["mean_length"] and evals[-1].payload["step"] == 6144


def test_a_pruned_trial_is_stopped_and_recorded_pruned_not_failed(tmp_path, hold):
    # threshold 10,000: more than any episode lasts, so the first evaluation after step 0 prunes;
    # the job is held at HELD_AT (after its evaluation at 2,048 is in a closed segment) until it is stopped
    results = tmp_path / "runs"
    search_file = tiny_search(tmp_path, trials=1, pruning='rule = "threshold"\nthreshold = 10_000.0',
                              total_steps=12_288)
    done = subprocess.run(search_command(search_file, results), cwd=ROOT, capture_output=True, text=True, timeout=240,
                          env=hold.environment(HELD_AT))
    assert done.returncode == 0, done.stderr
    (trial,) = search_status(results)["trials"]
    assert trial["state"] == "pruned" and trial["pruned"]["bar"] == 10_000.0
    assert 0 < trial["pruned"]["step"] <= HELD_AT and trial["steps_done"] < 12_288
    assert "best: none yet" in done.stdout and "pruned at" in done.stdout
    with JobQueue(results / "tiny" / "queue.sqlite") as queue:
        assert queue.job(trial["job_id"]).state == "cancelled"  # stopped through the queue, checkpointed where it held
    assert list((results / "tiny" / trial["job_id"] / "checkpoints").glob(f"*{HELD_AT:012d}*"))
    again = subprocess.run(search_command(search_file, results), cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert again.returncode == 0 and search_status(results)["trials"] == [trial]  # finished: nothing reruns


def _records(job_dir: Path):
    from slimebot.runlog.format import read_log_dir

    return list(read_log_dir(job_dir / "log"))
