"""Who plays the other side when a trained model is loaded or replayed outside its job.

``champion``: the job's newest champion, what the model trained against; ``random``: random
buttons, the reference's random policy (what a job plays before its first champion).
A module of its own that imports nothing, so that ``slimebot replay --help`` can list them
without importing torch.
"""

from __future__ import annotations

OPPONENTS = ("champion", "random")
