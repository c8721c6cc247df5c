"""One training job: PPO learners, self-play champions, evaluation, curriculum, checkpoints."""
