"""Per-job rates from log times, and the projection of the thesis's program onto N cores."""

import pytest

from slimebot.results.budget import THESIS_PROGRAM, job_rates, pack, projection
from slimebot.results.loaders import load_sweep
from slimebot.results.synthetic import job_config, scripted_run, write_job


def test_pack_is_bounded_by_the_longest_job_and_by_the_total():
    assert pack([10.0, 1.0, 1.0, 1.0], 2) == 10.0          # the longest job alone
    assert pack([3.0] * 4, 2) == 6.0                       # the total over the cores
    assert pack([5.0, 4.0, 3.0, 3.0, 3.0], 2) == 10.0      # longest first: 5+3 and 4+3+3
    assert pack([], 4) == 0.0


def test_rates_come_from_the_log_times(tmp_path):
    # synthetic logs stamp each message at 1.7e18 ns + its step: one step per nanosecond
    for seed in range(2):
        config = job_config(seed=seed, stuck=True, total_steps=10_000, checkpoint_every=10_000)
        write_job(tmp_path / f"depth0-seed{seed}", config, scripted_run([1000] * 10))
    sweep = load_sweep(tmp_path, workers=1)
    rates = job_rates(sweep)
    assert len(rates) == 2 and rates["steps_per_s"].tolist() == pytest.approx([1e9, 1e9])
    per, wall = projection(sweep)
    stationary = per.set_index("experiment").loc["stationary"]
    assert stationary["jobs measured"] == 2
    jobs, steps = THESIS_PROGRAM["stationary"]
    # only the measured experiment is projected: 5 jobs of 20M steps at 1e9 steps/s
    assert wall.set_index("cores").loc[2, "hours"] == pytest.approx(3 * steps / 1e9 / 3600)
    assert wall.set_index("cores").loc[16, "hours"] == pytest.approx(steps / 1e9 / 3600)
