"""Results bundles: ``slimebot figures`` on a bundle gives what it gives on the logs, and the
bundles of a program's parts merge into one decision.

The logs are the committed fixture ``tests/fixtures/claims-smoke/`` (real jobs, 9.6M steps).
"""

from __future__ import annotations

import argparse
import filecmp
import json
import re
import shutil
from pathlib import Path

import pytest

from slimebot.results import bundle, cli, registry
from slimebot.results.claims import claims_json
from slimebot.results.loaders import load_sweep
from slimebot.runlog.errors import UserInputError

FIXTURE = Path(__file__).resolve().parent / "fixtures" / "claims-smoke"


def figures(*argv: str) -> None:
    parser = argparse.ArgumentParser()
    cli.add_arguments(parser)
    assert cli.main(parser.parse_args([*argv, "--format", "png", "--workers", "1", "--no-cache"])) == 0


def without_origin(report: str) -> str:
    """The report less what names where it was read from and when: its title, its first line, the parts."""
    report = re.sub(r"^# Figures of sweep .*\n", "", report)
    report = re.sub(r"^From .*: (\d+ job\(s\)); generated .*$", r"\1", report, flags=re.M)
    return re.sub(r"\n## The parts\n.*?(?=\n## )", "", report, flags=re.S)


def test_figures_on_a_bundle_give_the_report_claims_and_figures_of_the_logs(tmp_path):
    logs, from_bundle, made = tmp_path / "logs", tmp_path / "bundle", tmp_path / "claims-smoke.bundle.zip"
    figures("--results", str(FIXTURE), "--out", str(logs), "--bundle", str(made), "--part", "the-fixture")
    assert made.stat().st_size < 300_000           # 18,674 episodes, 96 evaluations and the configs: about 0.1 MB
    figures("--results", str(made), "--out", str(from_bundle))

    written = sorted(p.name for p in logs.iterdir() if p.is_file())
    assert written == sorted(p.name for p in from_bundle.iterdir() if p.is_file())
    assert sum(name.endswith(".png") for name in written) >= 9
    differ = [n for n in written if n != "report.md" and not filecmp.cmp(logs / n, from_bundle / n, shallow=False)]
    assert differ == []                            # claims.json, every table and every figure, byte for byte
    report = (from_bundle / "report.md").read_text()
    assert without_origin(report) == without_origin((logs / "report.md").read_text())
    assert report.startswith("# Figures of sweep `claims-smoke`")
    assert "| the-fixture | 6 | 2026-12-16 15:" in report   # the part, when its jobs logged, where they ran


def part(tmp_path: Path, name: str, jobs: list[str], registered: dict | None) -> Path:
    """Some of the fixture's jobs as a sweep folder of their own, bundled: one part of a program."""
    folder = tmp_path / name / "claims-smoke"
    for job in jobs:
        shutil.copytree(FIXTURE / job, folder / job)
    if registered is not None:
        (folder / registry.REGISTRATION).write_text(json.dumps(registered))
    return bundle.write_bundle(load_sweep(folder, workers=1), tmp_path / f"{name}{bundle.SUFFIX}", name, log=lambda _: None)


def test_the_bundles_of_a_program_s_parts_merge_into_one_decision(tmp_path):
    jobs = sorted(p.name for p in FIXTURE.iterdir() if p.is_dir())
    stationary, incremental = [j for j in jobs if j.startswith("stationary")], [j for j in jobs if j.startswith("incr")]
    whole = load_sweep(FIXTURE, workers=1)
    launch = registry.registration(registry.REPRO_V2, {j: int(whole.configs[j]["total_steps"]) for j in jobs}, "none")
    first = part(tmp_path, "part-1", stationary, dict(launch, plan={j: launch["plan"][j] for j in stationary}))
    second = part(tmp_path, "part-2", incremental, dict(launch, plan={j: launch["plan"][j] for j in incremental}))

    merged, registered, parts = bundle.open_results([first, second], workers=1)
    assert [p.name for p in parts] == ["part-1", "part-2"] and registered["plan"] == launch["plan"]
    assert sorted(merged.jobs["job_id"]) == jobs and merged.grid_keys == whole.grid_keys
    got, history = registry.decide_registered(merged, registered)
    expected, _ = registry.decide_registered(whole, launch)
    assert claims_json(got) == claims_json(expected)
    assert history[-1].startswith("- No extension")

    with pytest.raises(UserInputError, match="is in two bundles"):
        bundle.open_results([first, first])
    other = part(tmp_path, "part-3", incremental, registry.registration(registry.LATEST))
    with pytest.raises(UserInputError, match="registered under different claims"):
        bundle.open_results([first, other])
