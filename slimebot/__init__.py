"""slimebot as one module: the Python API, the gymnasium id and the command line.

    import slimebot

    slimebot.run_sweep("sweeps/smoke.toml", "runs", workers=2)    # orchestrator.run_sweep
    sweep = slimebot.load_sweep("runs/smoke")                     # results.loaders.load_sweep
    config = slimebot.JobConfig.load("sweeps/jobs/smoke-1v1.toml")
    model, env = slimebot.load_job_model("runs/smoke/<job-id>")    # agents.jobmodel.load_job_model
    env = gymnasium.make("slimebot:SlimebotVolley-v0")             # imports this module, which registers it
    python -m slimebot sweep status --results runs                # the slimebot command

A facade over the packages the code lives in (``envs``, ``agents``, ``orchestrator``,
``results``, ``runlog``): importing it registers ``SlimebotVolley-v0`` (with gymnasium,
now or once that is imported) and imports nothing heavy; each name above is imported when
first used. Those packages are top-level names, so a project of one's own with its own
``envs/`` (or ``agents/``, ``results/``, ...) package would shadow them: this module then
stops at once naming the folder, rather than mixing the two.
"""

from __future__ import annotations

import importlib
import importlib.util
from pathlib import Path

PACKAGES = ("runlog", "envs", "agents", "orchestrator", "results")
_ROOT = Path(__file__).resolve().parent.parent  # where slimebot's packages are installed beside this one

# name -> (module, attribute): the API, imported when first used
API = {
    "run_sweep": ("orchestrator.sweep_cli", "run_sweep"),
    "load_sweep": ("results.loaders", "load_sweep"),
    "JobConfig": ("agents.config", "JobConfig"),
    "run_job": ("agents.job", "run_job"),
    "load_job_model": ("agents.jobmodel", "load_job_model"),
    "ENV_ID": ("envs", "ENV_ID"),
}
__all__ = sorted(API)


def _check_not_shadowed() -> None:
    """Each of slimebot's packages must be slimebot's, not a same-named one of the project
    that imports it (found first on ``sys.path``)."""
    for name in PACKAGES:
        spec = importlib.util.find_spec(name)
        origin = Path(spec.origin).resolve().parent.parent if spec is not None and spec.origin else None
        if origin != _ROOT:
            found = "nothing" if spec is None else f"{Path(spec.origin).parent}"
            raise ImportError(f"slimebot: the package {name!r} resolves to {found}, not slimebot's ({_ROOT / name}): "
                              f"a project's own '{name}' package shadows it; run from another folder (or rename "
                              f"that package) until slimebot's packages move under slimebot.*")


_check_not_shadowed()
importlib.import_module("envs")  # registers SlimebotVolley-v0 with gymnasium, now or once it is imported


def __getattr__(name: str):
    if name not in API:
        raise AttributeError(f"module 'slimebot' has no attribute {name!r}")
    module, attribute = API[name]
    value = getattr(importlib.import_module(module), attribute)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted([*globals(), *API])
