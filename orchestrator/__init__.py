"""Sweeps, the resumable job queue, workers (local processes or Dask), and the command line."""
