"""``slimebot bench train --json`` runs the real trainer and prints the documented figures (not timed)."""

from __future__ import annotations

import argparse
import json

from agents import bench


def test_bench_json_has_the_documented_shape(capsys, monkeypatch):
    real = bench.bench_preset
    monkeypatch.setattr(bench, "bench_preset", lambda mode, preset: real(mode, preset, min_steps=1))  # one rollout
    parser = argparse.ArgumentParser()
    bench.add_arguments(parser)
    assert bench.main(parser.parse_args(["--json", "--presets", "parallel", "--modes", "1v1", "2v2"])) == 0
    out = json.loads(capsys.readouterr().out)
    assert set(out) == {"parallel", "2v2"} and set(out["2v2"]) == {"parallel"}
    for figures, episodes in ((out["parallel"], 100), (out["2v2"]["parallel"], 30)):
        assert figures["n_games"] == 16 and figures["steps_per_rollout"] == 4096 and figures["eval_episodes"] == episodes
        assert figures["steps_per_s"] > 0 and 0 < figures["steps_per_s_with_eval"] < figures["steps_per_s"]
        assert figures["eval_mean_length"] > 0
