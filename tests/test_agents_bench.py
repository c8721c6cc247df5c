"""``slimebot bench train --json`` runs the real trainer and prints the documented figures (not timed)."""

from __future__ import annotations

import argparse
import json

import pytest

from slimebot.agents import bench


def test_bench_json_has_the_documented_shape(capsys, monkeypatch):
    real = bench.bench_preset
    monkeypatch.setattr(bench, "bench_preset", lambda mode, preset: real(mode, preset, min_steps=1))  # one rollout
    parser = argparse.ArgumentParser()
    bench.add_arguments(parser)
    assert bench.main(parser.parse_args(["--json", "--presets", "parallel", "--modes", "1v1", "2v2"])) == 0
    out = json.loads(capsys.readouterr().out)
    assert set(out) == {"1v1", "2v2"} and set(out["1v1"]) == set(out["2v2"]) == {"parallel"}  # by mode, then preset
    for figures, episodes in ((out["1v1"]["parallel"], 100), (out["2v2"]["parallel"], 30)):
        assert figures["n_games"] == 16 and figures["steps_per_rollout"] == 4096 and figures["eval_episodes"] == episodes
        assert figures["steps_per_s"] > 0 and 0 < figures["steps_per_s_with_eval"] < figures["steps_per_s"]
        assert figures["eval_mean_length"] > 0


def test_baseline_comparison_alternates_the_trees_and_reports_median_ratios(capsys, monkeypatch, tmp_path):
    """--baseline-source: each case run by the baseline, then this tree, repeatedly; ratios of the medians."""
    (tmp_path / "agents").mkdir()
    (tmp_path / "agents" / "bench.py").write_text("")
    calls = []
    rates = {"baseline": iter([10.0, 30.0, 20.0, 1.0, 2.0, 3.0]), "new": iter([25.0, 35.0, 40.0, 3.0, 4.0, 5.0])}

    def fake_run(source, mode, preset):
        side = "baseline" if source == tmp_path.resolve() else "new"
        calls.append((side, mode))
        rate = next(rates[side])
        return {"steps_per_s": rate, "steps_per_s_with_eval": rate / 2}

    monkeypatch.setattr(bench, "run_in_source", fake_run)
    parser = argparse.ArgumentParser()
    bench.add_arguments(parser)
    args = parser.parse_args(["--json", "--presets", "fast", "--modes", "1v1", "2v2", "--repeats", "3",
                              "--baseline-source", str(tmp_path)])
    assert bench.main(args) == 0
    out = json.loads(capsys.readouterr().out)
    assert calls == [("baseline", "1v1"), ("new", "1v1")] * 3 + [("baseline", "2v2"), ("new", "2v2")] * 3
    assert out["cases"]["1v1 fast"]["ratio"]["steps_per_s"] == 35.0 / 20.0
    assert out["cases"]["2v2 fast"]["ratio"]["steps_per_s_with_eval"] == 4.0 / 2.0
    # the thesis program at the medians with evaluation: 1v1 10 (baseline) and 17.5 steps/s, 2v2 1 and 2
    old, new = out["projection"]["baseline"]["fast"], out["projection"]["new"]["fast"]
    assert old["core_hours"] == pytest.approx((2.5e9 / 10.0 + 0.48e9 / 1.0) / 3600, rel=0.01)
    assert new["core_hours"] == pytest.approx((2.5e9 / 17.5 + 0.48e9 / 2.0) / 3600, rel=0.01)
    assert old["core_hours"] / 2 <= old["wall_hours"] < old["core_hours"]


def test_baseline_comparison_with_trained_compares_the_late_case_last(capsys, monkeypatch, tmp_path):
    (tmp_path / "agents").mkdir()
    (tmp_path / "agents" / "bench.py").write_text("")
    calls = []

    def fake_run(source, mode, preset, trained=False):
        side = "baseline" if source == tmp_path.resolve() else "new"
        calls.append((side, mode, preset, trained))
        rate = {"baseline": 10.0, "new": 15.0}[side] * (0.5 if trained else 1.0)
        return {"steps_per_s": rate, "steps_per_s_with_eval": rate, "eval_s": 1.0, "share_of_depth0_with_eval": 0.5}

    monkeypatch.setattr(bench, "run_in_source", fake_run)
    parser = argparse.ArgumentParser()
    bench.add_arguments(parser)
    args = parser.parse_args(["--json", "--presets", "fast", "--modes", "1v1", "--trained", "--baseline-source", str(tmp_path)])
    assert bench.main(args) == 0
    out = json.loads(capsys.readouterr().out)
    assert calls == [("baseline", "1v1", "fast", False), ("new", "1v1", "fast", False)] * 2 + \
        [("baseline", "1v1", "fast", True), ("new", "1v1", "fast", True)] * 2
    late = out["cases"]["1v1 fast trained"]
    assert late["ratio"]["steps_per_s_with_eval"] == 1.5 and late["new"]["share_of_depth0_with_eval"] == [0.5, 0.5]


def test_figures_of_the_older_shape_read_by_mode_then_preset():
    """A saved file or an older --baseline-source tree: 1v1 presets at the top, 2v2 under "2v2"."""
    fast, slow = {"steps_per_s": 2.0}, {"steps_per_s": 1.0}
    by_mode = {"1v1": {"fast": fast}, "2v2": {"fast": slow}}
    assert bench.figures_by_mode({"fast": fast, "2v2": {"fast": slow}, "trained": slow}) == by_mode
    assert bench.figures_by_mode({**by_mode, "trained": slow}) == by_mode
    assert bench.figures_by_mode({"fast": fast}) == {"1v1": {"fast": fast}}
    assert bench.figures_by_mode({"2v2": {"fast": slow}}) == {"2v2": {"fast": slow}}  # the same in either shape


def test_projection_packs_the_thesis_program_onto_two_cores():
    projection = bench.project_thesis_program({"1v1": 20_000.0, "2v2": 10_000.0})
    assert projection["steps"] == 2_980_000_000 and projection["cores"] == 2
    assert projection["core_hours"] == pytest.approx((2.5e9 / 20_000 + 0.48e9 / 10_000) / 3600)
    assert projection["wall_hours"] == pytest.approx(projection["core_hours"] / 2, rel=0.01)


def test_the_trained_case_plays_the_committed_policy_at_depth_24_with_long_episodes():
    from slimebot.agents.bench import bench_late_training

    result = bench_late_training(rounds=1, min_steps=8_192)
    # the policy plays about 2,900-step rallies against itself; untrained play lasts about 400
    assert result["eval_mean_length"] > 1_500 and result["steps_per_s_with_eval"] > 0
    assert result["depth0"]["eval_mean_length"] < 1_000
    share = result["steps_per_s_with_eval"] / result["depth0"]["steps_per_s_with_eval"]
    assert result["shares"] == [share] and result["share_of_depth0_with_eval"] == share
