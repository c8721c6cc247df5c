"""The live progress of ``slimebot sweep run`` with a sweep of 1,000 jobs: the block stays
within the terminal, shows the slowest running jobs, the counts per state and the totals."""

from __future__ import annotations

import io
import os
import shutil
import time

from slimebot.orchestrator.progress import LiveProgress
from slimebot.orchestrator.queue import JobRow

STEPS = 1_000_000


class FakeQueue:
    """What LiveProgress reads of a queue: its jobs."""

    def __init__(self, rows: list[JobRow]):
        self.rows = rows

    def jobs(self) -> list[JobRow]:
        return self.rows


class Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def job_row(i: int, state: str, steps_per_s: float | None = None) -> JobRow:
    now = time.time()
    return JobRow(
        id=f"delta1500-eta4-seed{i}-{i:08x}", position=i, config={"total_steps": STEPS}, state=state,
        attempts=0 if state == "pending" else 1, lease_owner="dask@node07:4242:1a2b3c" if state == "running" else None,
        lease_expires=None, heartbeat=None, steps_done=STEPS // 2 if state == "running" else None, steps_total=STEPS,
        depth=4.0 if state != "pending" else None, last_eval_length=None, champion_generation=None,
        steps_per_s=steps_per_s, checkpoint_step=None, error="RuntimeError: boom" if state == "failed" else None,
        created=now, started=None, finished=None, updated=now if steps_per_s else None,
    )


def thousand_jobs() -> list[JobRow]:
    """600 pending, 200 running (the first 180 at 10, 11, ... steps/s: job 0 the slowest;
    the last 20 with no report yet), 150 done, 40 failed, 10 cancelled."""
    states = ["pending"] * 600 + ["running"] * 200 + ["done"] * 150 + ["failed"] * 40 + ["cancelled"] * 10
    rows = []
    for i, state in enumerate(states):
        running = i - 600
        rate = 10.0 + running if state == "running" and running < 180 else None
        rows.append(job_row(i, state, rate))
    return rows


def test_the_live_block_of_1000_jobs_stays_within_the_terminal(monkeypatch):
    monkeypatch.setattr(shutil, "get_terminal_size", lambda fallback=None: os.terminal_size((80, 24)))
    queue = FakeQueue(thousand_jobs())
    terminal = Terminal()
    progress = LiveProgress(terminal, every_s=0.0)
    progress(queue)  # the change lines (every job not pending), then the block
    first_block = terminal.getvalue().splitlines()[400:]
    terminal.seek(0)
    terminal.truncate()
    progress(queue)  # no changes: the block, redrawn in place
    redraw = terminal.getvalue()
    assert redraw.startswith(f"\x1b[{len(first_block)}F\x1b[J")  # up by exactly the lines drawn
    block = redraw.split("\x1b[J", 1)[1].splitlines()
    assert block == first_block
    assert len(block) == 12 and all(len(line) < 80 for line in block)  # half the terminal, none wrapped
    slowest = [f"delta1500-eta4-seed{600 + r}-{600 + r:08x}" for r in range(10)]
    assert [line.split(":")[0].strip() for line in block[:10]] == slowest
    assert block[10] == "  ... and 190 more running (the 10 slowest shown)"
    assert block[11].startswith("1000 jobs: 600 pending, 200 running, 150 done, 40 failed, 10 cancelled | steps ")


def test_few_running_jobs_are_all_shown_and_a_pipe_gets_the_totals_line(monkeypatch):
    monkeypatch.setattr(shutil, "get_terminal_size", lambda fallback=None: os.terminal_size((200, 50)))
    queue = FakeQueue([job_row(0, "running", 20.0), job_row(1, "running"), job_row(2, "pending")])
    terminal = Terminal()
    LiveProgress(terminal, every_s=0.0)(queue)
    block = terminal.getvalue().splitlines()[2:]  # after the two "running" change lines
    assert [line.split(":")[0].strip() for line in block[:2]] == [queue.rows[0].id, queue.rows[1].id]
    assert len(block) == 3 and block[2].startswith("3 jobs: 1 pending, 2 running |")
    pipe = io.StringIO()
    LiveProgress(pipe)(queue)
    assert pipe.getvalue().splitlines()[2:] == [block[2]]


def test_a_job_that_ended_early_shows_the_steps_it_ran():
    """A job that ended at stop_at_eval_length ran fewer steps than its budget: the status and
    the live done line say how many (a done job that never reported counts its budget)."""
    from dataclasses import replace

    from slimebot.orchestrator.status import job_status

    early = replace(job_row(0, "done"), steps_done=300_000)
    status = job_status(early)
    assert (status["steps_done"], status["steps_total"]) == (300_000, STEPS)
    assert "(300,000 steps, depth 4)" in LiveProgress()._change_line(status)
    assert job_status(job_row(1, "done"))["steps_done"] == STEPS


def test_a_start_says_whether_it_is_new_a_continuation_or_a_restart():
    """A new job's first start is "from the start" (not the steps it has run since), a done
    job this launch continues to a raised budget says so, and only a start after a stop or
    a lost worker reads as a restart."""
    from dataclasses import replace

    from slimebot.orchestrator.status import job_status

    new = job_status(replace(job_row(0, "running"), tries=1, steps_done=8_192))
    continued = job_status(replace(job_row(1, "running"), tries=3, resumed_from=40_960, steps_total=61_440))
    restarted = job_status(replace(job_row(2, "running"), tries=2, resumed_from=4_096))
    progress = LiveProgress(io.StringIO(), continued=[continued["id"]])
    assert progress._change_line(new).endswith(f"{new['id']}: running (try 1, from the start) on {new['worker']}")
    assert "running again (continued to total_steps = 61,440: try 3, from step 40,960)" in progress._change_line(continued)
    assert "(restart: try 3" in progress._change_line(continued)  # its next start is a restart again
    assert "running again (restart: try 2, resumed from step 4,096)" in progress._change_line(restarted)


def test_a_start_that_began_and_ended_between_two_ticks_is_still_told():
    """A short job on a warm worker can be claimed and finish within one tick: the live
    view sees it running (try 1), then done (try 2), or pending, then done (try 1). The
    restart, or the first start, still gets its line, before the done line."""
    from dataclasses import replace

    restarted = replace(job_row(0, "running"), tries=1)
    new = job_row(1, "pending")
    queue = FakeQueue([restarted, new])
    pipe = io.StringIO()
    progress = LiveProgress(pipe)
    progress(queue)
    queue.rows = [replace(job_row(0, "done"), tries=2, resumed_from=4_096, steps_done=STEPS),
                  replace(job_row(1, "done"), tries=1, steps_done=STEPS)]
    progress(queue)
    lines = [line.split("] ", 1)[1] for line in pipe.getvalue().splitlines() if line.startswith("[")]
    assert lines == [
        f"{restarted.id}: running (try 1, from the start) on {restarted.lease_owner}",
        f"{restarted.id}: running again (restart: try 2, resumed from step 4,096)",
        f"{restarted.id}: done ({STEPS:,} steps, depth 4)",
        f"{new.id}: running (try 1, from the start)",
        f"{new.id}: done ({STEPS:,} steps, depth 4)",
    ]
    progress(queue)  # nothing new: no line is told twice
    assert sum(line.startswith("[") for line in pipe.getvalue().splitlines()) == 5


def test_a_budget_that_is_not_whole_rollouts_shows_the_steps_the_job_runs():
    """total_steps = 40_000 at 2,048 steps a rollout runs 40,960: the status, the live view
    and slimebot train's line count to that, and end at 100%, not 102%."""
    from dataclasses import replace

    from slimebot.agents.progress import ProgressLine
    from slimebot.orchestrator.status import format_table, job_status

    config = {"total_steps": 40_000, "env": {"n_games": 16}, "ppo": {"n_steps": 128}}
    done = job_status(replace(job_row(0, "done"), config=config, steps_total=40_000, steps_done=40_960))
    assert (done["steps_done"], done["steps_total"]) == (40_960, 40_960)
    assert "40,960/40,960  100" in format_table([done], title="t")
    line = io.StringIO()
    ProgressLine(line, steps_total=40_960)({"steps_done": 40_960, "steps_total": 40_000, "depth": 0.0,
                                            "champion_generation": 1, "last_eval_length": None, "steps_per_s": 1.0})
    assert line.getvalue().startswith("steps 40,960/40,960 (100.0%)")
