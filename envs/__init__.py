"""The game: a batched numpy Slimebot Volleyball (1v1, 2v2) with a depth curriculum, and its adapters.

Importing ``envs`` registers the gymnasium env ``SlimebotVolley-v0`` (:mod:`envs.gym_env`,
imported only when made). The SB3 ``VecEnv`` is in :mod:`envs.vec_env` (it imports
stable-baselines3 and torch), the PettingZoo ``ParallelEnv`` in :mod:`envs.pettingzoo_env`.
"""

import gymnasium

ENV_ID = "SlimebotVolley-v0"

if ENV_ID not in gymnasium.registry:
    # the env enforces its own 3000-step limit (truncated), so no TimeLimit wrapper
    gymnasium.register(id=ENV_ID, entry_point="envs.gym_env:SlimebotVolleyEnv")
