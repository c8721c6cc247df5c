"""slimebot as one module: the Python API, the gymnasium id and the command line.

    import slimebot

    slimebot.run_sweep("sweeps/smoke.toml", "runs", workers=2)    # slimebot.orchestrator.run_sweep
    sweep = slimebot.load_sweep("runs/smoke")                     # slimebot.results.loaders.load_sweep
    config = slimebot.JobConfig.load("sweeps/jobs/smoke-1v1.toml")
    model, env = slimebot.load_job_model("runs/smoke/<job-id>")    # slimebot.agents.jobmodel.load_job_model
    env = gymnasium.make("slimebot:SlimebotVolley-v0")             # imports this module, which registers it
    python -m slimebot sweep status --results runs                # the slimebot command

All of the code lives under this name: ``slimebot.envs`` (the game and its adapters),
``slimebot.agents`` (a training job), ``slimebot.orchestrator`` (sweeps, workers, the command
line), ``slimebot.results`` (figures and claims) and ``slimebot.runlog`` (the log format, the
floor they stand on). The repository keeps them as its top-level folders (``envs/``,
``agents/``, ...); ``pyproject.toml`` installs each as a subpackage of this one, so a project
with its own ``envs/``, ``agents/`` or ``results/`` package imports its own and slimebot's side
by side. Run from a source checkout (its folder first on ``sys.path``: ``python -m pytest`` or
``python -m slimebot`` there), this package finds them beside its own folder.

Importing this module registers ``SlimebotVolley-v0`` with gymnasium (now or once that is
imported: :mod:`slimebot._gym`) and imports nothing heavy; each name above is imported when
first used.
"""

from __future__ import annotations

import importlib
from pathlib import Path

from slimebot._gym import register_now_or_after_gymnasium

PACKAGES = ("runlog", "envs", "agents", "orchestrator", "results")

# A source checkout: the packages are the repository's folders beside slimebot/ (installed,
# they are inside it, pyproject.toml's package-dir)
_CHECKOUT = Path(__file__).resolve().parent.parent
if not (Path(__file__).resolve().parent / "envs").is_dir() and (_CHECKOUT / "envs" / "__init__.py").is_file():
    __path__.append(str(_CHECKOUT))

# name -> (module, attribute): the API, imported when first used
API = {
    "run_sweep": ("slimebot.orchestrator.sweep_cli", "run_sweep"),
    "load_sweep": ("slimebot.results.loaders", "load_sweep"),
    "JobConfig": ("slimebot.agents.config", "JobConfig"),
    "run_job": ("slimebot.agents.job", "run_job"),
    "load_job_model": ("slimebot.agents.jobmodel", "load_job_model"),
    "ENV_ID": ("slimebot._gym", "ENV_ID"),
}
__all__ = sorted(API)

register_now_or_after_gymnasium()


def __getattr__(name: str):
    if name not in API:
        raise AttributeError(f"module 'slimebot' has no attribute {name!r}")
    module, attribute = API[name]
    value = getattr(importlib.import_module(module), attribute)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted([*globals(), *API])
