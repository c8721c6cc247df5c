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


def test_slimebot_figures_reports_the_axis(tmp_path):
    learning_rate_sweep(tmp_path / "runs")
    out = tmp_path / "figures"
    done = subprocess.run([sys.executable, "-m", "slimebot.orchestrator.cli", "figures", "--results", str(tmp_path / "runs"),
                           "--out", str(out), "--format", "png", "--workers", "1"],
                          capture_output=True, text=True, cwd=REPO, timeout=300)
    assert done.returncode == 0, done.stderr[-3000:]
    report = (out / "report.md").read_text()
    assert "## Swept keys the thesis figures do not cover" in report and "fig-axis-ppo.learning_rate.png" in report
    assert (out / "fig-axis-ppo.learning_rate.png").is_file()
    assert len(pd.read_csv(out / "table-axis-ppo.learning_rate.csv")) == 4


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
