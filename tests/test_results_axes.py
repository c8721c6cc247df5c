"""Any swept key gets its comparison: a grid over ``ppo.learning_rate`` gives one figure with
a curve per rate (mean and band over seeds) and a table of final figures per rate; the
thesis's own axes, and keys that follow from them or from the seed, get none."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pandas as pd

from slimebot.orchestrator.sweep import read_sweep_file
from slimebot.results.axes import axis_figure, axis_keys, axis_table
from slimebot.results.loaders import load_sweep
from slimebot.results.synthetic import job_config, job_id_of, simulate_incremental_run, write_job

REPO = Path(__file__).resolve().parents[1]
RATES = (3e-4, 1e-3)


def learning_rate_sweep(root: Path) -> Path:
    """Two rates x two seeds x two deltas of short synthetic incremental runs."""
    for delta in (500.0, 800.0):
        for rate in RATES:
            for seed in (0, 1):
                config = job_config(delta=delta, seed=seed, total_steps=400_000, checkpoint_every=200_000,
                                    name=f"lr{rate:g}-delta{delta:g}-seed{seed}")  # as a sweep names its jobs
                config["ppo"]["learning_rate"] = rate
                write_job(root / "lr" / f"{job_id_of(config)}-lr{rate:g}", config, simulate_incremental_run(config))
    return root / "lr"


def test_a_learning_rate_grid_gets_a_figure_and_a_table_per_value(tmp_path):
    sweep = load_sweep(learning_rate_sweep(tmp_path), workers=1)
    assert axis_keys(sweep) == ["ppo.learning_rate"]
    figure = axis_figure(sweep, "ppo.learning_rate")
    assert figure.stem == "fig-axis-ppo.learning_rate" and len(figure.panels) == 2  # one per delta
    for panel in figure.panels:
        assert [s.label.split(" (")[0] for s in panel.series] == [f"ppo.learning_rate = {r:g}" for r in RATES]
        assert all(s.band is not None and s.band_label and "mean of 2 seeds" in s.label for s in panel.series)
    table = axis_table(sweep, "ppo.learning_rate")
    assert list(table["ppo.learning_rate"]) == [*RATES, *RATES] and set(table["seeds"]) == {2}
    one = table.iloc[0]
    jobs = [j for j, c in sweep.configs.items()
            if c["ppo"]["learning_rate"] == RATES[0] and c["curriculum"]["delta"] == 500.0]
    lengths = [sweep.job_topic("/train/episode", j)["length"].iloc[-100:].mean() for j in jobs]
    assert np.isclose(one["length_mean"], np.mean(lengths)) and np.isclose(one["length_std"], np.std(lengths, ddof=1))


def figures(results: Path, out: Path, *options: str) -> subprocess.CompletedProcess:
    done = subprocess.run([sys.executable, "-m", "slimebot.orchestrator.cli", "figures", "--results", str(results),
                           "--out", str(out), "--format", "png", "--workers", "1", *options],
                          capture_output=True, text=True, cwd=REPO, timeout=300)
    assert done.returncode == 0, done.stderr[-3000:]
    return done


def test_slimebot_figures_on_a_sweep_of_its_own_leads_with_what_it_varies(tmp_path):
    learning_rate_sweep(tmp_path / "runs")
    out = tmp_path / "figures"
    done = figures(tmp_path / "runs", out)
    assert "figure fig-axis-ppo.learning_rate: fig-axis-ppo.learning_rate.png" in done.stdout  # the output lists it
    assert "table  table-axis-ppo.learning_rate.md, .csv" in done.stdout
    report = (out / "report.md").read_text()
    headings = [line for line in report.splitlines() if line.startswith("## ")]
    assert headings[0] == "## What this sweep varies" and "fig-axis-ppo.learning_rate.png" in report
    assert "95% bootstrap interval of the mean over seeds" in report  # the band the figure draws, named
    assert headings[1].startswith("## The thesis's claims")  # only those it decides, the rest in one line
    assert "claims need data this sweep does not hold" in report and "## What this budget cannot decide" not in report
    assert (out / "fig-axis-ppo.learning_rate.png").is_file()
    assert len(pd.read_csv(out / "table-axis-ppo.learning_rate.csv")) == 4
    # the thesis's figures per learning rate only when asked
    assert not list(out.glob("fig-8.*_ppo.learning_rate*")) and "drawn only with --per-value-figures" in report
    assert not list(out.glob("*eq6.4*learning_rate*")) and not list(out.glob("*-km*learning_rate*"))  # nor its tables
    asked = figures(tmp_path / "runs", tmp_path / "asked", "--per-value-figures")
    assert list((tmp_path / "asked").glob("fig-8.*_ppo.learning_rate-0.001.png"))
    assert "figure fig-8.09_ppo.learning_rate-0.001" in asked.stdout
    assert "## The thesis's figures per value" in (tmp_path / "asked" / "report.md").read_text()


def test_the_axis_table_reads_each_job_at_its_end(tmp_path):
    from slimebot.results.jobfacts import final_depth

    sweep_dir = learning_rate_sweep(tmp_path)
    job = sorted(p for p in sweep_dir.iterdir() if p.is_dir())[0]
    (job / "checkpoints").mkdir()
    (job / "checkpoints" / "ckpt-000000409600.pt").write_bytes(b"")  # the job's end: its last checkpoint
    sweep = load_sweep(sweep_dir, workers=1)
    table = axis_table(sweep, "ppo.learning_rate")
    rate, delta = sweep.configs[job.name]["ppo"]["learning_rate"], sweep.configs[job.name]["curriculum"]["delta"]
    panel = [j for j, c in sweep.configs.items() if c["ppo"]["learning_rate"] == rate and c["curriculum"]["delta"] == delta]
    row = table[(table["ppo.learning_rate"] == rate) & table["panel"].str.contains(f"{delta:g}")].iloc[0]
    steps = [409_600 if j == job.name else int(sweep.jobs.set_index("job_id")["steps_done"][j]) for j in panel]
    assert row["steps_done_mean"] == np.mean(steps)
    depths = [final_depth(sweep.job_topic("/curriculum/increment", j), 0.0) for j in panel]
    assert row["depth_mean"] == np.mean(depths)  # the depth each ended at, not its last episode's


def test_the_shipped_sweeps_axes_are_only_their_own_keys():
    """The thesis's sweeps vary only its axes (and a 2v2 job's own defaults follow its
    mode); the learning check's grid over the action space is an axis."""
    expected = {"smoke": [], "thesis-incremental": [], "thesis-stationary": [], "thesis-team-2d": [], "repro": [],
                "learncheck-fast": ["env.action_space"], "learncheck-recipe": ["ppo.preset"]}
    for name, axes in expected.items():
        sweep = read_sweep_file(REPO / "sweeps" / f"{name}.toml")
        fake = SimpleNamespace(configs={j.id: j.config for j in sweep.jobs},
                               jobs=pd.DataFrame({"job_id": [j.id for j in sweep.jobs]}))
        assert axis_keys(fake) == axes, name
