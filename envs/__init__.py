"""The game: a batched numpy Slimebot Volleyball (1v1, 2v2) with a depth curriculum, and its adapters."""
