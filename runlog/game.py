"""The game's words that every floor shares: modes, seats, observation sizes, the depth range,
the episode limit and the thesis's training horizons, each defined once.

The game (``envs/``) plays by them, the trainer (``agents/``) and the sweeps
(``orchestrator/``) configure by them, and the analysis (``results/``) reads logs by them
without importing the game: this module is plain Python, with no import at all.
"""

#: The game's modes: one learner against a frozen opponent, or two teammates against two.
MODES = ("1v1", "2v2")
#: Players in one game (seats 0 .. n-1; ``slimebot.envs.core`` says which seat stands where).
PLAYERS = {"1v1": 2, "2v2": 4}
#: The numbers one seat observes per step.
OBS_DIM = {"1v1": 18, "2v2": 30}

#: The court's full depth (z); the curriculum grows the depth from its start up to this.
MAX_DEPTH = 24.0
#: The game's time limit in steps (``slimebot.envs.core.GameConfig.max_steps``): an evaluation's mean
#: episode length never exceeds it, so a larger delta would never be reached.
MAX_EPISODE_STEPS = 3000

# The thesis's training horizons (chapter 8): how long its runs trained, or by when it says
# what they had learnt.
HORIZON_1V1 = 20_000_000           # the thesis's budget per single-agent run (8.1.1, 8.1.2)
HORIZON_2D_TEAM = 20_000_000       # "In fewer than 20 million timesteps" the 2D teams play optimally (8.2.1)
HORIZON_3D_COMMON = 40_000_000     # "after 40 million timesteps" (8.2.2, common reward)
HORIZON_3D_SHAPED = 200_000_000    # "a training horizon close to 200 million timesteps" (8.2.2, shaped reward)
