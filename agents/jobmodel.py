"""A job's trained model with an env that matches it, in one call.

``PPO.load(path, env=...)`` refuses an env whose spaces differ from the model's, and a job's
config decides them: its action space (``env.action_space``: the thesis's 18 actions by
default, as every adapter's, or ``MultiBinary(5)``), its mode (18 or 30 numbers per
observation) and its rules (reward, regions, shaping). The depth it ended at is in its
log. :func:`load_job_model` reads all of them from the job folder::

    from slimebot.agents.jobmodel import load_job_model

    model, env = load_job_model("runs/smoke/<job-id>")          # SB3 VecEnv, 16 games
    model.learn(10_000, reset_num_timesteps=False)              # goes on training
    evaluate_policy(model, env, n_eval_episodes=20)             # stable_baselines3.common.evaluation

The env's other seats play the job's newest champion (random buttons if it has none), as
they did in training; ``opponent="random"`` gives random buttons.

SB3's ``learn(n)`` collects whole rollouts of ``n_steps`` steps in every game: on 64 games at
the job's ``n_steps = 256``, ``learn(4_096)`` runs one rollout of 16,384 steps. The call
also gives torch the job's threads (``torch_threads``, 1 by default): with torch's own
default (one thread per core), PPO's small matrices on a machine busy with other work
made a first ``learn`` on 64 games take 15 s instead of 1 s (two threads waiting for
each other's cores), measured on a loaded 2-core machine.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import torch
from stable_baselines3 import PPO

from slimebot.agents.config import JobConfig
from slimebot.agents.opponents import OPPONENTS
from slimebot.agents.replay.models import champion_side, final_depth, job_folder, load_model, model_files
from slimebot.envs.actions import N_BUTTONS
from slimebot.runlog.errors import UserInputError
from slimebot.runlog.format import AGENT_NAMES, CHAMPIONS_DIR


def load_job_model(job: Path | str, agent: str | None = None, *, n_games: int = 16, env: str = "vec",
                   opponent: str = "champion", depth: float | None = None, seed: int = 0, device: str = "cpu",
                   torch_threads: int | None = None, **ppo_kwargs: Any):
    """``(model, env)``: a job's final model (``agent``: ``learner``, or in 2v2
    ``teammate-1`` / ``teammate-2``; default the first) loaded with ``PPO.load`` onto an env
    built from the job's config.

    ``env``: ``"vec"``, an SB3 :class:`~slimebot.envs.vec_env.SlimeVolleyVecEnv` of ``n_games``
    games (in 2v2 the model plays both seats of its team), or ``"gym"``, the gymnasium
    ``SlimebotVolley-v0`` (1v1). ``depth``: the env's depth, default the depth the job
    ended at (its last ``/curriculum/increment``); an incremental job's env keeps the
    job's curriculum settings. ``torch_threads``: ``torch.set_num_threads`` for this
    process, default the job's (``None``); 0 leaves torch's setting as it is.
    ``ppo_kwargs`` go to ``PPO.load`` (``n_steps=...``). Raises ``FileNotFoundError`` / ``ValueError`` naming what is missing or wrong.
    """
    found = job_folder(Path(job))
    if found is None:
        raise FileNotFoundError(f"{job}: not a job folder (one holding job.toml), nor inside one")
    job = found
    config = JobConfig.of_job(job)
    names = AGENT_NAMES[config.mode]
    agent = agent or names[0]
    if agent not in names:
        raise UserInputError(f"{job}: a {config.mode} job's agents are {', '.join(names)}, not {agent!r}")
    if opponent not in OPPONENTS:
        raise UserInputError(f"opponent must be one of {OPPONENTS}, got {opponent!r}")
    if torch_threads is not None and torch_threads < 0:
        raise UserInputError(f"torch_threads must be 0 (torch's own setting) or more, got {torch_threads}")
    path = next(p for p in model_files(job) if p.stem == agent)
    load_model(path)  # the model's own checks: a clear error for a damaged or foreign file

    curriculum = config.curriculum
    settings: dict[str, Any] = {"init_depth": final_depth(job, config) if depth is None else float(depth),
                "incremental": curriculum.incremental, "stuck": curriculum.stuck,
                "eta": curriculum.eta, "delta": curriculum.delta}
    other = _opponent(job, config.mode, seed) if opponent == "champion" else None
    made: Any  # an SB3 VecEnv or a gymnasium Env
    if env == "vec":
        from slimebot.envs.vec_env import SlimeVolleyVecEnv

        made = SlimeVolleyVecEnv(n_games, config.mode, action_space=config.env.action_space, opponent=other, seed=seed,
                                 training=config.env.training, reward=config.env.reward, regions=config.region_axis,
                                 shaping=config.env.shaping, **settings)
    elif env == "gym":
        if config.mode != "1v1":
            raise UserInputError(f"{job}: the gymnasium env is 1v1; a {config.mode} job's model loads with env='vec'")
        import gymnasium as gym

        from slimebot.envs import ENV_ID

        made = gym.make(ENV_ID, action_space=config.env.action_space, opponent=other, training=config.env.training,
                        **settings)
    else:
        raise UserInputError(f"env must be 'vec' or 'gym', got {env!r}")
    threads = config.torch_threads if torch_threads is None else torch_threads
    if threads:
        torch.set_num_threads(threads)  # as the job trained (see the module docstring)
    return PPO.load(path, env=made, device=device, **ppo_kwargs), made


def _opponent(job: Path, mode: str, seed: int):
    """The other seats' batched policy: the job's newest champion, or ``None`` (random buttons)."""
    if not any((job / CHAMPIONS_DIR).glob("gen-*")):
        return None
    side = champion_side(job)
    seats = len(AGENT_NAMES[mode])
    rng = np.random.default_rng(seed)

    def play(obs: np.ndarray) -> np.ndarray:
        return side.buttons(obs.reshape(-1, seats, obs.shape[-1]), rng, deterministic=False).reshape(-1, N_BUTTONS)

    return play
