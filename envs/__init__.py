"""The game: a batched numpy Slimebot Volleyball (1v1, 2v2) with a depth curriculum, and its adapters.

Importing ``envs`` registers the gymnasium env ``SlimebotVolley-v0``: one game
(:mod:`envs.gym_env`) and, as its ``vector_entry_point``, N games in one batched core
(:mod:`envs.gym_vector_env`); both are imported only when made. ``gym.make("envs:SlimebotVolley-v0")``
imports ``envs`` itself (gymnasium 1.x has no plugin entry points to do it). The SB3
``VecEnv`` is in :mod:`envs.vec_env` (it imports stable-baselines3 and torch), the
PettingZoo ``ParallelEnv`` in :mod:`envs.pettingzoo_env`.
"""

import gymnasium

ENV_ID = "SlimebotVolley-v0"

if ENV_ID not in gymnasium.registry:
    # the env enforces its own 3000-step limit (truncated), so no TimeLimit wrapper
    gymnasium.register(id=ENV_ID, entry_point="envs.gym_env:SlimebotVolleyEnv",
                       vector_entry_point="envs.gym_vector_env:SlimebotVolleyVectorEnv")
