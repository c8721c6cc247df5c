"""Sweeps, the resumable job queue, workers (local processes or Dask), and the command line.

``slimebot.orchestrator.run_sweep(sweep_path, results, client=...)`` runs a sweep from Python (see
:func:`slimebot.orchestrator.sweep_cli.run_sweep`); it is imported when first used, so that
``import slimebot.orchestrator`` stays light.
"""


def __getattr__(name: str):
    if name == "run_sweep":
        from slimebot.orchestrator.sweep_cli import run_sweep

        return run_sweep
    raise AttributeError(f"module 'slimebot.orchestrator' has no attribute {name!r}")
