"""Portable floats: the two fingerprint jobs give the committed bits on this machine, with
or without the instruction sets above AVX2, and a portable job refuses a process that
lacks the settings. A failure of the first test on a new machine means this CPU gives
other bits than the one that committed the values (or the game or trainer changed: then
``slimebot fingerprint`` prints the new values to commit)."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from slimebot.agents.fingerprint import EXPECTED, JOBS, above_avx2_offered, run_fingerprint_job
from slimebot.agents.portable_floats import PORTABLE_ENVIRONMENT, cpu_supports_portable_floats, float_state
from slimebot.orchestrator.local import workers_need_portable_floats
from slimebot.orchestrator.queue import JobQueue

SUPPORTED, WHY_NOT = cpu_supports_portable_floats()


def _mismatch(name: str, got: dict) -> str:
    floats = got["floats"]
    return (f"{name}: {got['fingerprint']} here, {EXPECTED[name]} committed. This machine ({floats.get('cpu')}; "
            f"{floats.get('instruction_sets')}) gives other bits, or the game or the trainer changed "
            "(then commit what 'slimebot fingerprint' prints)")


@pytest.mark.skipif(not SUPPORTED, reason=WHY_NOT)
@pytest.mark.parametrize("name", list(JOBS))
def test_the_fingerprint_jobs_give_the_committed_bits(name, tmp_path):
    got = run_fingerprint_job(name, tmp_path)
    assert got["floats"]["portable"] == "yes" and got["floats"]["torch_kernels"] == "AVX2"
    assert got["fingerprint"] == EXPECTED[name], _mismatch(name, got)


@pytest.mark.skipif(not SUPPORTED, reason=WHY_NOT)
@pytest.mark.skipif(SUPPORTED and not above_avx2_offered(), reason="this CPU has no instruction set above AVX2 to withhold")
def test_withholding_the_instruction_sets_above_avx2_changes_no_bit(tmp_path):
    got = run_fingerprint_job("fingerprint-1v1", tmp_path, withhold=True)
    assert got["fingerprint"] == EXPECTED["fingerprint-1v1"], _mismatch("fingerprint-1v1", got)


def test_a_portable_job_refuses_a_process_started_without_the_settings():
    environment = {k: v for k, v in os.environ.items() if k not in PORTABLE_ENVIRONMENT}
    code = ("import torch\nfrom slimebot.agents.portable_floats import check_process\n"
            "check_process(False, 'ordinary')\ncheck_process(True, 'portable')")
    proc = subprocess.run([sys.executable, "-c", code], env=environment, capture_output=True, text=True)
    assert proc.returncode == 1
    last_line = proc.stderr.strip().splitlines()[-1]
    expected = "this process was started without" if SUPPORTED else "set it to false here"
    assert last_line.startswith("ValueError: job portable sets portable_floats = true") and expected in last_line


def test_local_workers_refuse_a_queue_that_mixes_portable_and_ordinary_jobs(tmp_path):
    with JobQueue(tmp_path / "queue.db", create=True) as queue:
        queue.sync_jobs([("a", {"portable_floats": True}), ("b", {"portable_floats": False})], add_new=True)
        with pytest.raises(ValueError, match="jobs a .portable_floats = true. and b .false. cannot share local workers"):
            workers_need_portable_floats(queue)
        queue.cancel(["b"])
        assert workers_need_portable_floats(queue) is True


def test_the_log_records_the_float_state():
    state = float_state()
    assert set(state) == {"cpu", "machine", "instruction_sets", "torch_kernels", "mkl_cbwr", "torch_threads", "portable"}
    assert state["portable"] in ("yes", "no")


@pytest.mark.skipif(not SUPPORTED, reason=WHY_NOT)
def test_a_dask_worker_runs_a_portable_job_to_the_same_bits(tmp_path):
    """Through a sweep on Dask (each job in a process of its own); the local workers get the
    same settings the same way (``slimebot.orchestrator.local``), and a job without them refuses to run."""
    import tomli_w

    from slimebot.agents.fingerprint import job_digest

    sweep_file = tmp_path / "portable.toml"
    sweep_file.write_text(tomli_w.dumps({"sweep": {"name": "portable"}, "base": JOBS["fingerprint-2v2"]}))
    proc = subprocess.run([sys.executable, "-m", "slimebot.orchestrator.cli", "sweep", "run", str(sweep_file), "--results",
                           str(tmp_path / "runs"), "--dask", "local"], capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    (job_dir,) = [p.parent for p in (tmp_path / "runs" / "portable").glob("*/job.toml")]
    assert job_digest(job_dir) == EXPECTED["fingerprint-2v2"]
