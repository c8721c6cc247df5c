"""``import slimebot``, ``python -m slimebot`` and ``gym.make("slimebot:SlimebotVolley-v0")``, from a
folder of one's own and from a project with its own ``envs/``, ``agents/`` and ``results/``
packages; and every module of slimebot is named under ``slimebot.``, so that none is loaded
twice (the repository's folders are on ``sys.path`` too when it runs from its root)."""

from __future__ import annotations

import ast
import os
import re
import subprocess
import sys
import tomllib
from pathlib import Path

from slimebot import PACKAGES

REPO = Path(__file__).resolve().parents[1]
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


def test_a_project_with_its_own_envs_agents_and_results_packages(tmp_path):
    for name in ("envs", "agents", "results"):
        (tmp_path / name).mkdir()
        (tmp_path / name / "__init__.py").write_text(f"MINE = {name!r}\n")
    # -c puts the project's folder first on sys.path, as running a script of the project does
    code = ("import envs, agents, results\n"
            "import gymnasium as gym, slimebot\n"
            "env = gym.make('slimebot:SlimebotVolley-v0')\n"
            "env.reset(seed=0)\n"
            "env.step(env.action_space.sample())\n"
            "import envs as again, slimebot.envs.core\n"
            "assert again is envs and (envs.MINE, agents.MINE, results.MINE) == ('envs', 'agents', 'results')\n"
            "print(envs.__file__)\n"
            "print(type(env.unwrapped).__module__, slimebot.JobConfig.__module__, slimebot.load_sweep.__module__, "
            "slimebot.run_sweep.__module__)\n")
    done = python(tmp_path, "-c", code)
    assert done.returncode == 0, done.stderr
    mine, modules = done.stdout.splitlines()
    assert Path(mine) == tmp_path / "envs" / "__init__.py"
    assert modules.split() == ["slimebot.envs.gym_env", "slimebot.agents.config", "slimebot.results.loaders",
                               "slimebot.orchestrator.sweep_cli"]
    listed = python(tmp_path, "-m", "slimebot", "--help")
    assert listed.returncode == 0 and listed.stdout.startswith("usage: slimebot"), listed.stderr


def _project_files() -> list[Path]:
    """Every Python file of the code, the tests and the tools; not this one (its strings are a project's own)."""
    return sorted(p for folder in (*PACKAGES, "slimebot", "tests", "tools") for p in (REPO / folder).rglob("*.py")
                  if p != Path(__file__).resolve())


# a string that names one of the packages as a module ("-m orchestrator.local",
# "envs.gym_env:SlimebotVolleyEnv", "from agents.job import ..." in code run by python -c), not a file (envs.md)
_OLD_NAME = re.compile(rf"^(?:{'|'.join(PACKAGES)})(?:\.\w+)+(?<!\.md)(?<!\.py)(?::\w+)?$"
                       rf"|\b(?:from|import) (?:{'|'.join(PACKAGES)})\b")


def test_every_import_names_slimebot_s_packages_under_slimebot():
    old = []
    for path in _project_files():
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                names = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0:
                names = [node.module]
            elif isinstance(node, ast.Constant) and isinstance(node.value, str) and _OLD_NAME.search(node.value):
                names = [node.value]
            else:
                continue
            old += [f"{path.relative_to(REPO)}:{node.lineno}: {name}" for name in names
                    if name.split(".")[0] in PACKAGES or _OLD_NAME.search(name)]
    assert not old, "\n".join(old)


def test_the_installed_packages_are_the_folders_under_slimebot():
    setuptools = tomllib.loads((REPO / "pyproject.toml").read_text())["tool"]["setuptools"]
    folders = sorted(str(p.parent.relative_to(REPO)) for name in PACKAGES for p in (REPO / name).rglob("__init__.py"))
    assert sorted(setuptools["packages"]) == sorted(["slimebot", *(f"slimebot.{f.replace('/', '.')}" for f in folders)])
    assert setuptools["package-dir"] == {f"slimebot.{name}": name for name in PACKAGES}


def test_no_module_is_loaded_under_its_old_top_level_name():
    """From the repository's root, where ``envs`` would import: every module of slimebot, and none twice."""
    code = ("import importlib, pkgutil, sys, slimebot\n"
            "for name in slimebot.PACKAGES:\n"
            "    package = importlib.import_module(f'slimebot.{name}')\n"
            "    for m in list(pkgutil.walk_packages(package.__path__, f'slimebot.{name}.')):\n"
            "        importlib.import_module(m.name)\n"
            "print(len([m for m in sys.modules if m.startswith('slimebot.')]))\n"
            "print(' '.join(sorted(m for m in sys.modules if m.split('.')[0] in slimebot.PACKAGES)))\n")
    done = python(REPO, "-c", code)
    assert done.returncode == 0, done.stderr
    count, old = done.stdout.split("\n")[:2]
    assert int(count) >= sum(1 for name in PACKAGES for _ in (REPO / name).rglob("*.py")) and old == ""


def test_a_clone_in_a_folder_named_slimebot_works_from_its_parent_folder(tmp_path):
    """From the folder above a clone named ``slimebot``, Python finds the clone first: it is
    the package (its ``__init__.py`` loads ``slimebot/``), not a namespace package with no id."""
    (tmp_path / "slimebot").symlink_to(REPO, target_is_directory=True)
    code = ("import gymnasium as gym\n"
            "env = gym.make('slimebot:SlimebotVolley-v0')\n"
            "import slimebot, slimebot.envs\n"
            "print(env.spec.id, slimebot.__file__, slimebot.envs.__file__)\n")
    done = python(tmp_path, "-c", code)
    assert done.returncode == 0, done.stderr
    env_id, package, envs = done.stdout.split()
    assert env_id == "SlimebotVolley-v0"
    assert (Path(package), Path(envs)) == (REPO / "slimebot" / "__init__.py", REPO / "envs" / "__init__.py")
    command = python(tmp_path, "-m", "slimebot", "--version")
    assert command.returncode == 0 and command.stdout.startswith("slimebot "), command.stderr
