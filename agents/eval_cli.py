"""``slimebot eval JOB_DIR --depths 0 4 8 12 16 20 24 [--episodes N]``: a trained job's final
policy evaluated at chosen depths, as the job's own evaluation does it.

The thesis assumes no forgetting (section 6.3: a policy that moved on to a wider court still
plays the earlier ones); chapter 8 never measures it. This command measures it: the job's
final models (``final/``) play ``N`` games at each depth (default: the job's
``curriculum.eval_episodes``) against the job's last champion (random buttons if it never
had one, as its first evaluations did), with :func:`slimebot.agents.evaluation.evaluate`, the same
unshaped scoring and stochastic actions. Each depth's result is one ``/eval/recall``
message (the fields of ``/eval``, and ``trained_depth``: where the job's training ended), in
a new segment under ``JOB_DIR/recall/`` (``docs/log-format.md``); the loaders read it and the
``no-forgetting`` claim uses it. The games are seeded from the job's seed and the depth's
place in the list, apart from the training's and the evaluations' games, so a rerun gives
the same numbers. A job that sets ``portable_floats`` is evaluated with them too (set before
torch loads, as ``slimebot train`` does), so that its recall numbers are the same on any
x86-64 CPU with AVX2; each payload records the process's floats (``wall.floats``).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from slimebot.agents.config import JobConfig, read_toml
from slimebot.agents.portable_floats import pin_this_process
from slimebot.runlog.errors import UserInputError
from slimebot.runlog.format import AGENT_NAMES, CHAMPIONS_DIR, FINAL_DIR, JOB_TOML, RECALL, RECALL_DIR, RunLog, closed_segments
from slimebot.runlog.game import MAX_DEPTH

RECALL_EVAL_INDEX = 1_000_000   # evaluation numbers far past any job's own (their games' seeds differ)
DEFAULT_DEPTHS = (0.0, 4.0, 8.0, 12.0, 16.0, 20.0, 24.0)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("job_dir", type=Path, metavar="JOB_DIR", help="a job folder with final/ (a finished job)")
    parser.add_argument("--depths", type=float, nargs="+", default=list(DEFAULT_DEPTHS),
                        help=f"depths to evaluate at (default: {' '.join(f'{d:g}' for d in DEFAULT_DEPTHS)})")
    parser.add_argument("--episodes", type=int, default=None,
                        help="games per depth (default: the job's curriculum.eval_episodes)")


def main(args: argparse.Namespace) -> int:
    if (args.job_dir / JOB_TOML).is_file() and JobConfig.of_job(args.job_dir).portable_floats:
        pin_this_process()  # read when torch loads: before evaluate_saved imports it
    for payload in evaluate_saved(args.job_dir, args.depths, args.episodes):
        print(f"depth {payload['depth']:g}: mean length {payload['mean_length']:.0f} over {payload['n_episodes']} games "
              f"(mean score {payload['mean_score']:+.2f})")
    return 0


def evaluate_saved(job_dir: Path | str, depths, episodes: int | None = None) -> list[dict]:
    """Evaluate ``job_dir``'s final policy at each depth; log and return the ``/eval/recall`` payloads.

    A job with ``portable_floats`` is refused (``ValueError`` naming the fix) in a process
    whose torch was loaded without them."""
    import numpy as np
    import torch

    from slimebot.agents.champions import ChampionStore
    from slimebot.agents.evaluation import evaluate, evaluation_seed
    from slimebot.agents.job import package_versions
    from slimebot.agents.learners import Opponent, load_learner
    from slimebot.agents.portable_floats import check_process, float_state
    from slimebot.agents.replay.models import final_depth
    from slimebot.envs.core import GameConfig

    job_dir = Path(job_dir)
    if not (job_dir / FINAL_DIR).is_dir():
        raise FileNotFoundError(f"{job_dir} has no final model ({FINAL_DIR}/): only a finished job can be evaluated")
    config = JobConfig.of_job(job_dir)
    names = AGENT_NAMES[config.mode]
    missing = [n for n in names if not (job_dir / FINAL_DIR / f"{n}.zip").is_file()]
    if missing:
        raise FileNotFoundError(f"{job_dir} has no final model for {', '.join(missing)} in {FINAL_DIR}/: "
                                "only a finished job can be evaluated")
    bad = [d for d in depths if not 0.0 <= d <= MAX_DEPTH]
    if bad or (episodes is not None and episodes < 1):
        raise UserInputError(f"depths must lie in [0, {MAX_DEPTH:g}] and --episodes be at least 1 (got {bad or episodes})")
    check_process(config.portable_floats, config.name)
    torch.set_num_threads(config.torch_threads)   # the job's own: the thread count moves the bits, as in training
    floats = float_state()
    learners = [load_learner(job_dir / FINAL_DIR / f"{n}.zip", n, seat) for seat, n in enumerate(names)]
    step = learners[0].steps_done
    store = ChampionStore(job_dir / CHAMPIONS_DIR)
    generation = max(store.generations(), default=0)
    champion = ([load_learner(store.path(generation) / f"{n}.zip", n, seat).frozen_policy() for seat, n in enumerate(names)]
                if generation else None)
    env = config.env
    game_config = GameConfig(mode=config.mode, training=env.training, reward=env.reward, regions=config.region_axis,
                             region_line=env.region_line, shaping=env.shaping)
    n = episodes or config.curriculum.eval_episodes
    trained = final_depth(job_dir, config)

    log_dir = job_dir / RECALL_DIR
    log = RunLog(log_dir, job_dir.name, {"config": read_toml(job_dir / JOB_TOML, JOB_TOML), "versions": package_versions()},
                 next_segment=len(closed_segments(log_dir)) + 1)
    payloads = []
    for i, depth in enumerate(depths):
        index = RECALL_EVAL_INDEX + i
        opponent = Opponent(env.action_space, np.random.default_rng([config.seed, index]), champion)
        seed = evaluation_seed(config.seed, index, n)
        torch.manual_seed(seed)   # the policies sample their actions from torch's generator
        t0 = time.perf_counter()
        result = evaluate(learners, opponent, game_config, float(depth), n, seed, env.action_space)
        payload = {**result.payload(step), "trained_depth": trained, "champion_generation": generation,
                   "wall": {"seconds": time.perf_counter() - t0, "floats": floats}}
        log.write(RECALL, payload)
        payloads.append(payload)
    log.close_segment()
    return payloads
