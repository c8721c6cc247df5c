"""A job's saved models load with the project's envs and go on training, as SB3 users expect.

``PPO.load(path, env=...)`` refuses an env whose spaces differ from the model's, so the
learners must be built with the envs' own spaces (:mod:`slimebot.envs.adapter_common`).
"""

from __future__ import annotations

import gymnasium as gym
import pytest
from stable_baselines3 import PPO

from slimebot.agents.job import run_job
from slimebot.envs import ENV_ID
from slimebot.envs.vec_env import SlimeVolleyVecEnv
from slimebot.runlog.format import AGENT_NAMES
from test_agents_job import small_job

MORE_STEPS = 256  # a few hundred steps of training after the load

# (mode, action space): the 1v1 learner in both encodings, and a 2v2 teammate
CASES = [("1v1", "multibinary"), ("1v1", "discrete"), ("2v2", "multibinary")]


@pytest.fixture(scope="module", params=CASES, ids=["-".join(c) for c in CASES])
def trained(request, tmp_path_factory) -> tuple[str, str, list]:
    """(mode, action space, the job's final model files) of a tiny job: two PPO updates.

    The 2v2 job keeps small_job's PPO settings (``with_overrides`` does not redo the
    mode's defaults): what is tested here is the spaces, 30 numbers per teammate.
    """
    mode, action_space = request.param
    config = small_job(mode=mode, total_steps=2_048, **{"env.action_space": action_space})
    out = tmp_path_factory.mktemp(f"job-{mode}-{action_space}")
    run_job(config, out)
    return mode, action_space, [out / "final" / f"{name}.zip" for name in AGENT_NAMES[mode]]


def _load_and_learn(path, env) -> PPO:
    model = PPO.load(path, env=env, device="cpu", n_steps=64, batch_size=64)
    steps_before = model.num_timesteps
    model.learn(MORE_STEPS, reset_num_timesteps=False)
    assert model.num_timesteps >= steps_before + MORE_STEPS
    return model


def test_final_models_load_with_the_vec_env_and_keep_learning(trained):
    mode, action_space, files = trained
    for path in files:
        env = SlimeVolleyVecEnv(2, mode, action_space=action_space, seed=3)
        model = _load_and_learn(path, env)
        assert model.observation_space == env.observation_space and model.action_space == env.action_space


def test_final_1v1_model_loads_with_the_gymnasium_env_and_keeps_learning(trained):
    mode, action_space, files = trained
    if mode != "1v1":
        pytest.skip("the gymnasium env is 1v1")
    env = gym.make(ENV_ID, action_space=action_space)
    model = _load_and_learn(files[0], env)
    assert model.observation_space == env.observation_space


def test_a_default_jobs_model_loads_on_envs_made_with_no_options(tmp_path):
    """One default action space everywhere (the thesis's 18 actions): the first thing an SB3
    user tries, ``PPO.load(path, env=gymnasium.make("SlimebotVolley-v0"))``, works on a job's model."""
    config = small_job(total_steps=1_024)
    assert config.env.action_space == "discrete"
    run_job(config, tmp_path / "job")
    path = tmp_path / "job" / "final" / "learner.zip"
    for env in (gym.make(ENV_ID), SlimeVolleyVecEnv(2, "1v1")):
        model = PPO.load(path, env=env, device="cpu")
        assert model.action_space == env.action_space == gym.spaces.Discrete(18)
    assert SlimeVolleyVecEnv(2, action_space="multibinary").action_space == gym.spaces.MultiBinary(5)  # by name


def test_load_job_model_builds_the_env_from_the_job_config_for_learn_and_evaluate(trained):
    """``PPO.load(<job>/final/learner.zip, env=SlimeVolleyVecEnv(64, "1v1"))`` fails on a job
    whose config differs from the adapters' defaults (``env.action_space = "multibinary"``,
    2v2); the one call reads the action space, mode and depth from the job."""
    from stable_baselines3.common.evaluation import evaluate_policy

    from slimebot.agents.jobmodel import load_job_model

    mode, action_space, files = trained
    job = files[0].parent.parent
    for path in files:
        model, env = load_job_model(job, path.stem, n_games=2, n_steps=64, batch_size=64)
        assert env.mode == mode and env.action_space == model.action_space
        assert env.action_space == SlimeVolleyVecEnv(1, mode, action_space=action_space).action_space
        steps_before = model.num_timesteps
        model.learn(MORE_STEPS, reset_num_timesteps=False)
        assert model.num_timesteps >= steps_before + MORE_STEPS
        mean, _ = evaluate_policy(model, env, n_eval_episodes=2)
        assert mean == mean  # a number: the episodes ran to their end
    if mode == "1v1":
        model, env = load_job_model(files[0], env="gym", depth=3.0)
        assert env.unwrapped.depth == 3.0 and model.action_space == env.action_space
    with pytest.raises(ValueError, match="agents are"):
        load_job_model(job, "nobody")


def test_load_job_model_gives_torch_the_jobs_threads_and_learn_collects_whole_rollouts(trained):
    """SB3's own ``learn`` on a loaded job once took 15 s where 1 s would do: torch's default
    threads (one per core) on a busy machine. The call sets the job's ``torch_threads``;
    ``learn(n)`` runs whole rollouts (n_steps in each game), as docs/envs.md says."""
    import torch

    from slimebot.agents.jobmodel import load_job_model

    mode, _, files = trained
    if mode != "1v1":
        pytest.skip("one case is enough")
    before = torch.get_num_threads()
    try:
        torch.set_num_threads(2)
        model, env = load_job_model(files[0], n_games=4, n_steps=64, batch_size=64)
        assert torch.get_num_threads() == 1  # the job's torch_threads
        load_job_model(files[0], n_games=4, torch_threads=0)
        assert torch.get_num_threads() == 1  # 0: left as it was
        start = model.num_timesteps
        model.learn(10, reset_num_timesteps=False)
        assert model.num_timesteps - start == 64 * 4  # one whole rollout, not 10 steps
    finally:
        torch.set_num_threads(before)
