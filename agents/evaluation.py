"""Evaluation against the current champion: all episodes at once, in games of their own.

Each evaluation plays ``n_episodes`` games side by side in a fresh core at the current
depth, with stochastic actions, and scores each game's *first* episode with the unshaped
reward (lives taken minus lives lost, from the learners' side). Games whose episode is
over keep being stepped with the others (the core steps all games together) but no
longer count. The evaluation's games are seeded from the job's seed and the evaluation's
number, so they differ from the training games and from one evaluation to the next,
and the whole evaluation is a pure function of the job's state.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from slimebot.agents.kernels import play
from slimebot.agents.learners import Learner, Opponent, inference, sampling_stream
from slimebot.agents.rollout import compiled, kernel_networks
from slimebot.envs.actions import write_buttons
from slimebot.envs.core import GameConfig, SlimeVolleyCore
from slimebot.envs.curriculum import DepthCurriculum

# Evaluation games get seeds far from the training games' (seed + i, i < n_games).
EVAL_SEED_OFFSET = 1_000_000_007


@dataclass
class EvalResult:
    depth: float
    lengths: np.ndarray  # [n_episodes]
    scores: np.ndarray  # [n_episodes] the learners' (team's) unshaped score
    contacts: np.ndarray  # [n_episodes, n_learners]

    @property
    def mean_length(self) -> float:
        return float(self.lengths.mean())

    @property
    def mean_score(self) -> float:
        return float(self.scores.mean())

    def payload(self, step: int) -> dict:
        return {
            "step": step, "depth": self.depth, "n_episodes": len(self.lengths),
            "mean_length": self.mean_length, "std_length": float(self.lengths.std()), "mean_score": self.mean_score,
            "lengths": [int(x) for x in self.lengths],
            # extra fields (allowed by the schema): per-episode scores, contacts per learner
            "scores": [float(x) for x in self.scores],
            "mean_contacts": [float(x) for x in self.contacts.mean(axis=0)],
        }


def evaluation_seed(job_seed: int, eval_index: int, n_episodes: int) -> int:
    return EVAL_SEED_OFFSET + job_seed * 7_919_993 + eval_index * n_episodes


def evaluate(learners: Sequence[Learner], opponent: Opponent, game_config: GameConfig, depth: float,
             n_episodes: int, seed: int, action_space_name: str) -> EvalResult:
    """Play one episode in each of ``n_episodes`` games; the learners against ``opponent``."""
    unshaped = GameConfig(mode=game_config.mode, training=game_config.training, reward="common",
                          regions=game_config.regions, region_line=game_config.region_line, max_steps=game_config.max_steps,
                          lives=game_config.lives)
    core = SlimeVolleyCore(n_episodes, unshaped, DepthCurriculum(init_depth=depth, stuck=True), seed=seed)
    if compiled(learners, opponent):
        return _evaluate_compiled(core, learners, opponent, seed)
    seats = [learner.seat for learner in learners]
    opponent_seats = [s for s in range(core.n_players) if s not in seats]
    lengths = np.zeros(n_episodes, dtype=np.int64)
    scores = np.zeros(n_episodes)
    contacts = np.zeros((n_episodes, len(learners)))
    finished = np.zeros(n_episodes, dtype=bool)
    buttons = np.empty((n_episodes, core.n_players, 5), dtype=np.int8)
    for learner in learners:
        learner.start_evaluation()

    obs = core.reset()
    playing = n_episodes  # games whose first episode goes on
    with inference():
        while playing:
            for learner in learners:
                write_buttons(learner.sample(obs[:, learner.seat]), action_space_name, buttons[:, learner.seat])
            opponent.play(obs, opponent_seats, buttons)
            obs, _, _, ended = core.step(buttons)
            if not len(ended):
                continue
            first = ~finished[ended.index]
            games = ended.index[first]
            lengths[games] = ended.length[first]
            scores[games] = ended.score[first, seats[0]]
            contacts[games] = ended.contacts[first][:, seats]
            finished[games] = True
            playing -= len(games)
    return EvalResult(depth=float(depth), lengths=lengths, scores=scores, contacts=contacts)


def _evaluate_compiled(core: SlimeVolleyCore, learners: Sequence[Learner], opponent: Opponent, seed: int) -> EvalResult:
    """:func:`evaluate` in one compiled call; its draws from streams of the evaluation's seed
    (so an evaluation is a pure function of the job's state, as the games' seeds make it)."""
    n = core.n_games
    nets = kernel_networks(learners, opponent)
    lengths = np.zeros(n, dtype=np.int64)
    scores = np.zeros(n)
    contacts = np.zeros((n, len(learners)))
    streams = np.stack([sampling_stream(seed, k) for k in range(len(learners))])
    play.evaluate(float(core.depth), core.reset(), *core.compiled_buffers(), nets["actors"], nets["actor_dims"],
                  nets["act"], nets["discrete"], nets["champions"], nets["random_opponent"], streams,
                  sampling_stream(seed, 7), nets["table"], lengths, scores, contacts)
    return EvalResult(depth=float(core.depth), lengths=lengths, scores=scores, contacts=contacts)
