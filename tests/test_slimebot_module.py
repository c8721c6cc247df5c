"""``import slimebot``, ``python -m slimebot`` and ``gym.make("slimebot:SlimebotVolley-v0")``
from a folder of one's own; inside a project with its own ``envs/`` package the module
stops in one line naming it, and the ``slimebot`` command still works there."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

ENV = dict(os.environ, OMP_NUM_THREADS="1")


def python(cwd: Path, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, *args], cwd=cwd, env=ENV, capture_output=True, text=True, timeout=120)


def test_the_module_is_the_api_the_gym_id_and_the_command(tmp_path):
    code = ("import gymnasium as gym, slimebot\n"
            "env = gym.make('slimebot:SlimebotVolley-v0')\n"
            "obs, info = env.reset(seed=0)\n"
            "print(env.spec.id, obs.shape, sorted(slimebot.__all__))\n"
            "print(slimebot.run_sweep.__name__, slimebot.load_sweep.__name__, slimebot.JobConfig.__name__)\n")
    done = python(tmp_path, "-c", code)
    assert done.returncode == 0, done.stderr
    assert done.stdout.splitlines()[0].startswith("SlimebotVolley-v0 (18,)")
    assert done.stdout.splitlines()[1] == "run_sweep load_sweep JobConfig"
    version = python(tmp_path, "-m", "slimebot", "--version")
    assert version.returncode == 0 and version.stdout.startswith("slimebot ")


def test_a_project_with_its_own_envs_package(tmp_path):
    (tmp_path / "envs").mkdir()
    (tmp_path / "envs" / "__init__.py").write_text("MINE = True\n")
    done = python(tmp_path, "-c", "import slimebot")
    assert done.returncode != 0
    last = done.stderr.strip().splitlines()[-1]
    assert "the package 'envs' resolves to" in last and str(tmp_path / "envs") in last and "shadows it" in last
    # the installed command does not put the working folder first: it runs there
    command = Path(sys.executable).parent / "slimebot"
    if command.is_file():
        listed = subprocess.run([str(command), "train", "--help"], cwd=tmp_path, env=ENV, capture_output=True,
                                text=True, timeout=120)
        assert listed.returncode == 0 and listed.stdout.startswith("usage: slimebot train"), listed.stderr
