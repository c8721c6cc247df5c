"""A job's live TensorBoard stream (``tensorboard = true``): the SB3 logger's PPO statistics
per learner, the job's episode length, evaluation and depth, readable while the job runs;
on or off, the job trains bit for bit the same; a resume purges what ran past the checkpoint."""

from __future__ import annotations

import io
import sys
import zipfile

import pytest
import torch

from slimebot.agents.job import run_job
from slimebot.agents.live import TensorBoardStream
from test_agents_job import small_job

event_accumulator = pytest.importorskip("tensorboard.backend.event_processing.event_accumulator")


def scalars(folder) -> dict[str, list[tuple[int, float]]]:
    events = event_accumulator.EventAccumulator(str(folder), size_guidance={event_accumulator.SCALARS: 0})
    events.Reload()
    return {tag: [(e.step, e.value) for e in events.Scalars(tag)] for tag in events.Tags()["scalars"]}


def policy(job_dir) -> dict[str, torch.Tensor]:
    with zipfile.ZipFile(job_dir / "final" / "learner.zip") as archive:
        return torch.load(io.BytesIO(archive.read("policy.pth")), map_location="cpu")


def test_tensorboard_streams_ppo_statistics_evaluation_and_depth_without_changing_the_job(tmp_path):
    run_job(small_job(total_steps=4_096, tensorboard=True), tmp_path / "live")
    run_job(small_job(total_steps=4_096), tmp_path / "plain")
    learner = scalars(tmp_path / "live" / "tensorboard" / "learner")
    assert {"train/value_loss", "train/policy_gradient_loss", "train/entropy_loss", "rollout/ep_len_mean"} <= set(learner)
    assert [step for step, _ in learner["train/value_loss"]] == [1_024, 2_048, 3_072, 4_096]  # every update
    job = scalars(tmp_path / "live" / "tensorboard" / "job")
    assert {"eval/mean_length", "eval/mean_score", "curriculum/depth", "episode/length_mean"} <= set(job)
    assert [step for step, _ in job["eval/mean_length"]] == [2_048, 4_096]  # every curriculum.eval_every
    assert not (tmp_path / "plain" / "tensorboard").exists()
    a, b = policy(tmp_path / "live"), policy(tmp_path / "plain")
    assert all(torch.equal(a[k], b[k]) for k in a)


def test_without_the_tensorboard_package_a_job_fails_at_once_naming_the_extra(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "torch.utils.tensorboard", None)  # as if not installed
    with pytest.raises(ValueError, match=r"pip install 'slimebot\[tensorboard\]'"):
        TensorBoardStream(tmp_path, ["learner"], 0)


def test_the_ppo_keyword_points_at_the_job_key():
    with pytest.raises(ValueError, match="set tensorboard = true at the top of the job"):
        small_job(**{"ppo.tensorboard_log": "tb"})


def test_a_local_sweep_asking_for_tensorboard_without_it_is_refused_before_it_starts(tmp_path, monkeypatch):
    import slimebot.agents.live
    from slimebot.orchestrator.sweep_cli import run_sweep
    from test_orchestrator_run import tiny_sweep

    sweep = tiny_sweep(tmp_path, [0], total_steps=2_048)
    sweep.write_text(sweep.read_text().replace('mode = "1v1"', 'mode = "1v1"\ntensorboard = true'))
    monkeypatch.setattr(slimebot.agents.live, "available", lambda: False)
    with pytest.raises(ValueError, match=r"tensorboard = true needs the tensorboard package"):
        run_sweep(sweep, tmp_path / "runs", workers=1, progress=False)
    assert not (tmp_path / "runs").exists()  # nothing written


def test_every_number_the_learner_logs_reaches_tensorboard_numpy_scalars_and_fps_too(tmp_path):
    # train/approx_kl is an np.float32 in SB3's logger: every tag of the log's /ppo/update reaches TensorBoard
    from slimebot.results.loaders import load_job
    from slimebot.runlog.format import UPDATE

    run_job(small_job(total_steps=2_048, tensorboard=True), tmp_path / "live")
    learner = scalars(tmp_path / "live" / "tensorboard" / "learner")
    updates = load_job(tmp_path / "live", topics=[UPDATE]).tables[UPDATE]
    logged = {c.removeprefix("values.") for c in updates.filter(like="values.").dropna(axis=1, how="all").columns}
    assert {"train/approx_kl", "train/clip_fraction", "time/fps", "time/time_elapsed"} <= set(learner)
    # all but what SB3 itself keeps from TensorBoard (exclude="tensorboard": the update count)
    assert logged - {"train/n_updates"} <= set(learner), logged - set(learner)
    assert all(value > 0 for _, value in learner["time/fps"])


def test_the_stream_writes_numpy_and_torch_scalars_and_leaves_out_what_is_not_a_number():
    import numpy as np

    from slimebot.agents.live import scalar

    assert scalar(np.float32(0.25)) == 0.25 and scalar(np.int64(3)) == 3.0 and scalar(torch.tensor(1.5)) == 1.5
    assert scalar(np.array(2.0)) == 2.0 and scalar(7) == 7.0
    assert [scalar(v) for v in (True, np.bool_(True), "x", [1.0], np.zeros(2), float("nan"), None)] == [None] * 7


def test_a_sweeps_jobs_carry_the_keys_its_grid_varies_as_hparams(tmp_path):
    from tensorboard.plugins.hparams import metadata

    from slimebot.orchestrator.sweep_cli import run_sweep
    from test_orchestrator_run import tiny_sweep

    sweep = tiny_sweep(tmp_path, [0, 1], total_steps=1_024)
    text = sweep.read_text().replace('mode = "1v1"', 'mode = "1v1"\ntensorboard = true')
    sweep.write_text(text.replace("[grid]", '[grid]\n"ppo.learning_rate" = [3e-4, 1e-3]'))
    run_sweep(sweep, tmp_path / "runs", workers=1, progress=False)
    sessions = {}
    for job in (tmp_path / "runs" / "tiny").glob("*seed*"):
        events = event_accumulator.EventAccumulator(str(job / "tensorboard"))
        events.Reload()
        content = events.PluginTagToContent(metadata.PLUGIN_NAME)[metadata.SESSION_START_INFO_TAG]
        start = metadata.parse_session_start_info_plugin_data(content)
        sessions[job.name] = {k: v.number_value for k, v in start.hparams.items()}
        assert "curriculum/depth" in scalars(job / "tensorboard" / "job")  # a metric, in the session's job/ run
    assert sorted(map(sorted, sessions.values())) == [["ppo.learning_rate", "seed"]] * 4
    assert sorted((s["ppo.learning_rate"], s["seed"]) for s in sessions.values()) == [
        (3e-4, 0), (3e-4, 1), (1e-3, 0), (1e-3, 1)]
