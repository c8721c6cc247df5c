"""What plays a side in a replay: trained models found from a path, or random buttons.

A path given to ``slimebot replay`` may be:

- a job folder (``job.toml``, ``final/``, ``champions/``; ``docs/log-format.md``): its
  final models;
- a folder of models: ``final/`` or ``champions/gen-NNNN/`` (``learner.zip`` for 1v1,
  ``teammate-1.zip`` and ``teammate-2.zip`` for 2v2);
- one model ``.zip`` (``stable_baselines3.PPO.load``); ``teammate-1.zip`` or
  ``teammate-2.zip`` brings its partner from the same folder, any other 2v2 model plays
  both seats of its team.

The mode of a model is read from its observation space (18 numbers: 1v1, 30: 2v2), its
action encoding from its action space, so a model of the wrong mode is caught before any
step is played.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from gymnasium import spaces
from stable_baselines3 import PPO
from stable_baselines3.common.policies import BasePolicy

from slimebot.agents.champions import ChampionStore
from slimebot.agents.config import JobConfig
from slimebot.envs.actions import N_BUTTONS, N_DISCRETE, random_buttons, to_buttons
from slimebot.runlog.errors import UserInputError
from slimebot.runlog.format import AGENT_NAMES, CHAMPIONS_DIR, FINAL_DIR, INCREMENT, JOB_TOML, LOG_DIR, read_log_dir
from slimebot.runlog.game import MODES, OBS_DIM

OBS_DIM_TO_MODE = {dim: mode for mode, dim in OBS_DIM.items()}


@dataclass
class Side:
    """One side of the court: a policy per seat (front first), or random buttons (``policies`` None)."""

    name: str  # what the video's header and the scene call it
    policies: list[BasePolicy] | None = None
    mode: str | None = None  # None: random buttons fit either mode
    action_space: str = "multibinary"

    @classmethod
    def random(cls) -> "Side":
        return cls(name="random buttons")

    def buttons(self, obs: np.ndarray, rng: np.random.Generator, deterministic: bool) -> np.ndarray:
        """Buttons [N, seats, 5] for this side's seats from their observations [N, seats, obs_dim]."""
        if self.policies is None:
            return random_buttons(rng, obs.shape[:2])
        out = np.empty((*obs.shape[:2], N_BUTTONS), dtype=np.int8)
        for k in range(obs.shape[1]):
            policy = self.policies[k % len(self.policies)]  # one model for a 2v2 team plays both seats
            actions, _ = policy.predict(obs[:, k], deterministic=deterministic)
            out[:, k] = to_buttons(np.asarray(actions).astype(np.int64), self.action_space)
        return out


def load_model(path: Path) -> tuple[BasePolicy, str, str]:
    """One model file: (its policy, its mode, its action encoding). Errors name the file."""
    if not path.is_file():
        raise FileNotFoundError(f"model file {path} does not exist")
    try:
        model = PPO.load(path, device="cpu")
    except Exception as err:  # a zip that is not an SB3 model fails in many ways
        raise UserInputError(f"{path} is not a stable-baselines3 PPO model: {type(err).__name__}: {err}") from err
    shape = model.observation_space.shape
    mode = OBS_DIM_TO_MODE.get(shape[0]) if shape is not None and len(shape) == 1 else None
    if mode is None:
        raise UserInputError(f"{path}: observations of shape {shape} are neither 1v1 (18 numbers) nor 2v2 (30)")
    space = model.action_space
    if isinstance(space, spaces.MultiBinary) and space.n == N_BUTTONS:
        encoding = "multibinary"
    elif isinstance(space, spaces.Discrete) and space.n == N_DISCRETE:
        encoding = "discrete"
    else:
        raise UserInputError(f"{path}: action space {space} is neither MultiBinary(5) nor Discrete(18)")
    model.policy.set_training_mode(False)
    return model.policy, mode, encoding


def model_files(path: Path) -> list[Path]:
    """The model file(s) a path stands for (see the module docstring)."""
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"{path} does not exist (expected a job folder, a folder of models or a model .zip)")
    if path.is_file():
        if path.suffix != ".zip":
            raise UserInputError(f"{path}: a model file is a stable-baselines3 .zip")
        pair = [path.with_name(f"{name}.zip") for name in AGENT_NAMES["2v2"]]
        return pair if path in pair and all(p.is_file() for p in pair) else [path]
    folder = path / FINAL_DIR if (path / JOB_TOML).is_file() or (path / FINAL_DIR).is_dir() else path
    if (path / JOB_TOML).is_file() and not folder.is_dir():
        raise FileNotFoundError(f"job folder {path} has no {FINAL_DIR}/ models yet (has the job finished?)")
    for mode in MODES:
        files = [folder / f"{name}.zip" for name in AGENT_NAMES[mode]]
        if all(f.is_file() for f in files):
            return files
    expected = " or ".join(" + ".join(f"{n}.zip" for n in AGENT_NAMES[m]) for m in MODES)
    raise FileNotFoundError(f"{folder} holds no models ({expected})")


def load_side(path: Path, name: str | None = None) -> Side:
    """The side that the models at ``path`` play; both teammates must agree in mode and actions."""
    files = model_files(path)
    loaded = [load_model(f) for f in files]
    modes = {mode for _, mode, _ in loaded}
    encodings = {encoding for _, _, encoding in loaded}
    if len(modes) > 1 or len(encodings) > 1:
        raise UserInputError(f"{path}: the models {', '.join(map(str, files))} disagree in mode or action space "
                             f"({', '.join(sorted(modes | encodings))})")
    return Side(name=name or describe(files), policies=[policy for policy, _, _ in loaded],
                mode=modes.pop(), action_space=encodings.pop())


def describe(files: list[Path]) -> str:
    """A short name for a set of model files: ``<job> final``, ``<job> champion gen-0003``."""
    folder = files[0].parent
    if folder.name == FINAL_DIR:
        return f"{folder.parent.name} final"
    if folder.parent.name == CHAMPIONS_DIR:
        return f"{folder.parent.parent.name} champion {folder.name}"
    return files[0].stem if len(files) == 1 else folder.name


def job_folder(path: Path) -> Path | None:
    """The job folder a path belongs to: itself, or the job above its ``final/`` or champion."""
    path = Path(path).resolve()
    for candidate in (path, *list(path.parents)[:3]):
        if (candidate / JOB_TOML).is_file():
            return candidate
    return None


def latest_champion(job: Path) -> Path:
    """The newest champion generation of a job; ``FileNotFoundError`` when it has none."""
    store = ChampionStore(job / CHAMPIONS_DIR)
    generations = store.generations()
    if not generations:
        raise FileNotFoundError(f"job {job} has no champion yet ({job / CHAMPIONS_DIR} is empty); "
                                f"use --opponent random or --opponent MODEL")
    return store.path(generations[-1])


def champion_side(job: Path) -> Side:
    gen = latest_champion(job)
    return load_side(gen, name=f"champion {gen.name}")


def final_depth(job: Path, config: JobConfig) -> float:
    """The depth a job ended at: its last logged increment, else its starting depth."""
    depth = config.curriculum.start_depth
    last_step = -1
    for record in read_log_dir(job / LOG_DIR, [INCREMENT]):
        if record.payload["step"] >= last_step:
            last_step, depth = record.payload["step"], float(record.payload["new_depth"])
    return depth

