"""The log format of a training run, the ground floor of the project: :mod:`runlog.format`.

``agents/`` writes logs through it and ``results/`` reads them through it; it imports
neither of them (nor torch, nor the game).
"""
