"""Facts about one job, each defined once: the claims, the eq. 6.4 table and the figures read them here.

Every function takes the job's decoded topics (``increment``, ``eval``) and its starting
depth, and returns a step or a depth; NaN where the job has not got there (yet).
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from slimebot.runlog.format import AGENT_NAMES
from slimebot.runlog.game import MAX_DEPTH

LATE_FRACTION = 0.25   # a 2v2 team's behaviour: the last quarter of its episodes


def final_depth(increments: pd.DataFrame, init_depth: float) -> float:
    """The depth the job last played at: its last increment's new depth, else the depth it started at
    (the curriculum only ever widens the court, so the last increment is also the deepest)."""
    return float(increments["new_depth"].iloc[-1]) if len(increments) else float(init_depth)


def step_reaching_depth(increments: pd.DataFrame, init_depth: float, depth: float = MAX_DEPTH) -> float:
    """The step of the increment that took the job to ``depth`` or deeper (0 if it started there)."""
    if init_depth >= depth:
        return 0.0
    hits = increments.loc[increments["new_depth"] >= depth, "step"] if len(increments) else []
    return float(hits.iloc[0]) if len(hits) else np.nan


def first_eval_reaching(evals: pd.DataFrame, length: float, min_depth: float | None = None,
                     after: float | None = None) -> float:
    """The step of the job's first evaluation with a mean length of at least ``length`` (at
    ``min_depth`` or deeper, and at step ``after`` or later, if given): the one meaning of
    "its evaluation passed a length" in the claims, the eq. 6.4 table and the figures."""
    if not len(evals):
        return np.nan
    hit = evals["mean_length"] >= length
    if min_depth is not None:
        hit &= evals["depth"] >= min_depth
    if after is not None:
        hit &= evals["step"] >= after
    return float(evals.loc[hit, "step"].iloc[0]) if hit.any() else np.nan


def final_recall(recall: pd.DataFrame) -> pd.DataFrame:
    """``slimebot eval``'s evaluations of a job's final policy (``/eval/recall`` rows), one per
    depth, in depth order: those of the newest policy evaluated (a job evaluated, then trained
    on and evaluated again, is read at its newest policy only, never a mix of the two), and
    where a depth was evaluated more than once, the latest run's."""
    if not len(recall):
        return recall
    newest = recall[recall["step"] == recall["step"].max()]
    return newest.drop_duplicates("depth", keep="last").sort_values("depth")


def late_episodes(episodes: pd.DataFrame) -> pd.DataFrame:
    """The last quarter of a job's training episodes: where the claims and figures read a team's behaviour."""
    return episodes.iloc[int(len(episodes) * (1 - LATE_FRACTION)):]


def dominant_teammate(episodes: pd.DataFrame) -> int:
    """The 2v2 teammate (0: teammate-1, 1: teammate-2) with more ball contacts over the last quarter."""
    late = late_episodes(episodes)
    contacts = [late[f"contacts.{name}"].mean() if len(late) else 0.0 for name in AGENT_NAMES["2v2"]]
    return int(np.argmax(contacts))
