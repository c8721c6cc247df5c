"""The ``slimebot`` command line as a user runs it: ``--version``, ``help`` and ``--help`` everywhere."""

from __future__ import annotations

import argparse
import importlib
import importlib.metadata
import os
import subprocess
import sys
from pathlib import Path

import pytest

from slimebot.orchestrator.cli import BENCHES, COMMANDS

REPO = Path(__file__).resolve().parents[1]


def slimebot(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "slimebot.orchestrator.cli", *args], cwd=REPO,
                          capture_output=True, text=True, timeout=120)


def _subcommands(module_name: str) -> list[str]:
    """The subcommands a command module declares (``sweep``: run, status, ...), if any."""
    parser = argparse.ArgumentParser()
    importlib.import_module(module_name).add_arguments(parser)
    return [name for action in parser._actions if isinstance(action, argparse._SubParsersAction)
            for name in action.choices]


# every command, bench target and subcommand, as the words before --help
EVERY_COMMAND = [[], ["bench"], *([name] for name in COMMANDS), *(["bench", name] for name in BENCHES),
                 *([name, sub] for name, (module, _) in COMMANDS.items() for sub in _subcommands(module))]


def test_version_is_the_installed_package_version():
    proc = slimebot("--version")
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout == f"slimebot {importlib.metadata.version('slimebot')}\n"


@pytest.mark.parametrize("words", EVERY_COMMAND, ids=lambda words: " ".join(words) or "slimebot")
def test_help_exits_0_on_every_command_and_subcommand(words):
    proc = slimebot(*words, "--help")
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.startswith(f"usage: {' '.join(['slimebot', *words])}" if words else "usage: slimebot"), proc.stdout


def test_help_lists_the_commands():
    proc = slimebot("help")
    assert proc.returncode == 0, proc.stderr
    assert all(f"  {name} " in proc.stdout for name in [*COMMANDS, "bench", "help"]), proc.stdout


@pytest.mark.parametrize("words", [["train"], ["bench"], ["sweep", "run"]], ids=" ".join)
def test_help_command_prints_that_commands_help(words):
    proc = slimebot("help", *words)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout == slimebot(*words, "--help").stdout


def test_unknown_commands_and_targets_are_usage_errors():
    for words, message in ((["help", "nope"], "unknown command 'nope'"), (["bench", "nope"], "unknown target 'nope'"),
                           (["bench"], "usage: slimebot bench TARGET")):
        proc = slimebot(*words)
        assert proc.returncode == 2 and message in proc.stderr, (words, proc.stderr)


def test_a_mistyped_command_or_target_gets_a_suggestion():
    for words, message in ((["swep", "run"], "unknown command 'swep' (did you mean 'sweep'?)"),
                           (["figurs"], "(did you mean 'figures'?)"), (["bench", "trian"], "(did you mean 'train'?)")):
        proc = slimebot(*words)
        assert proc.returncode == 2 and message in proc.stderr, (words, proc.stderr)


def test_bare_slimebot_is_a_usage_error_on_stderr():
    proc = slimebot()
    assert proc.returncode == 2 and proc.stdout == "" and proc.stderr.startswith("usage: slimebot")


@pytest.mark.parametrize("command", ["figures", "replay"])
def test_a_command_s_help_imports_no_heavy_library(command):
    """`slimebot figures --help` and `slimebot replay --help` are quick: matplotlib's pyplot,
    lifelines (with scipy), torch and SB3 load only when a figure is drawn, an estimate made
    or a model played."""
    code = ("import sys\nfrom slimebot.orchestrator.cli import main\n"
            f"try:\n    main([{command!r}, '--help'])\nexcept SystemExit:\n    pass\n"
            "print(sorted(m for m in ('matplotlib.pyplot', 'lifelines', 'scipy', 'torch', 'stable_baselines3') "
            "if m in sys.modules))")
    proc = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip().splitlines()[-1] == "[]"


# --- usage errors and bugs ------------------------------------------------------------
# `slimebot sweep status` with its search for sweep folders replaced by one that raises:
# what the command line does with an error from deep inside a command.
RAISING_INSIDE = """
import sys
import slimebot.orchestrator.sweep_cli
from slimebot.orchestrator.cli import main
from slimebot.runlog.errors import UserInputError

def find_sweeps(results, name):
    raise {error}("{message}")

slimebot.orchestrator.sweep_cli.find_sweeps = find_sweeps
sys.exit(main(["sweep", "status", "--results", "runs"]))
"""


def raising_inside(error: str, message: str) -> subprocess.CompletedProcess:
    script = RAISING_INSIDE.format(error=error, message=message)
    return subprocess.run([sys.executable, "-c", script], cwd=REPO, capture_output=True, text=True, timeout=120)


def test_a_bug_inside_a_command_keeps_its_traceback_and_exits_1():
    proc = raising_inside("ValueError", "a bug deep inside")
    assert proc.returncode == 1, proc.stderr
    assert "Traceback (most recent call last)" in proc.stderr and "in find_sweeps" in proc.stderr
    assert proc.stderr.strip().splitlines()[-1] == "ValueError: a bug deep inside"


def test_bad_input_found_inside_a_command_is_one_line_and_exits_2():
    proc = raising_inside("UserInputError", "runs: no sweep here")
    assert proc.returncode == 2
    assert proc.stderr == "slimebot sweep: error: runs: no sweep here\n"


@pytest.mark.parametrize("args", [["--help"], ["sweep", "run", "--help"], ["help", "figures"]])
def test_a_reader_that_leaves_early_stops_the_command_quietly(args):
    """``slimebot --help | head``: the reader closes the pipe before the command writes;
    no BrokenPipeError traceback (argparse's own help ignores the closed pipe: code 0; the
    rest stops with the shell's code for it, 141)."""
    read, write = os.pipe()
    os.close(read)  # the reader is gone before anything is written
    done = subprocess.run([sys.executable, "-m", "slimebot", *args], cwd=REPO, stdout=write, stderr=subprocess.PIPE,
                          text=True, timeout=60)
    os.close(write)
    assert done.returncode == (141 if args == ["--help"] else 0) and done.stderr == "", done.stderr
