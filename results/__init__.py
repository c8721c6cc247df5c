"""From a sweep's logs to the thesis's figures and tables: loaders, figures, tables, the report.

Logs in, pictures out; nothing here imports torch, the game (``envs/``), ``agents/`` or
``orchestrator/`` (``tests/test_ground_floor.py`` imports every module with them blocked).
The log format itself (topics, schemas, writer and reader) is :mod:`slimebot.runlog.format`, and the
game's words (modes, the depth range, the thesis's horizons) are :mod:`slimebot.runlog.game`, both
beneath this and ``agents/``.


- ``loaders``: a sweep's segments into pandas DataFrames (``load_sweep``).
- ``experiments``: which thesis experiment a job is, and a sweep's grid keys, from configs.
- ``curves``: rolling means, common step grids, mean and std over seeds.
- ``figures`` (and ``figure_data``): every thesis figure as data, or why it is skipped.
- ``table``: the table of eq. 6.4 and its heatmap.
- ``plotting``: any figure's data to PNG and PDF; ``report``: the index ``report.md``.
- ``cli``: ``slimebot figures``; ``bench``: ``slimebot bench figures``.
- ``synthetic``: job folders with known or thesis-like values, for tests and the bench.
"""
