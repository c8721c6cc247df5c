"""The table of eq. 6.4 from synthetic runs with known increments."""

import numpy as np
import pytest

from slimebot.results.figures import FigureOptions, experiment_runs
from slimebot.results.loaders import load_sweep
from slimebot.results.synthetic import job_config, scripted_run, write_job
from slimebot.results.stats import bootstrap_interval
from slimebot.results.table import heatmap_figure, job_times, summarize, table_markdown

BUDGET = 20_000


def _job(sweep, delta, eta, seed, full_at=None, play_at=None, close_last=True):
    """Episodes of 500 steps; the depth reaches 24 at ``full_at``; evaluations every 2000
    steps, of mean 3000 from ``play_at`` on (1000 before)."""
    increments = [(full_at, 24.0 - eta, 24.0)] if full_at else []
    evals = []
    for step in range(2000, BUDGET + 1, 2000):
        depth = 24.0 if full_at and step > full_at else 0.0
        evals.append((step, depth, 3000.0 if play_at and step >= play_at else 1000.0))
    config = job_config(delta=delta, eta=eta, seed=seed, total_steps=BUDGET, checkpoint_every=5000)
    write_job(sweep / f"d{delta}-e{eta}-s{seed}", config, scripted_run([500] * (BUDGET // 500), evals=evals,
                                                                        increments=increments), close_last=close_last)


@pytest.fixture(scope="module")
def times(tmp_path_factory):
    sweep = tmp_path_factory.mktemp("res") / "inc"
    _job(sweep, 500, 1, 0, full_at=5000, play_at=8000)
    _job(sweep, 500, 1, 1, full_at=7000, play_at=12000)
    _job(sweep, 500, 1, 2, full_at=9000)                      # full depth, never long episodes there
    _job(sweep, 500, 12, 0)                                   # censored: never full depth
    _job(sweep, 500, 12, 1, full_at=3000, play_at=4000)
    data = load_sweep(sweep, workers=1)
    (runs,) = experiment_runs(data, "incremental", FigureOptions())
    return job_times(runs, threshold=2500)


def test_times_per_job(times):
    by_job = times.set_index("job_id")
    assert by_job.loc["d500-e1-s0", "full_depth"] == 5000 and by_job.loc["d500-e1-s0", "long_play"] == 8000
    assert by_job.loc["d500-e1-s1", "long_play"] == 12000
    assert np.isnan(by_job.loc["d500-e1-s2", "long_play"]) and np.isnan(by_job.loc["d500-e12-s0", "full_depth"])
    # an evaluation at full depth is needed: the one at 4000 comes after the increment at 3000
    assert by_job.loc["d500-e12-s1", "long_play"] == 4000


def test_summary_mean_std_interval_and_censoring(times):
    full = summarize(times, "full_depth").set_index(["delta", "eta"])
    cell = full.loc[(500, 1)]
    assert cell["mean"] == 7000 and cell["std"] == pytest.approx(2000.0)
    assert 5000 <= cell["ci_low"] <= 7000 <= cell["ci_high"] <= 9000
    assert (cell["seeds"], cell["reached"], cell["censored"], cell["running"]) == (3, 3, 0, 0)
    censored = full.loc[(500, 12)]
    assert (censored["reached"], censored["censored"]) == (1, 1)
    assert censored["mean"] == 3000 and np.isnan(censored["std"])
    assert censored["mean_censored_at_budget"] == (3000 + BUDGET) / 2     # the lower bound counts it at the budget
    play = summarize(times, "long_play").set_index(["delta", "eta"]).loc[(500, 1)]
    assert (play["reached"], play["censored"], play["mean"]) == (2, 1, 10000)


def test_markdown_shows_censored_runs_as_more_than_the_budget(times):
    text = table_markdown(times, threshold=2500)
    rows = [line for line in text.splitlines() if line.startswith("| 500")]
    assert rows[0].startswith("| 500 | 1 | 3 | 7,000 \u00b1 2,000 [")
    assert "(2/3; 1 > 20,000)" in rows[0]
    assert "(1/2; 1 > 20,000)" in rows[1]


def test_heatmap_data(times):
    fig = heatmap_figure(times, 2500, "fig-eq6.4", "t")
    heat = fig.panels[0].heatmap
    assert heat.rows == ["500"] and heat.cols == ["1", "12"]
    assert heat.values[0].tolist() == [7000.0, (3000 + BUDGET) / 2]
    assert heat.text[0][1].startswith("3,000\n1/2")


def test_running_jobs_are_counted_apart_from_censored_ones(tmp_path):
    sweep = tmp_path / "inc"
    _job(sweep, 800, 4, 0, close_last=False)
    _job(sweep, 800, 4, 1, full_at=6000)
    data = load_sweep(sweep, workers=1)
    (runs,) = experiment_runs(data, "incremental", FigureOptions())
    cell = summarize(job_times(runs), "full_depth").iloc[0]
    assert (cell["reached"], cell["censored"], cell["running"]) == (1, 0, 1)
    assert "1 running" in table_markdown(job_times(runs), 2500)


def test_bootstrap_interval_is_reproducible_and_covers_the_mean():
    values = np.array([1.0, 2.0, 3.0, 10.0])
    low, high = bootstrap_interval(values)
    assert (low, high) == bootstrap_interval(values)
    assert low < values.mean() < high and low >= 1.0 and high <= 10.0
    assert bootstrap_interval(np.array([5.0])) == (5.0, 5.0)


def test_the_depth_0_leaving_curves_count_a_seed_that_never_left_as_censored(tmp_path):
    """Three stationary depth-0 seeds: one leaves random play at 4k and plays near-optimally at 8k,
    one leaves at 12k only, one never leaves (censored at its last step, 20k)."""
    from slimebot.results.survival import leaving_figure

    plan = {0: (4000, 8000), 1: (12000, None), 2: (None, None)}
    for seed, (leave, optimal) in plan.items():
        evals = [(s, 0.0, 3000.0 if optimal and s >= optimal else 1500.0 if leave and s >= leave else 450.0)
                 for s in range(2000, BUDGET + 1, 2000)]
        config = job_config(seed=seed, stuck=True, total_steps=BUDGET, checkpoint_every=5000)
        write_job(tmp_path / "st" / f"depth0-s{seed}", config, scripted_run([500] * (BUDGET // 500), evals=evals))
    (runs,) = experiment_runs(load_sweep(tmp_path / "st", workers=1), "stationary", FigureOptions())
    figure = leaving_figure(runs, {1000.0: "left random play", 2500.0: "near-optimal"})
    left, optimal = figure.panels[0].series
    assert left.label.startswith("left random play (an evaluation of 1000): median 12,000 (2/3)")
    assert optimal.label.endswith("median > 20,000 (1/3)")
    # the share not yet left: 1 until 4k, 2/3 until 12k, then 1/3 held to the last step
    assert np.interp([3999, 4001, 11999, 12001, 20000], left.x, left.y).round(3).tolist() == [1.0, 0.667, 0.667, 0.333, 0.333]
    assert left.x[-1] == BUDGET and optimal.y[-1] == pytest.approx(2 / 3)
