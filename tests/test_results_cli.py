"""``slimebot figures`` end to end: files, report, damaged logs, bad input, no torch."""

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from slimebot.orchestrator.cli import main
from slimebot.results.synthetic import job_config, scripted_run, write_job

REPO = Path(__file__).resolve().parents[1]


def _sweep(root: Path) -> Path:
    sweep = root / "results" / "mixed"
    for seed in range(3):
        config = job_config(delta=500, eta=1, seed=seed, total_steps=6000, checkpoint_every=2000)
        run = scripted_run([500 + 100 * seed] * (6000 // (500 + 100 * seed)), evals=[(3000, 0.0, 600.0), (6000, 1.0, 700.0)],
                           increments=[(3000, 0.0, 1.0)])
        write_job(sweep / f"delta500-eta1-seed{seed}", config, run)
    config = job_config(mode="2v2", reward="shaped", stuck=True, total_steps=3000, checkpoint_every=3000)
    write_job(sweep / "team", config, scripted_run([300] * 10, agents=2, contacts=np.ones((10, 2))))
    return sweep


def test_figures_command_writes_every_supported_figure_and_a_report(tmp_path, capsys):
    sweep = _sweep(tmp_path)
    damaged = sweep / "delta500-eta1-seed1" / "log" / "segment-00002.mcap"
    damaged.write_bytes(b"\x00" * 64 + damaged.read_bytes()[64:])
    out = tmp_path / "figs"
    # two workers: decoding and drawing both run in worker processes
    assert main(["figures", "--results", str(tmp_path / "results"), "--sweep", "mixed", "--out", str(out), "--workers", "2"]) == 0
    warned = capsys.readouterr().err
    assert "warning:" in warned and "segment-00002.mcap is unreadable" in warned

    for stem in ("fig-8.07", "fig-8.08", "fig-8.09", "fig-B.01", "fig-8.19", "fig-8.20"):
        assert (out / f"{stem}.png").stat().st_size > 5000 and (out / f"{stem}.pdf").stat().st_size > 1000
    assert (out / "table-eq6.4.md").is_file() and (out / "table-eq6.4.csv").is_file()
    report = (out / "report.md").read_text()
    assert "![fig-8.08](fig-8.08.png)" in report and "[PDF](fig-8.08.pdf)" in report
    assert "## Problems in the logs" in report and "delta500-eta1-seed1" in report
    assert "fig-8.02 (Fig. 8.2): needs stationary 1v1 jobs" in report
    assert "(#fig-808): Fig. 8.8: Incremental training, delta 500: one panel per eta" in report   # the table's words
    assert "| delta | eta | seeds |" in report
    # the damaged job is still in the figures, with what could be read
    assert "`delta500-eta1-seed1`" in report.split("## fig-8.08")[1].split("##")[0]


def test_several_sweeps_get_one_folder_each_and_an_index(tmp_path):
    _sweep(tmp_path)
    config = job_config(stuck=True, init_depth=0, total_steps=1000, checkpoint_every=1000)
    write_job(tmp_path / "results" / "stationary" / "depth0", config, scripted_run([500, 500]))
    out = tmp_path / "figs"
    assert main(["figures", "--results", str(tmp_path / "results"), "--out", str(out), "--format", "png", "--workers", "1"]) == 0
    assert (out / "stationary" / "fig-8.04.png").is_file() and not (out / "stationary" / "fig-8.04.pdf").exists()
    assert (out / "mixed" / "report.md").is_file()
    assert "[stationary](stationary/report.md)" in (out / "report.md").read_text()


@pytest.mark.parametrize("argv, message", [
    (["--results", "{tmp}/nowhere", "--out", "{tmp}/o"], "does not exist"),
    (["--results", "{tmp}/results", "--sweep", "other", "--out", "{tmp}/o"], "no sweep 'other'"),
    (["--results", "{tmp}/results", "--out", "{tmp}/o", "--format", "gif"], "--format"),
    (["--results", "{tmp}/results", "--out", "{tmp}/o", "--window", "0"], "window"),
])
def test_bad_input_is_one_clear_line(tmp_path, capsys, argv, message):
    _sweep(tmp_path)
    assert main(["figures", *[a.format(tmp=tmp_path) for a in argv]]) == 2
    assert message in capsys.readouterr().err


def test_figures_never_import_torch_or_the_trainer(tmp_path):
    _sweep(tmp_path)
    code = ("import sys; from slimebot.orchestrator.cli import main; "
            f"assert main(['figures', '--results', {str(tmp_path / 'results')!r}, '--out', {str(tmp_path / 'o')!r}, "
            "'--format', 'png', '--workers', '1']) == 0; "
            "bad = [m for m in sys.modules if m == 'torch' or m.startswith(('torch.', 'slimebot.agents', 'stable_baselines3'))]; "
            "assert not bad, bad")
    subprocess.run([sys.executable, "-c", code], cwd=REPO, check=True, capture_output=True)


def test_extra_report_sections_plug_in_with_their_own_flag(tmp_path, monkeypatch):
    from slimebot.results import cli
    from slimebot.results.report import ReportSection

    class Provider:
        def add_arguments(self, parser):
            parser.add_argument("--shout", action="store_true")

        def sections(self, args, sweep, out_dir):
            return [ReportSection("Shouting", f"{len(sweep.jobs)} JOBS")] if args.shout else []

    monkeypatch.setattr(cli, "SECTION_PROVIDERS", [Provider()])
    _sweep(tmp_path)
    out = tmp_path / "o"
    assert main(["figures", "--results", str(tmp_path / "results"), "--out", str(out), "--format", "png",
                 "--workers", "1", "--shout"]) == 0
    assert "## Shouting\n\n4 JOBS" in (out / "report.md").read_text()
