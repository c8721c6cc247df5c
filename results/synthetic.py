"""Synthetic job folders, written through the project's own logger (:class:`RunLog`).

Two uses: tests write runs with known values (increments at known steps, known lengths)
and check the figures' data and the table against them; the figures benchmark writes a
full ``thesis-incremental`` sweep (120 jobs x 20M steps) shaped like the thesis's runs.

:func:`write_job` writes any :class:`SyntheticRun`; :func:`simulate_incremental_run` makes
a plausible one (the episode length rises as the agent adapts, drops after each increment,
and the depth grows by eta whenever an evaluation reaches delta).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import tomli_w

from slimebot.runlog.format import AGENT_NAMES, CHAMPION, EPISODE, EVAL, INCREMENT, JOB_TOML, LOG_DIR, RunLog
from slimebot.runlog.game import HORIZON_1V1, MAX_DEPTH, MAX_EPISODE_STEPS

RANDOM_PLAY_LENGTH = 450.0   # the thesis: random play lasts about 450 steps


@dataclass
class SyntheticRun:
    """Every message of one run, as arrays; per-agent arrays have one column per learning agent."""

    episode_step: np.ndarray                 # [n] global step at each episode's end
    episode_length: np.ndarray               # [n]
    episode_depth: np.ndarray                # [n]
    episode_reward: np.ndarray               # [n, agents]
    episode_contacts: np.ndarray             # [n, agents]
    episode_region_steps: np.ndarray         # [n, agents]
    eval_step: np.ndarray                    # [m]
    eval_depth: np.ndarray                   # [m]
    eval_lengths: np.ndarray                 # [m, eval episodes]
    increments: list[tuple[int, float, float, float]] = field(default_factory=list)  # step, old, new, eval mean
    champions: list[tuple[int, int, float]] = field(default_factory=list)            # step, generation, score


def job_config(*, mode: str = "1v1", seed: int = 0, total_steps: int = HORIZON_1V1, delta: float = 500.0,
               eta: float = 1.0, init_depth: float = 0.0, stuck: bool = False, reward: str = "common",
               eval_every: int = 100_000, eval_episodes: int = 100, checkpoint_every: int = 1_000_000,
               name: str = "synthetic") -> dict[str, Any]:
    """A job config in the layout of ``docs/design.md`` (what ``job.toml`` holds)."""
    env: dict[str, Any] = {"reward": reward} if mode == "2v2" else {}
    return {
        "name": name, "mode": mode, "seed": seed, "total_steps": total_steps,
        "checkpoint_every": checkpoint_every, "torch_threads": 1,
        "env": env,
        "curriculum": {"init_depth": init_depth, "incremental": not stuck, "stuck": stuck, "eta": eta, "delta": delta,
                       "eval_every": eval_every, "eval_episodes": eval_episodes},
        "selfplay": {"champion_threshold": 0.5 if mode == "1v1" else 0.0},
        "ppo": {"preset": "thesis"},
    }


def job_id_of(config: dict[str, Any]) -> str:
    """A readable id in the style of ``docs/log-format.md`` (``delta500-eta4-seed3``)."""
    if config["mode"] == "2v2":
        return f"{config['env']['reward']}-depth{config['curriculum']['init_depth']:g}-seed{config['seed']}"
    if config["curriculum"]["stuck"]:
        return f"depth{config['curriculum']['init_depth']:g}-seed{config['seed']}"
    return f"delta{config['curriculum']['delta']:g}-eta{config['curriculum']['eta']:g}-seed{config['seed']}"


def write_job(job_dir: Path | str, config: dict[str, Any], run: SyntheticRun,
              segment_every: int | None = None, close_last: bool = True) -> Path:
    """Write ``job.toml`` and the run's messages as ``log/segment-*.mcap``.

    A segment closes each time the step passes a multiple of ``segment_every`` (default:
    the config's ``checkpoint_every``), as the trainer closes one per checkpoint. With
    ``close_last=False`` the last segment is left open (a job still running).
    """
    job_dir = Path(job_dir)
    job_dir.mkdir(parents=True, exist_ok=True)
    (job_dir / JOB_TOML).write_text(tomli_w.dumps(config))
    agents = AGENT_NAMES[config["mode"]]
    job_id = job_dir.name
    log = RunLog(job_dir / LOG_DIR, job_id, {"config": config, "versions": {"slimebot": "synthetic"}})
    every = segment_every or config["checkpoint_every"]

    messages = _merged_messages(run, agents)
    next_close = every
    for step, topic, payload in messages:
        while step > next_close:
            log.close_segment()
            next_close += every
        log.write(topic, payload, log_time_ns=1_700_000_000_000_000_000 + step)
    if close_last:
        log.close_segment()
    # else: a running job; its open segment stays a .part file
    return job_dir


def _merged_messages(run: SyntheticRun, agents: list[str]) -> list[tuple[int, str, dict]]:
    """All messages in step order (at equal steps: the episode, then the evaluation, then what it triggered)."""
    out: list[tuple[int, int, str, dict]] = []
    for i in range(len(run.episode_step)):
        out.append((int(run.episode_step[i]), 0, EPISODE, {
            "step": int(run.episode_step[i]), "episode": i + 1, "length": int(run.episode_length[i]),
            "depth": float(run.episode_depth[i]),
            "reward": [float(v) for v in run.episode_reward[i]],
            "contacts": [float(v) for v in run.episode_contacts[i]],
            "region_steps": [float(v) for v in run.episode_region_steps[i]],
        }))
    for i in range(len(run.eval_step)):
        lengths = [float(v) for v in run.eval_lengths[i]]
        out.append((int(run.eval_step[i]), 1, EVAL, {
            "step": int(run.eval_step[i]), "depth": float(run.eval_depth[i]), "n_episodes": len(lengths),
            "mean_length": float(np.mean(lengths)), "std_length": float(np.std(lengths)),
            "mean_score": 0.0, "lengths": lengths, "wall": {"seconds": 1.0},
        }))
    for step, generation, score in run.champions:
        out.append((int(step), 2, CHAMPION, {"step": int(step), "generation": int(generation), "score": float(score)}))
    for step, old, new, mean in run.increments:
        out.append((int(step), 3, INCREMENT,
                    {"step": int(step), "old_depth": float(old), "new_depth": float(new), "eval_mean_length": float(mean)}))
    out.sort(key=lambda m: (m[0], m[1]))
    return [(step, topic, payload) for step, _, topic, payload in out]


def simulate_incremental_run(config: dict[str, Any], rng: np.random.Generator | None = None) -> SyntheticRun:
    """A plausible run of Algorithm 6.3 (shape only: no game is played).

    The agent's adaptation ``a`` in [0, 1] to the current depth grows logistically at a
    seed-dependent rate, slower at larger depths; the mean episode length is
    ``450 + 2550 a``. An increment by eta keeps only ``0.5 ** (eta / 4)`` of ``a``, and
    slows the learning that follows by ``exp(-eta (1 - a) / 4)``: a big step taken with a
    low delta (little skill) is hard to adapt to, as the thesis saw. Every ``eval_every`` steps an evaluation of ``eval_episodes`` episodes is
    drawn; if its mean reaches delta the depth grows by eta, up to 24.
    """
    rng = rng or np.random.default_rng(config["seed"])
    total, agents = config["total_steps"], len(AGENT_NAMES[config["mode"]])
    delta, eta = config["curriculum"]["delta"], config["curriculum"]["eta"]
    eval_every, eval_n = config["curriculum"]["eval_every"], config["curriculum"]["eval_episodes"]
    stuck = config["curriculum"]["stuck"]
    depth = float(config["curriculum"]["init_depth"])
    rate = 1.5e-6 * rng.lognormal(0.0, 0.5)      # adaptation per step at depth 0
    a, shock = 0.01, 1.0

    steps, lengths, depths = [], [], []
    eval_steps, eval_depths, eval_lengths = [], [], []
    increments: list[tuple] = []
    champions: list[tuple[int, int, float]] = []
    step, next_eval = 0, eval_every
    while step < total:
        mean = RANDOM_PLAY_LENGTH + (MAX_EPISODE_STEPS - RANDOM_PLAY_LENGTH) * a
        length = int(np.clip(rng.normal(mean, 0.25 * mean), 50, MAX_EPISODE_STEPS))
        step += length
        steps.append(step)
        lengths.append(length)
        depths.append(depth)
        a += rate * shock / (1.0 + depth / 12.0) * length * (1.0 - a) * (a + 0.02)
        if step >= next_eval:
            next_eval += eval_every
            drawn = np.clip(rng.normal(mean, 0.2 * mean, eval_n), 50, MAX_EPISODE_STEPS).round()
            eval_steps.append(step)
            eval_depths.append(depth)
            eval_lengths.append(drawn)
            if rng.random() < 0.3:
                champions.append((step, len(champions) + 1, float(rng.uniform(0.5, 2.0))))
            if not stuck and drawn.mean() >= delta and depth < MAX_DEPTH:
                new = min(MAX_DEPTH, depth + eta)
                increments.append((step, depth, new, float(drawn.mean())))
                # a big step taken with little skill slows the learning at the new depth
                depth, a, shock = new, a * 0.5 ** (eta / 4.0), float(np.exp(-eta * (1.0 - a) / 4.0))
    n = len(steps)
    return SyntheticRun(
        episode_step=np.asarray(steps), episode_length=np.asarray(lengths), episode_depth=np.asarray(depths),
        episode_reward=rng.normal(0.0, 1.0, (n, agents)).round(2),
        episode_contacts=np.asarray(lengths)[:, None] / 100.0 * rng.uniform(0.5, 1.5, (n, agents)),
        episode_region_steps=rng.uniform(0, 50, (n, agents)).round() if agents > 1 else np.zeros((n, 1)),
        eval_step=np.asarray(eval_steps, dtype=np.int64), eval_depth=np.asarray(eval_depths),
        eval_lengths=np.asarray(eval_lengths).reshape(len(eval_steps), eval_n),
        increments=increments, champions=champions,
    )


def scripted_run(lengths, *, agents: int = 1, evals=(), increments=(), champions=(),
                 reward=None, contacts=None, region_steps=None, depths=None, eval_episodes: int = 4) -> SyntheticRun:
    """A run with exactly the given values (for tests and examples).

    ``lengths``: the training episodes, played back to back (episode i ends at step
    ``sum(lengths[:i+1])``); ``evals``: (step, depth, mean_length), every evaluation
    episode of that length; ``increments``: (step, old_depth, new_depth); per-agent
    arrays ``[episodes, agents]`` default to zeros, ``depths`` to 0.
    """
    lengths = np.asarray(lengths, dtype=np.int64)
    n = len(lengths)

    def per_agent(values):
        return np.zeros((n, agents)) if values is None else np.asarray(values, dtype=float).reshape(n, agents)

    evals = list(evals)
    return SyntheticRun(
        episode_step=np.cumsum(lengths), episode_length=lengths,
        episode_depth=np.zeros(n) if depths is None else np.asarray(depths, dtype=float),
        episode_reward=per_agent(reward), episode_contacts=per_agent(contacts), episode_region_steps=per_agent(region_steps),
        eval_step=np.array([e[0] for e in evals], dtype=np.int64), eval_depth=np.array([e[1] for e in evals], dtype=float),
        eval_lengths=np.array([[e[2]] * eval_episodes for e in evals], dtype=float).reshape(len(evals), eval_episodes),
        increments=[(int(s), float(o), float(w), 0.0) for s, o, w in increments],
        champions=list(champions),
    )
