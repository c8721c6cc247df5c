"""The game: a batched, compiled Slimebot Volleyball (1v1, 2v2) with a depth curriculum, and its adapters.

The game itself (:mod:`slimebot.envs.core`, :mod:`slimebot.envs.curriculum`,
:mod:`slimebot.envs.actions`) needs numpy and numba and nothing else, so importing this package imports
no gymnasium. The gymnasium env ``SlimebotVolley-v0`` (one game, :mod:`slimebot.envs.gym_env`,
and as its ``vector_entry_point`` N games in one batched core,
:mod:`slimebot.envs.gym_vector_env`) is registered as soon as slimebot (which importing this
package imports first) and gymnasium are imported, in either order (``slimebot._gym``), so
``gym.make("slimebot:SlimebotVolley-v0")`` needs no import of its own. The SB3 ``VecEnv`` is in
:mod:`slimebot.envs.vec_env` (it imports stable-baselines3 and torch), the PettingZoo
``ParallelEnv`` in :mod:`slimebot.envs.pettingzoo_env`.
"""

from __future__ import annotations

from slimebot._gym import ENV_ID, register

__all__ = ["ENV_ID", "register"]
