"""The gymnasium id ``SlimebotVolley-v0``, registered as soon as slimebot and gymnasium are imported.

One game (:mod:`slimebot.envs.gym_env`) and, as its ``vector_entry_point``, N games in one
batched core (:mod:`slimebot.envs.gym_vector_env`). ``import slimebot`` (which any of its
modules imports first) runs :func:`register_now_or_after_gymnasium`: at once when gymnasium
came first (``gym.make("slimebot:SlimebotVolley-v0")`` imports gymnasium, then slimebot:
gymnasium 1.x has no plugin entry points to do it), else right after gymnasium's own import.
It lives here, beside the facade and not in :mod:`slimebot.envs`, so that the ground floor
(:mod:`slimebot.runlog`) and :mod:`slimebot.results` import nothing of the game.
"""

from __future__ import annotations

import importlib.abc
import importlib.machinery
import sys

ENV_ID = "SlimebotVolley-v0"


def register() -> None:
    """Register :data:`ENV_ID` with gymnasium (importing it); once registered, nothing happens."""
    import gymnasium

    if ENV_ID not in gymnasium.registry:
        # the env enforces its own 3000-step limit (truncated), so no TimeLimit wrapper
        gymnasium.register(id=ENV_ID, entry_point="slimebot.envs.gym_env:SlimebotVolleyEnv",
                           vector_entry_point="slimebot.envs.gym_vector_env:SlimebotVolleyVectorEnv")


class _RegisterAfterGymnasium(importlib.abc.MetaPathFinder):
    """Finds gymnasium as the path finder would, and runs :func:`register` once its module has
    run; then leaves ``sys.meta_path``. Other imports pass by it."""

    def find_spec(self, name, path=None, target=None):
        if name != "gymnasium":
            return None
        spec = importlib.machinery.PathFinder.find_spec(name, path)
        if spec is not None and spec.loader is not None:
            run_module = spec.loader.exec_module

            def run_then_register(module) -> None:
                run_module(module)
                if self in sys.meta_path:
                    sys.meta_path.remove(self)
                register()

            spec.loader.exec_module = run_then_register
        return spec


def register_now_or_after_gymnasium() -> None:
    if sys.modules.get("gymnasium") is not None:
        register()
        return
    # just before the path finder, so that a finder placed in front of it (one that blocks
    # an import, say) still sees gymnasium first
    finders, path_finder = sys.meta_path, importlib.machinery.PathFinder
    finders.insert(finders.index(path_finder) if path_finder in finders else len(finders), _RegisterAfterGymnasium())
