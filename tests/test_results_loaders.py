"""Loading a sweep's MCAP logs (written through RunLog) into DataFrames."""

import re
import tomllib
from pathlib import Path

import numpy as np
import pytest

from slimebot.results.experiments import INCREMENTAL, STATIONARY, TEAM_2D, TEAM_3D, experiment_of, facet_keys, flatten_config
from slimebot.results.loaders import ProblemKind, find_sweeps, load_sweep
from slimebot.results.synthetic import job_config, scripted_run, write_job
from slimebot.runlog.format import CHAMPION, EPISODE, EVAL, INCREMENT, INT_FIELDS, UPDATE


def _incremental_job(sweep: Path, delta, eta, seed, lengths, **kwargs) -> Path:
    config = job_config(delta=delta, eta=eta, seed=seed, total_steps=int(np.sum(lengths)), checkpoint_every=1000)
    return write_job(sweep / f"delta{delta}-eta{eta}-seed{seed}", config, scripted_run(lengths, **kwargs))


def test_topics_become_tidy_frames_with_grid_columns(tmp_path):
    sweep = tmp_path / "sw"
    _incremental_job(sweep, 500, 1, 0, [100] * 25, evals=[(1000, 0.0, 520.0), (2000, 1.0, 480.0)],
                     increments=[(1000, 0.0, 1.0)], reward=np.arange(25))
    _incremental_job(sweep, 800, 4, 1, [200] * 10)
    data = load_sweep(sweep, workers=1, topics=[EPISODE, EVAL, INCREMENT, "/selfplay/champion", "/ppo/update"])

    assert data.grid_keys[:3] == ["curriculum.delta", "curriculum.eta", "seed"]
    episodes = data.episodes
    assert len(episodes) == 35
    first = episodes[episodes["job_id"] == "delta500-eta1-seed0"]
    assert first["step"].tolist() == list(range(100, 2501, 100))
    assert first["reward.learner"].tolist() == list(range(25))
    assert set(first["curriculum.delta"]) == {500.0} and set(first["curriculum.eta"]) == {1.0}
    # 2500 steps closed every 1000 steps: three segments
    assert sorted(first["segment"].unique()) == [1, 2, 3]
    evals = data.evals
    assert evals["mean_length"].tolist() == [520.0, 480.0]
    assert list(evals["lengths"].iloc[0]) == [520.0] * 4
    assert data.increments[["step", "old_depth", "new_depth"]].values.tolist() == [[1000, 0.0, 1.0]]
    jobs = data.jobs.set_index("job_id")
    assert jobs.loc["delta500-eta1-seed0", "steps_done"] == 2500
    assert jobs["finished"].all() and jobs["experiment"].eq(INCREMENTAL).all()
    assert data.problems == []
    # a topic nothing logged is an empty frame with the right columns; one not read is an error
    assert len(data.updates) == 0 and "agent" in data.updates.columns
    with pytest.raises(ValueError, match="was not read"):
        load_sweep(sweep, workers=1).updates


def test_team_lists_become_one_column_per_teammate(tmp_path):
    config = job_config(mode="2v2", reward="shaped", stuck=True, total_steps=300, checkpoint_every=1000)
    run = scripted_run([100, 100, 100], agents=2, contacts=[[1, 5], [2, 6], [3, 7]], region_steps=[[0, 9]] * 3)
    write_job(tmp_path / "sw" / "team", config, run)
    data = load_sweep(tmp_path / "sw", workers=1)
    episodes = data.episodes
    assert episodes["contacts.teammate-1"].tolist() == [1, 2, 3]
    assert episodes["contacts.teammate-2"].tolist() == [5, 6, 7]
    assert episodes["region_steps.teammate-2"].tolist() == [9, 9, 9]
    assert data.jobs["experiment"].tolist() == [TEAM_2D]


def test_integer_fields_are_int64_even_where_a_segment_logged_none(tmp_path):
    # evaluations, increments and champions in the first of three segments only: the
    # later ones have those channels but no messages; /ppo/update has none at all
    _incremental_job(tmp_path / "sw", 500, 1, 0, [100] * 25, evals=[(1000, 0.0, 520.0)],
                     increments=[(1000, 0.0, 1.0)], champions=[(1000, 1, 0.5)])
    data = load_sweep(tmp_path / "sw", workers=1, topics=[EPISODE, EVAL, INCREMENT, CHAMPION, UPDATE])
    assert INT_FIELDS[EPISODE] == ["step", "episode", "length"]
    for topic in (EPISODE, EVAL, INCREMENT, CHAMPION, UPDATE):
        table = data.topic(topic)
        assert len(table) or topic == UPDATE
        assert {name: str(table[name].dtype) for name in INT_FIELDS[topic]} == {name: "int64" for name in INT_FIELDS[topic]}
    assert data.evals["n_episodes"].tolist() == [4] and data.champions["generation"].tolist() == [1]


def test_running_job_is_read_up_to_its_last_closed_segment(tmp_path):
    config = job_config(total_steps=10_000, checkpoint_every=1000)
    job = write_job(tmp_path / "sw" / "running", config, scripted_run([250] * 10), close_last=False)
    assert list((job / "log").glob("*.part"))
    data = load_sweep(tmp_path / "sw", workers=1)
    assert data.episodes["step"].max() == 2000          # the open segment (2250, 2500) is not read
    assert not data.jobs["finished"].iloc[0]
    assert data.problems == []


def test_corrupt_and_missing_segments_are_reported_and_the_rest_still_loads(tmp_path):
    sweep = tmp_path / "sw"
    damaged = _incremental_job(sweep, 500, 1, 0, [100] * 30)
    gappy = _incremental_job(sweep, 500, 1, 1, [100] * 30)
    _incremental_job(sweep, 500, 1, 2, [100] * 30)
    segment = damaged / "log" / "segment-00002.mcap"
    segment.write_bytes(segment.read_bytes()[:200])            # truncated
    (gappy / "log" / "segment-00002.mcap").unlink()            # lost

    data = load_sweep(sweep, workers=2)
    # each problem once, by kind and file (the unreadable segment is not also "missing")
    assert [(p.kind, p.path, p.segments) for p in data.problems] == [
        (ProblemKind.SEGMENT_UNREADABLE, segment, (2,)),
        (ProblemKind.SEGMENTS_MISSING, gappy / "log", (2,))]
    unreadable, missing = map(str, data.problems)
    assert "segment-00002.mcap is unreadable" in unreadable and "delta500-eta1-seed0" in unreadable
    assert "segment-00002.mcap missing" in missing and "delta500-eta1-seed1" in missing
    counts = data.episodes.groupby("job_id", observed=True).size()
    assert counts["delta500-eta1-seed2"] == 30
    assert counts["delta500-eta1-seed0"] == 20 and counts["delta500-eta1-seed1"] == 20   # segments 1 and 3
    problems = data.jobs.set_index("job_id")["problems"]
    assert problems["delta500-eta1-seed2"] == "" and "unreadable" in problems["delta500-eta1-seed0"]


def test_config_falls_back_to_the_job_message_when_job_toml_is_lost(tmp_path):
    job = _incremental_job(tmp_path / "sw", 1500, 4, 3, [100] * 5)
    (job / "job.toml").write_text("this is [not toml")
    data = load_sweep(tmp_path / "sw", workers=1)
    assert data.jobs["curriculum.delta"].tolist() == [1500.0]
    assert [p.kind for p in data.problems] == [ProblemKind.CONFIG_UNREADABLE, ProblemKind.CONFIG_FROM_LOG]
    assert "job.toml is unreadable" in str(data.problems[0])


def test_sweep_discovery_and_clear_errors(tmp_path):
    _incremental_job(tmp_path / "a", 500, 1, 0, [100])
    _incremental_job(tmp_path / "b", 500, 1, 0, [100])
    assert [p.name for p in find_sweeps(tmp_path)] == ["a", "b"]
    assert [p.name for p in find_sweeps(tmp_path, "b")] == ["b"]
    assert [p.name for p in find_sweeps(tmp_path / "a")] == ["a"]
    with pytest.raises(FileNotFoundError, match="no sweep 'c'.*a, b"):
        find_sweeps(tmp_path, "c")
    with pytest.raises(FileNotFoundError, match="does not exist"):
        find_sweeps(tmp_path / "nowhere")
    # the results folder for a sweep folder: the error names the sweeps in it
    expected = f"{tmp_path} is a results folder holding sweeps a, b; pass one of them, e.g. {tmp_path / 'a'}"
    with pytest.raises(FileNotFoundError, match=re.escape(expected)):
        load_sweep(tmp_path, workers=1)
    (tmp_path / "empty").mkdir()
    with pytest.raises(FileNotFoundError, match="holds no sweep"):
        find_sweeps(tmp_path / "empty")


def test_experiments_and_facets_come_from_the_configs():
    assert experiment_of(job_config(stuck=True)) == STATIONARY
    assert experiment_of(job_config()) == INCREMENTAL
    assert experiment_of(job_config(mode="2v2", stuck=True)) == TEAM_2D
    assert experiment_of(job_config(mode="2v2")) == TEAM_3D
    configs = []
    for preset in ("thesis", "fast"):
        for seed in range(2):
            c = job_config(seed=seed, name=f"job{seed}{preset}")
            c["ppo"] = {"preset": preset, "seed": seed}        # ppo.seed follows the seed: not a facet
            configs.append(flatten_config(c))
    assert facet_keys(configs, ["curriculum.delta", "curriculum.eta"]) == ["ppo.preset"]


def test_cached_segments_give_the_same_frames_and_a_rewritten_segment_is_decoded_again(tmp_path):
    sweep, cache = tmp_path / "sw", tmp_path / "cache"
    job = _incremental_job(sweep, 500, 1, 0, [100] * 30, evals=[(1000, 0.0, 510.0)], increments=[(1000, 0.0, 1.0)])
    cold = load_sweep(sweep, workers=1, cache_dir=cache)
    assert len(list(cache.glob("*.pkl"))) == 3
    warm = load_sweep(sweep, workers=1, cache_dir=cache)
    for topic in (EPISODE, EVAL, INCREMENT):
        assert warm.topic(topic).equals(cold.topic(topic))
    # the job is resumed from its first checkpoint and logs different episodes afterwards
    config = job_config(delta=500, eta=1, seed=0, total_steps=3000, checkpoint_every=1000)
    write_job(job, config, scripted_run([100] * 10 + [200] * 10))
    rewritten = load_sweep(sweep, workers=1, cache_dir=cache)
    assert rewritten.episodes["length"].tolist() == [100] * 10 + [200] * 10


def test_a_job_written_before_the_curriculum_keys_moved_loads_in_the_new_layout(tmp_path):
    """job.toml of a pre-0.2.0 job kept eta, init_depth, incremental and stuck under [env]."""
    import tomli_w

    from slimebot.runlog.config_keys import MOVED_KEYS

    sweep = tmp_path / "sw"
    job = _incremental_job(sweep, 500, 4, 0, [100] * 5)
    config = tomllib.loads((job / "job.toml").read_text())
    for old in MOVED_KEYS:
        key = old.split(".")[1]
        config["env"][key] = config["curriculum"].pop(key)
    (job / "job.toml").write_text(tomli_w.dumps(config))
    data = load_sweep(sweep, workers=1)
    assert data.configs[job.name]["curriculum"]["eta"] == 4.0 and "eta" not in data.configs[job.name]["env"]
    assert set(data.episodes["curriculum.eta"]) == {4.0} and data.jobs["experiment"].tolist() == ["incremental"]


def test_grid_columns_group_without_warnings_or_phantom_rows_and_stationary_jobs_blank_delta_eta(tmp_path):
    """The README's groupby by delta and eta: no FutureWarning, only the cells that exist,
    and a stationary job (which carries the base's delta and the default eta in its
    config) is not counted in any of them."""
    import warnings

    from slimebot.results.synthetic import job_config, job_id_of, simulate_incremental_run, write_job

    for seed, (delta, eta) in enumerate([(500.0, 1.0), (800.0, 4.0)]):
        config = job_config(delta=delta, eta=eta, seed=seed, total_steps=400_000, checkpoint_every=200_000, name="g")
        write_job(tmp_path / "g" / job_id_of(config), config, simulate_incremental_run(config))
    stationary = job_config(delta=500.0, eta=1.0, seed=9, total_steps=400_000, checkpoint_every=200_000, name="g")
    stationary["curriculum"]["stuck"] = True
    write_job(tmp_path / "g" / "stuck-depth0", stationary, simulate_incremental_run(stationary))
    data = load_sweep(tmp_path / "g", workers=1)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        means = data.episodes.groupby(["curriculum.delta", "curriculum.eta"])["length"].mean()
        per_job = data.episodes.groupby("job_id").size()
    assert list(means.index) == [(500.0, 1.0), (800.0, 4.0)]
    assert len(per_job) == 3 and per_job["stuck-depth0"] > 0
    jobs = data.jobs.set_index("job_id")
    assert jobs.loc["stuck-depth0", ["curriculum.delta", "curriculum.eta"]].isna().all()
    assert data.configs["stuck-depth0"]["curriculum"]["delta"] == 500.0  # the config itself is as it ran
    text = repr(data)
    assert len(text) < 400 and "3 jobs" in text and "/train/episode" in text, text


def test_a_running_job_is_read_up_to_its_open_segment_s_last_complete_chunk(tmp_path, monkeypatch):
    """MCAP readable while a job runs: the writer completes a chunk at least every
    LIVE_FLUSH_S (here at once), and ``include_open`` reads the open ``.part`` that far."""
    import slimebot.runlog.format
    from slimebot.results.synthetic import job_config, job_id_of, simulate_incremental_run, write_job
    from slimebot.runlog.format import read_open_segment

    monkeypatch.setattr(slimebot.runlog.format, "LIVE_FLUSH_S", 0.0)
    config = job_config(seed=0, total_steps=400_000, checkpoint_every=150_000, name="run")
    job = write_job(tmp_path / "run" / job_id_of(config), config, simulate_incremental_run(config), close_last=False)
    (part,) = (job / "log").glob("*.part")
    so_far = read_open_segment(part, ["/train/episode"])["/train/episode"]
    closed_only = load_sweep(tmp_path / "run", workers=1)
    running = load_sweep(tmp_path / "run", workers=1, include_open=True)
    assert len(running.episodes) == len(closed_only.episodes) + len(so_far.payloads) > len(closed_only.episodes)
    assert running.episodes["step"].max() > 300_000 >= closed_only.episodes["step"].max()
    part.write_bytes(part.read_bytes()[:-7])  # a record half written: left out, not an error
    assert len(load_sweep(tmp_path / "run", workers=1, include_open=True).episodes) >= len(closed_only.episodes)
