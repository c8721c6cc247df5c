"""The game: a batched numpy Slimebot Volleyball (1v1, 2v2) with a depth curriculum, and its adapters.

The game itself (:mod:`envs.core`, :mod:`envs.curriculum`, :mod:`envs.actions`) needs
numpy and nothing else, so importing this package imports no gymnasium. The gymnasium env
``SlimebotVolley-v0`` (one game, :mod:`envs.gym_env`, and as its ``vector_entry_point`` N
games in one batched core, :mod:`envs.gym_vector_env`) is registered as soon as both this
package and gymnasium are imported, in either order: at once when gymnasium came first
(``gym.make("envs:SlimebotVolley-v0")`` imports gymnasium, then this package: gymnasium 1.x
has no plugin entry points to do it), else right after gymnasium's own import. The SB3
``VecEnv`` is in :mod:`envs.vec_env` (it imports stable-baselines3 and torch), the
PettingZoo ``ParallelEnv`` in :mod:`envs.pettingzoo_env`.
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
        gymnasium.register(id=ENV_ID, entry_point="envs.gym_env:SlimebotVolleyEnv",
                           vector_entry_point="envs.gym_vector_env:SlimebotVolleyVectorEnv")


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


def _register_now_or_after_gymnasium() -> None:
    if sys.modules.get("gymnasium") is not None:
        register()
        return
    # just before the path finder, so that a finder placed in front of it (one that blocks
    # an import, say) still sees gymnasium first
    finders, path_finder = sys.meta_path, importlib.machinery.PathFinder
    finders.insert(finders.index(path_finder) if path_finder in finders else len(finders), _RegisterAfterGymnasium())


_register_now_or_after_gymnasium()
