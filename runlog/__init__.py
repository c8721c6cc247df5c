"""The ground floor of the project: what every other package stands on and none of them owns.

- :mod:`slimebot.runlog.game`: the game's shared words (modes, seats, observation sizes, the depth
  range, the episode limit, the thesis's horizons).
- :mod:`slimebot.runlog.format`: the log format of a training run (topics, schemas, writer, reader)
  and the folders that hold logs (a job's, a sweep's: :func:`~slimebot.runlog.format.sweep_dirs`);
  ``agents/`` writes logs through it and ``results/`` reads them through it.
- :mod:`slimebot.runlog.config_keys`: job and sweep files' TOML and the job config's dotted keys;
  :mod:`slimebot.runlog.sweepfile`: a sweep file's jobs as written (its grid and explicit jobs over
  its base); :mod:`slimebot.runlog.mainscript`: whether the main script may be re-run by spawned
  processes.
- :mod:`slimebot.runlog.duration`: durations as every command prints them.

It imports none of the project's other packages (nor torch, nor gymnasium).
"""
