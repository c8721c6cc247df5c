"""What starts processes works from a plain script without a ``__main__`` guard, or fails at
once naming the fix: ``run_sweep`` on local workers, ``load_sweep`` on several processes,
and a local Dask cluster (refused in one line). Each runs as ``python script.py``, the way
a reader saves a snippet, with the real trainer and real processes."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

from slimebot.results.synthetic import job_config, job_id_of, simulate_incremental_run, write_job
from test_orchestrator_run import ROOT, tiny_sweep

ENV = dict(os.environ, OMP_NUM_THREADS="1", MKL_NUM_THREADS="1")


def run_script(path: Path, code: str, timeout: float = 240) -> subprocess.CompletedProcess:
    path.write_text(textwrap.dedent(code))
    return subprocess.run([sys.executable, str(path)], cwd=path.parent, env=ENV, capture_output=True, text=True,
                          timeout=timeout)


def test_run_sweep_from_a_script_without_a_main_guard_runs_every_job_once(tmp_path):
    sweep = tiny_sweep(tmp_path, [0, 1], total_steps=4_096)
    done = run_script(tmp_path / "run.py", f"""
        import slimebot
        states = slimebot.run_sweep({str(sweep)!r}, {str(tmp_path / 'runs')!r}, workers=2, progress=False)
        print(sorted((s["state"], s["attempts"]) for s in states.values()))
        """)
    assert done.returncode == 0, done.stderr[-3000:]
    assert "[('done', 1), ('done', 1)]" in done.stdout
    assert "bootstrapping" not in done.stderr and "RuntimeError" not in done.stderr
    assert done.stdout.count("sweep tiny:") == 1  # the script ran once, not once per worker


def test_load_sweep_from_a_script_without_a_main_guard(tmp_path):
    for seed in range(3):  # three jobs: enough for pool_map to want processes
        config = job_config(seed=seed, total_steps=400_000, checkpoint_every=200_000, name="s")
        write_job(tmp_path / "runs" / "s" / job_id_of(config), config, simulate_incremental_run(config))
    done = run_script(tmp_path / "analysis.py", """
        from slimebot.results.loaders import load_sweep
        sweep = load_sweep("runs/s", workers=2)
        print("jobs", len(sweep.jobs), "episodes", len(sweep.episodes) > 0)
        """)
    assert done.returncode == 0, done.stderr[-3000:]
    assert "jobs 3 episodes True" in done.stdout and "bootstrapping" not in done.stderr


def test_a_local_dask_cluster_from_an_unguarded_script_fails_at_once_naming_the_fix(tmp_path):
    sweep = tiny_sweep(tmp_path, [0], total_steps=4_096)
    done = run_script(tmp_path / "dask_run.py", f"""
        import slimebot
        slimebot.run_sweep({str(sweep)!r}, {str(tmp_path / 'runs')!r}, client="local", workers=1)
        """, timeout=120)
    assert done.returncode != 0
    last = done.stderr.strip().splitlines()[-1]
    assert "dask_run.py, line 3" in last and 'if __name__ == "__main__":' in last, done.stderr[-2000:]


def test_the_guard_is_recognised_and_a_guarded_script_may_start_processes(tmp_path):
    done = run_script(tmp_path / "guarded.py", """
        from slimebot.runlog.mainscript import unguarded_main_line

        def where():
            return unguarded_main_line()

        top = where()
        if __name__ == "__main__":
            print("top", top is not None, "guarded", where())
        """, timeout=60)
    assert done.returncode == 0, done.stderr
    assert "top True guarded None" in done.stdout
