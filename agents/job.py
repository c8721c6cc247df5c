"""One training job: self-play PPO with the depth curriculum, from a config to a folder of logs.

:func:`run_job` runs (or resumes) the job whose folder is ``out_dir``
(``docs/log-format.md``)::

    job.toml            the resolved config
    log/                MCAP segments (slimebot.runlog.format.RunLog), one closed per checkpoint
    checkpoints/        ckpt-<step>.pt (slimebot.agents.checkpoint)
    champions/gen-NNNN/ the frozen opponents (slimebot.agents.champions)
    final/              learner.zip (1v1); teammate-1.zip, teammate-2.zip (2v2)

The loop, one rollout at a time (Algorithm 6.3 with self-play)::

    while steps < total_steps:
        if an evaluation is due (every curriculum.eval_every steps):
            evaluate against the champion; if the mean score beats it by more than
            the threshold, the learners become the next champion generation;
            the curriculum takes the mean length: if it reached delta, the depth
            grows by eta (Algorithm 6.3, slimebot.envs.curriculum); with stop_at_eval_length,
            a mean length that long ends the job (its question is answered)
        collect one rollout of every game for every learner (lockstep); PPO-update
        each learner (turn-based: only the one whose turn it is)
        checkpoint every checkpoint_every steps, and on SIGTERM / SIGINT

Everything that happens is a function of the config and of the state saved in a
checkpoint, which is taken at a rollout boundary: policies, optimizers, the SB3 loggers,
the games in mid-episode, every random generator and every counter. A job killed at any
moment and run again from its last checkpoint therefore finishes with the same
parameters and logs the same payloads (wall-clock fields aside) as an uninterrupted run.
"""

from __future__ import annotations

import contextlib
import platform
import signal
import socket
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import asdict, dataclass, field
from importlib import metadata
from pathlib import Path
from typing import Any, Callable

import numpy as np
import tomli_w
import torch

from slimebot.agents.champions import ChampionStore, write_models
from slimebot.agents.checkpoint import load_latest, save_checkpoint, write_atomic
from slimebot.agents.config import JobConfig
from slimebot.agents.evaluation import EvalResult, evaluate, evaluation_seed
from slimebot.agents.learners import Learner, Opponent, Update, make_learners, sampling_stream
from slimebot.agents.live import TENSORBOARD_DIR, TensorBoardStream
from slimebot.agents.portable_floats import check_process, float_state
from slimebot.agents.rollout import GameStream, collect_rollout, compiled
from slimebot.agents.update_threads import update_threads_from_environment
from slimebot.envs.core import GameConfig, SlimeVolleyCore
from slimebot.envs.curriculum import DepthCurriculum
from slimebot.runlog.config_keys import RESUMABLE_KEYS, dotted_items, upgrade_moved_keys
from slimebot.runlog.errors import UserInputError
from slimebot.runlog.format import (CHAMPION, CHAMPIONS_DIR, CHECKPOINTS_DIR, EPISODE, EVAL, FINAL_DIR, INCREMENT, JOB_TOML, LOG_DIR,
                           UPDATE, RunLog)

# 2: the learners' and the opponent's sampling streams (the compiled path) are saved too.
CHECKPOINT_FORMAT = 2
# Game i of a job seeded s has seed s * stride + i: jobs with nearby seeds share no games.
TRAIN_SEED_STRIDE = 1_000_003
RECENT_EPISODES = 100  # SB3's stats window for rollout/ep_len_mean and rollout/ep_rew_mean


class JobInterrupted(Exception):
    """The job stopped on SIGTERM or SIGINT after writing a checkpoint; run it again to resume."""

    def __init__(self, signal_name: str, steps_done: int, checkpoint: Path):
        super().__init__(f"job interrupted by {signal_name} at step {steps_done:,}; checkpoint {checkpoint}")
        self.signal_name = signal_name
        self.steps_done = steps_done
        self.checkpoint = checkpoint


@dataclass
class StopRequest:
    """The signal (``"SIGTERM"`` or ``"SIGINT"``) that asked the job to checkpoint and stop, if any."""

    signal_name: str | None = None


@dataclass
class JobResult:
    out_dir: Path
    job_id: str
    steps_done: int
    depth: float
    champion_generation: int
    last_eval_length: float | None
    final_models: dict[str, Path]
    resumed_from_step: int | None  # the checkpoint's step when the job resumed, else None


@dataclass
class Counters:
    """The job's position; everything here goes into each checkpoint."""

    steps_done: int = 0
    rollouts: int = 0
    episodes: int = 0
    evaluations: int = 0
    champion_generation: int = 0
    last_eval_length: float | None = None
    next_eval_step: int = 0
    finished: bool = False
    recent_lengths: list[int] = field(default_factory=list)  # the last RECENT_EPISODES episodes
    recent_rewards: list[list[float]] = field(default_factory=list)


def run_job(config: JobConfig, out_dir: Path | str, job_id: str | None = None,
            on_progress: Callable[[dict[str, Any]], None] | None = None) -> JobResult:
    """Run the job in ``out_dir``, resuming from its newest valid checkpoint if it has one."""
    out_dir = Path(out_dir)
    # The handlers go in before the job is built: building it (the learners, their
    # optimizers) takes seconds, and a stop asked for meanwhile is the job's to obey.
    with _stop_on_signals() as stop:
        return TrainingJob(config, out_dir, job_id or out_dir.name, stop).run(on_progress)


@contextlib.contextmanager
def _stop_on_signals():
    """SIGTERM / SIGINT ask the job to checkpoint and stop (a second SIGINT stops at once).
    Yields the :class:`StopRequest` the handlers fill in."""
    stop = StopRequest()
    if threading.current_thread() is not threading.main_thread():
        yield stop  # signals are only delivered to the main thread; the caller handles them
        return

    def handler(signum, frame):
        if stop.signal_name is not None and signum == signal.SIGINT:
            raise KeyboardInterrupt
        stop.signal_name = signal.Signals(signum).name

    previous = {s: signal.signal(s, handler) for s in (signal.SIGTERM, signal.SIGINT)}
    try:
        yield stop
    finally:
        for s, h in previous.items():
            signal.signal(s, h)
    # The job finished although a stop was asked for (the signal came during its last
    # rollout): the request is for the caller too (a worker must not claim another job).
    if stop.signal_name is not None:
        signal.raise_signal(signal.Signals[stop.signal_name])


def package_versions() -> dict[str, str]:
    versions = {"python": platform.python_version()}
    for name in ("slimebot", "torch", "stable-baselines3", "numpy", "gymnasium", "mcap"):
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            versions[name] = "unknown"
    return versions


class TrainingJob:
    """The state of one job and the steps of its loop (see the module docstring).

    ``update_threads``: the threads the learners' updates may run in at once (default:
    ``SLIMEBOT_UPDATE_THREADS``, :mod:`slimebot.agents.update_threads`); the same bits either way.
    """

    def __init__(self, config: JobConfig, out_dir: Path, job_id: str, stop: StopRequest | None = None,
                 update_threads: int | None = None):
        self.config = config
        self.out_dir = out_dir
        self.job_id = job_id
        self.stop = stop if stop is not None else StopRequest()
        self.checkpoint_dir = out_dir / CHECKPOINTS_DIR
        self.champions = ChampionStore(out_dir / CHAMPIONS_DIR)
        self.counters = Counters(next_eval_step=config.curriculum.eval_every)

        try:
            check_process(config.portable_floats, config.name)
        except ValueError as err:
            # check_process stays a plain ValueError for Python callers (test_fingerprint pins
            # it); for a job, its two refusals are the job file's input: one line, exit 2
            raise UserInputError(str(err)) from None
        torch.set_num_threads(config.torch_threads)
        torch.manual_seed(config.seed)
        np.random.seed(config.seed)  # SB3's minibatch shuffling draws from numpy's global generator
        self.rng = np.random.default_rng(config.seed)  # the random opponent's buttons
        env = config.env
        self.game_config = GameConfig(mode=config.mode, training=env.training, reward=env.reward,
                                      regions=config.region_axis, region_line=env.region_line, shaping=env.shaping)
        core = SlimeVolleyCore(env.n_games, self.game_config, DepthCurriculum(config.curriculum),
                               seed=config.seed * TRAIN_SEED_STRIDE)
        self.games = GameStream.start(core)
        self.learners: list[Learner] = list(make_learners(config, core.obs_dim))
        self.opponent = Opponent(env.action_space, self.rng, stream=sampling_stream(config.seed, 7))
        threads = min(update_threads_from_environment() if update_threads is None else update_threads, len(self.learners))
        # the learners' updates in threads, where each runs compiled (it releases the GIL)
        parallel = threads > 1 and not config.turn_based.enabled and all(l.trains_beside_others for l in self.learners)
        self.update_threads = threads if parallel else 1
        self.update_pool = ThreadPoolExecutor(threads, thread_name_prefix="update") if parallel else None
        self._log: RunLog | None = None  # opened by start()
        self.live: TensorBoardStream | None = None  # config.tensorboard: live scalars (slimebot.agents.live)
        self._started = time.monotonic()
        self._start_step = 0

    @property
    def log(self) -> RunLog:
        """The job's run log, open from :meth:`start` on."""
        if self._log is None:
            raise RuntimeError("the job's log is not open: call start() (run() does) before stepping the job")
        return self._log

    @property
    def stop_requested(self) -> str | None:
        """The signal that asked the job to stop, if one did: it checkpoints after this rollout."""
        return self.stop.signal_name

    @property
    def curriculum(self) -> DepthCurriculum:
        return self.games.core.curriculum

    # --- the loop -------------------------------------------------------------------
    def run(self, on_progress=None) -> JobResult:
        """Start or resume (:meth:`start`), then loop to the end (the module docstring)."""
        resumed_from = self.start()
        try:
            return self._run(resumed_from, on_progress)
        finally:
            if self.live is not None:
                self.live.close()
            self.release_threads()

    def release_threads(self) -> None:
        """End the update threads, if any (:meth:`run` does at its end; a caller that steps the
        job itself, as ``slimebot bench train`` does, calls it when done)."""
        if self.update_pool is not None:
            self.update_pool.shutdown()

    def _start_live(self) -> None:
        self.live = TensorBoardStream(self.out_dir / TENSORBOARD_DIR, [l.name for l in self.learners],
                                      self.counters.steps_done)
        for learner in self.learners:
            learner.add_log_output(self.live.log_output(learner.name))

    def _run(self, resumed_from: int | None, on_progress) -> JobResult:
        c, config = self.counters, self.config
        if c.finished and c.steps_done < config.total_steps and not self._answered():
            c.finished = False  # resumed with a larger budget: go on
        if not c.finished and config.tensorboard:
            self._start_live()
        if not c.finished:
            self._start_step, self._started = c.steps_done, time.monotonic()
            next_checkpoint = (c.steps_done // config.checkpoint_every + 1) * config.checkpoint_every
            last_checkpoint = resumed_from or 0  # the step the newest checkpoint on disk holds
            while True:
                if c.steps_done >= c.next_eval_step:
                    self.evaluate()
                if c.steps_done >= config.total_steps or self._answered():
                    break
                self.rollout_and_update()
                if self.stop_requested or c.steps_done >= next_checkpoint:
                    path = self._checkpoint()
                    last_checkpoint = c.steps_done
                    next_checkpoint = (c.steps_done // config.checkpoint_every + 1) * config.checkpoint_every
                    if self.stop_requested:
                        raise JobInterrupted(self.stop_requested, c.steps_done, path)
                if on_progress is not None:
                    on_progress(self.progress(last_checkpoint))
            self._finish()
            if on_progress is not None:
                on_progress(self.progress(c.steps_done))
        return JobResult(
            out_dir=self.out_dir, job_id=self.job_id, steps_done=c.steps_done, depth=self.curriculum.depth,
            champion_generation=c.champion_generation, last_eval_length=c.last_eval_length,
            final_models={l.name: self.out_dir / FINAL_DIR / f"{l.name}.zip" for l in self.learners},
            resumed_from_step=resumed_from,
        )

    def _answered(self) -> bool:
        """Whether the job's question is answered: with ``stop_at_eval_length``, an evaluation
        has reached it (the job ends there, and a raised budget does not restart it)."""
        stop, last = self.config.stop_at_eval_length, self.counters.last_eval_length
        return stop > 0 and last is not None and last >= stop

    def progress(self, checkpoint_step: int) -> dict[str, Any]:
        c = self.counters
        elapsed = time.monotonic() - self._started
        return {
            "steps_done": c.steps_done, "steps_total": self.config.total_steps, "depth": self.curriculum.depth,
            "last_eval_length": c.last_eval_length, "champion_generation": c.champion_generation,
            "steps_per_s": (c.steps_done - self._start_step) / elapsed if elapsed > 0 else 0.0,
            "checkpoint_step": checkpoint_step,
        }

    def _trainable(self) -> list[Learner]:
        """Who is updated after this rollout: everyone, or (turn-based) the one whose turn it is."""
        tb = self.config.turn_based
        if not tb.enabled:
            return self.learners
        return [self.learners[(self.counters.rollouts // tb.swap_every) % len(self.learners)]]

    def rollout_and_update(self) -> None:
        """One rollout of every game, its episodes logged, then the update of each learner whose turn it is."""
        c, config = self.counters, self.config
        t0 = time.perf_counter()
        rollout = collect_rollout(self.games, self.learners, self.opponent, config.ppo.rollout_steps,
                                  config.env.action_space, c.steps_done)
        c.steps_done += rollout.steps
        depth = self.curriculum.depth
        for episode in rollout.episodes:
            c.episodes += 1
            self.log.write(EPISODE, {
                "step": episode.step, "episode": c.episodes, "length": episode.length, "depth": depth,
                "reward": episode.reward, "contacts": episode.contacts, "region_steps": episode.region_steps,
            })
            c.recent_lengths.append(episode.length)
            c.recent_rewards.append(episode.reward)
        del c.recent_lengths[:-RECENT_EPISODES], c.recent_rewards[:-RECENT_EPISODES]
        if self.live is not None:
            ended = [e.length for e in rollout.episodes]
            self.live.scalars({"curriculum/depth": depth,
                               "episode/length_mean": float(np.mean(ended)) if ended else None}, c.steps_done)
        collect_s = time.perf_counter() - t0
        trainable = self._trainable()
        if self.update_pool is not None and len(trainable) > 1:
            for learner in trainable:  # numpy's global draws in the learners' order, as one after another makes them
                learner.draw_update()
            updates = list(self.update_pool.map(self._train, trainable))
        else:
            updates = [self._train(learner) for learner in trainable]
        for learner, (update, train_s) in zip(trainable, updates):
            wall = {**update.wall, "fps": rollout.steps / (collect_s + train_s), "collect_s": collect_s, "train_s": train_s}
            self.log.write(UPDATE, {"step": c.steps_done, "agent": learner.name, "values": update.values, "wall": wall})
        c.rollouts += 1

    def _train(self, learner: Learner) -> tuple[Update, float]:
        """One learner's update on the rollout just collected, and its wall seconds."""
        c = self.counters
        t0 = time.perf_counter()
        records: dict[str, Any] = {}  # logged with the update's own values, as SB3's learn logs them
        if c.recent_lengths:
            records["rollout/ep_len_mean"] = float(np.mean(c.recent_lengths))
            k = self.learners.index(learner)
            records["rollout/ep_rew_mean"] = float(np.mean([r[k] for r in c.recent_rewards]))
        records["time/iterations"] = c.rollouts + 1
        update = learner.train(c.steps_done, self.config.total_steps, records)
        return update, time.perf_counter() - t0

    def evaluate(self) -> EvalResult:
        """Evaluate against the champion; the result decides the champion, then the depth."""
        c, config = self.counters, self.config
        c.evaluations += 1
        n = config.curriculum.eval_episodes
        t0 = time.perf_counter()
        opponent = Opponent(config.env.action_space, np.random.default_rng([config.seed, c.evaluations]),
                            self.opponent.policies)
        result = evaluate(self.learners, opponent, self.game_config, self.curriculum.depth, n,
                          evaluation_seed(config.seed, c.evaluations, n), config.env.action_space)
        c.last_eval_length = result.mean_length
        c.next_eval_step = (c.steps_done // config.curriculum.eval_every + 1) * config.curriculum.eval_every
        self.log.write(EVAL, {**result.payload(c.steps_done), "champion_generation": c.champion_generation,
                              "wall": {"seconds": time.perf_counter() - t0}})
        if result.mean_score > config.selfplay.champion_threshold:
            c.champion_generation += 1
            self.opponent.policies = [l.frozen_policy() for l in self.learners]
            self.champions.save(c.champion_generation, self.learners)
            self.log.write(CHAMPION, {"step": c.steps_done, "generation": c.champion_generation,
                                      "score": result.mean_score})
        if self.live is not None:
            self.live.scalars({"eval/mean_length": result.mean_length, "eval/mean_score": result.mean_score,
                               "selfplay/champion_generation": c.champion_generation}, c.steps_done)
        old_depth = self.curriculum.depth
        if self.curriculum.after_evaluation(result.mean_length):
            self.log.write(INCREMENT, {"step": c.steps_done, "old_depth": old_depth, "new_depth": self.curriculum.depth,
                                       "eval_mean_length": result.mean_length})
        return result

    def _finish(self) -> None:
        for learner in self.learners:  # a turn-based learner's last update may be older than the job's last step
            learner.steps_done = self.counters.steps_done
        write_models(self.out_dir / FINAL_DIR, self.learners)
        self.counters.finished = True
        self._checkpoint()

    # --- checkpoints ----------------------------------------------------------------
    def _checkpoint(self) -> Path:
        """Close the log segment, then save everything; the checkpoint covers the closed segments."""
        closed = self.log.close_segment()
        state = {
            "format": CHECKPOINT_FORMAT,
            "config": self.config.to_dict(),
            "counters": asdict(self.counters),
            "learners": [l.get_state() for l in self.learners],
            "champions": None if self.opponent.policies is None else [p.state_dict() for p in self.opponent.policies],
            "games": self.games.get_state(),
            "rng": {"numpy_global": np.random.get_state(), "torch": torch.get_rng_state(),
                    "opponent": self.rng.bit_generator.state, "opponent_stream": self.opponent.stream.copy()},
            "log_segments": closed,
        }
        return save_checkpoint(self.checkpoint_dir, self.counters.steps_done, state)

    def start(self) -> int | None:
        """Restore the newest valid checkpoint if any; write ``job.toml``; open the log
        accordingly. Returns the checkpoint's step (None: a fresh start). :meth:`run` calls
        it; a caller that steps the job itself (``slimebot bench train``) calls it first."""
        loaded = load_latest(self.checkpoint_dir) if self.checkpoint_dir.is_dir() else None
        if loaded is not None:
            state, path = loaded
            self._check_same_job(state["config"], path)
        self.out_dir.mkdir(parents=True, exist_ok=True)
        write_atomic(self.out_dir / JOB_TOML, tomli_w.dumps(self.config.to_dict()).encode())
        payload = {"config": self.config.to_dict(), "versions": package_versions(), "compute": self.compute_paths(),
                   "wall": {"host": socket.gethostname(), "floats": float_state()}}
        if loaded is None:
            self._log = RunLog.resume(self.out_dir / LOG_DIR, self.job_id, payload, closed=0)
            self.champions.discard_after(0)
            return None
        self._set_state(state)
        self._log = RunLog.resume(self.out_dir / LOG_DIR, self.job_id, payload, closed=state["log_segments"])
        self.champions.discard_after(self.counters.champion_generation)
        return self.counters.steps_done

    def compute_paths(self) -> dict[str, str]:
        """Which code runs each phase: the compiled kernels where they serve the policies, else torch."""
        played = "compiled" if compiled(self.learners, self.opponent) else "torch"
        updates = {type(getattr(l, "update", None)).__name__ for l in self.learners}
        return {"rollout": played, "evaluation": played,
                "update": "compiled" if updates == {"CompiledUpdate"} else "torch",
                "update_threads": str(self.update_threads)}

    def _check_same_job(self, saved: dict[str, Any], path: Path) -> None:
        saved, now = dotted_items(upgrade_moved_keys(saved)), dotted_items(self.config.to_dict())
        differ = sorted(k for k in set(saved) | set(now) if k not in RESUMABLE_KEYS and saved.get(k) != now.get(k))
        if differ:
            raise UserInputError(f"{self.out_dir} holds a checkpoint ({path.name}) of another job config "
                                 f"(differs in {', '.join(differ)}); use the same config or another --out folder")

    def _set_state(self, state: dict[str, Any]) -> None:
        if state.get("format") != CHECKPOINT_FORMAT:
            raise UserInputError(f"{self.out_dir}: checkpoint format {state.get('format')!r} is not {CHECKPOINT_FORMAT} "
                                 "(written by another slimebot version: resume it with that version, or use another --out)")
        self.counters = Counters(**state["counters"])
        for learner, saved in zip(self.learners, state["learners"]):
            learner.set_state(saved)
        if state["champions"] is not None:
            self.opponent.policies = [learner.frozen_policy(saved)
                                      for learner, saved in zip(self.learners, state["champions"])]
        self.games.set_state(state["games"])
        np.random.set_state(state["rng"]["numpy_global"])
        torch.set_rng_state(state["rng"]["torch"])
        self.rng.bit_generator.state = state["rng"]["opponent"]
        self.opponent.stream[:] = state["rng"]["opponent_stream"]

