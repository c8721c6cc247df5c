"""Per-job rates from log times, and the projection of the thesis's program onto N cores."""

import pytest

from slimebot.orchestrator.sweep import read_sweep_file
from slimebot.results.budget import job_rates, projection
from slimebot.results.projection import PROGRAMS, ProgramJob, pack, program_files, shipped_program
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
    steps = 20_000_000  # the thesis's stationary jobs: five depths (sweeps/thesis-stationary.toml)
    assert stationary["thesis jobs"] == 5 and stationary["steps per job"] == steps
    # only the measured experiment is projected: 5 jobs of 20M steps at 1e9 steps/s
    assert wall.set_index("cores").loc[2, "hours"] == pytest.approx(3 * steps / 1e9 / 3600)
    assert wall.set_index("cores").loc[16, "hours"] == pytest.approx(steps / 1e9 / 3600)


@pytest.mark.parametrize("name", sorted(PROGRAMS))
def test_a_shipped_program_read_as_written_is_the_program_the_sweeps_run(name):
    validated = [ProgramJob.of(job.config) for path in program_files(name) for job in read_sweep_file(path).jobs]
    assert shipped_program(name) == validated


def test_the_thesis_program_is_chapter_8_s():
    jobs = shipped_program("thesis")
    by_experiment = {(job.experiment, job.mode, job.steps) for job in jobs}
    assert len(jobs) == 129 and sum(job.steps for job in jobs) == 2_980_000_000
    assert by_experiment == {("stationary", "1v1", 20_000_000), ("incremental", "1v1", 20_000_000),
                             ("team-2d", "2v2", 40_000_000), ("team-3d", "2v2", 200_000_000)}


def test_without_the_program_s_sweep_files_the_report_says_so(tmp_path, monkeypatch):
    """An installed wheel carries no sweeps/: the report's budget section says why it is empty."""
    from slimebot.results import projection as projection_module
    from slimebot.results.budget import projection_markdown

    config = job_config(seed=0, stuck=True, total_steps=10_000, checkpoint_every=10_000)
    write_job(tmp_path / "depth0-seed0", config, scripted_run([1000] * 10))
    monkeypatch.setattr(projection_module, "SWEEPS_DIR", tmp_path / "no-sweeps")
    text = projection_markdown(load_sweep(tmp_path, workers=1))
    assert text.startswith("The thesis's program cannot be projected here") and "no-sweeps" in text
