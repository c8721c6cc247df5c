"""Rollout collection: every learner's buffer filled from the same batched games, in lockstep.

One step of the games serves every seat at once: each learner samples actions for its
own seat in all N games (one forward pass), the opponent plays the other seats, the
core steps, and each learner's buffer receives its own seat's observation, action,
reward and episode start. After ``n_steps`` steps each buffer holds ``n_steps x N``
samples and its returns are computed; the job then calls each learner's ``train``.
It speaks to each learner through :class:`slimebot.agents.learners.Learner` (``start_rollout``,
``act``, ``bootstrap``, ``store``, ``end_rollout``) and never touches stable-baselines3.

The loop does what stable-baselines3's ``OnPolicyAlgorithm.collect_rollouts`` does for
one agent, including the bootstrap of episodes cut by the time limit (their final
reward gains gamma times the value of the final observation).

Two paths do it. Where every learner's policy and the opponent are ones the kernels serve
(:attr:`Learner.networks`, :attr:`Opponent.compiled`: a job's MLP policies), the whole
rollout is one compiled call (:func:`slimebot.agents.kernels.play.rollout`), its draws
from the learners' and the opponent's counter-based streams, and each learner's buffer is
filled from it at once (:meth:`Learner.store_rollout`). Otherwise the Python loop below
steps the games through each learner's torch forward pass (:func:`collect_rollout`'s
second half). The two give different bits (other sampling streams, other arithmetic);
each is the same on every run, and the compiled one on every CPU.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Sequence

import numpy as np

from slimebot.agents.kernels import play
from slimebot.agents.kernels.networks import Networks
from slimebot.agents.learners import Learner, Opponent, RolloutArrays, inference
from slimebot.envs.actions import DISCRETE_TO_BUTTONS, write_buttons
from slimebot.envs.core import EpisodeStats, SlimeVolleyCore


@dataclass
class GameStream:
    """The training games and what the next step needs: the current observation and starts."""

    core: SlimeVolleyCore
    obs: np.ndarray  # [N, P, obs_dim], float32
    episode_starts: np.ndarray  # [N] float32: 1 where the current observation begins an episode

    @classmethod
    def start(cls, core: SlimeVolleyCore) -> "GameStream":
        """A new core's games are already served (their first episode begins): play on from there."""
        obs = core.observations().astype(np.float32)
        return cls(core, obs, np.ones(core.n_games, dtype=np.float32))

    def get_state(self) -> dict:
        return {"core": self.core.get_state(), "obs": self.obs.copy(), "episode_starts": self.episode_starts.copy()}

    def set_state(self, state: dict) -> None:
        self.core.set_state(state["core"])
        self.obs = np.asarray(state["obs"], dtype=np.float32).copy()
        self.episode_starts = np.asarray(state["episode_starts"], dtype=np.float32).copy()


@dataclass
class FinishedEpisode:
    """One training episode that ended during the rollout, at global step ``step``."""

    step: int
    length: int
    reward: list[float]  # per learner
    contacts: list[float]
    region_steps: list[float]


@dataclass
class RolloutResult:
    episodes: list[FinishedEpisode] = field(default_factory=list)
    steps: int = 0  # game steps summed over the games


def compiled(learners: Sequence[Learner], opponent: Opponent) -> bool:
    """Whether the compiled path plays these learners against this opponent."""
    return all(learner.networks is not None for learner in learners) and opponent.compiled


def collect_rollout(games: GameStream, learners: Sequence[Learner], opponent: Opponent, n_steps: int,
                    action_space_name: str, steps_before: int) -> RolloutResult:
    """Fill each learner's rollout buffer with ``n_steps`` steps of all games."""
    if compiled(learners, opponent):
        return _collect_compiled(games, learners, opponent, n_steps, steps_before)
    core = games.core
    n = core.n_games
    learner_seats = [learner.seat for learner in learners]
    opponent_seats = [s for s in range(core.n_players) if s not in learner_seats]
    max_steps = core.config.max_steps
    buttons = np.empty((n, core.n_players, 5), dtype=np.int8)
    result = RolloutResult()
    for learner in learners:
        learner.start_rollout()

    with inference():
        for t in range(n_steps):
            obs = games.obs
            sampled = []
            for learner in learners:
                step = learner.act(obs[:, learner.seat])
                write_buttons(step.actions, action_space_name, buttons[:, learner.seat])
                sampled.append(step)
            opponent.play(obs, opponent_seats, buttons)

            next_obs, reward, done, ended = core.step(buttons)
            reward = reward.astype(np.float32)
            if len(ended):
                truncated = ended.index[ended.length >= max_steps]
                if len(truncated):
                    cut = ended.length >= max_steps
                    for learner in learners:
                        reward[truncated, learner.seat] += learner.bootstrap(ended.final_obs[cut, learner.seat])
                result.episodes += _finished(ended, learner_seats, steps_before + (t + 1) * n)

            for learner, step in zip(learners, sampled):
                learner.store(obs[:, learner.seat], step, reward[:, learner.seat], games.episode_starts)
            games.obs = next_obs
            games.episode_starts = done.astype(np.float32)

    for learner in learners:
        learner.end_rollout(games.obs[:, learner.seat], games.episode_starts)
    result.steps = n_steps * n
    return result


def _finished(ended: EpisodeStats, seats: list[int], step: int) -> list[FinishedEpisode]:
    return [
        FinishedEpisode(
            step=step,
            length=int(ended.length[k]),
            reward=[float(ended.reward[k, s]) for s in seats],
            contacts=[float(ended.contacts[k, s]) for s in seats],
            region_steps=[float(ended.region_steps[k, s]) for s in seats],
        )
        for k in range(len(ended))
    ]


def learner_networks(learners: Sequence[Learner]) -> list[Networks]:
    """Every learner's compiled networks (the path is compiled: :func:`compiled`)."""
    nets = [learner.networks for learner in learners]
    if any(n is None for n in nets):
        raise ValueError("a learner's policy is not one the kernels serve: use the torch path")
    return [n for n in nets if n is not None]


def kernel_networks(learners: Sequence[Learner], opponent: Opponent) -> dict:
    """The learners' and the opponent's networks as the kernels take them (stacked rows)."""
    nets = learner_networks(learners)
    first = nets[0]
    champions = (np.stack([n.actor for n in opponent.networks]) if opponent.networks is not None
                 else np.zeros((len(learners), first.actor.size), dtype=np.float32))
    return {"actors": np.stack([n.actor for n in nets]), "actor_dims": first.actor_dims,
            "critics": np.stack([n.critic for n in nets]), "critic_dims": first.critic_dims, "act": first.act, "discrete": first.discrete, "champions": champions,
            "random_opponent": opponent.networks is None, "table": DISCRETE_TO_BUTTONS}


def _collect_compiled(games: GameStream, learners: Sequence[Learner], opponent: Opponent, n_steps: int,
                      steps_before: int) -> RolloutResult:
    core = games.core
    n, p, d = core.n_games, core.n_players, core.obs_dim
    nets = kernel_networks(learners, opponent)
    n_learners, width = len(learners), nets["actor_dims"][-1]
    action_width = 1 if nets["discrete"] else width
    buf = {name: np.empty((n_learners, n_steps, n), dtype=np.float32)
           for name in ("rewards", "values", "log_probs", "advantages", "returns")}
    buf_obs = np.empty((n_learners, n_steps, n, d), dtype=np.float32)
    buf_actions = np.empty((n_learners, n_steps, n, action_width), dtype=np.float32)
    buf_starts = np.empty((n_steps, n), dtype=np.float32)
    capacity = n_steps * n
    ep_step, ep_game, ep_length = (np.empty(capacity, dtype=np.int64) for _ in range(3))
    ep_reward, ep_contacts, ep_region = (np.empty((capacity, p)) for _ in range(3))
    streams = np.stack([learner.stream for learner in learners])
    ended = play.rollout(  # type: ignore[call-arg]  # numba's Dispatcher stub declares no arguments
        n_steps, float(core.depth), games.obs, games.episode_starts, *core.compiled_buffers(),
        nets["actors"], nets["actor_dims"], nets["critics"], nets["critic_dims"], nets["act"], nets["discrete"], nets["champions"], nets["random_opponent"],
        streams, opponent.stream, nets["table"], learners[0].gamma, learners[0].gae_lambda, core.config.max_steps,
        buf_obs, buf_actions, buf["rewards"], buf_starts, buf["values"], buf["log_probs"], buf["advantages"],
        buf["returns"], ep_step, ep_game, ep_length, ep_reward, ep_contacts, ep_region)
    for k, learner in enumerate(learners):
        learner.stream[:] = streams[k]
        learner.store_rollout(RolloutArrays(buf_obs[k], buf_actions[k], buf["rewards"][k], buf_starts, buf["values"][k],
                                            buf["log_probs"][k], buf["advantages"][k], buf["returns"][k]))
    seats = [learner.seat for learner in learners]
    result = RolloutResult(steps=n_steps * n)
    result.episodes = [
        FinishedEpisode(step=steps_before + int(ep_step[k]) * n, length=int(ep_length[k]),
                        reward=[float(ep_reward[k, s]) for s in seats], contacts=[float(ep_contacts[k, s]) for s in seats],
                        region_steps=[float(ep_region[k, s]) for s in seats])
        for k in range(ended)
    ]
    return result
