"""The ``slimebot`` command line.

One entry point, many commands; each command lives in the package that owns it and is
imported only when asked for, so ``slimebot figures`` never imports torch and
``slimebot --help`` is instant. ``slimebot help [COMMAND ...]`` is ``slimebot [COMMAND
...] --help``; ``slimebot --version`` prints the installed package's version.

A command module exposes two functions:

    add_arguments(parser: argparse.ArgumentParser) -> None
    main(args: argparse.Namespace) -> int        # the process exit code

Bad input the user can fix (a :class:`slimebot.runlog.errors.UserInputError`, or a file that is not
there) is printed as one line and exits with code 2, as argparse's own errors do. Any other
exception is a bug: it escapes with its traceback (exit code 1), which a bug report needs.
"""

from __future__ import annotations

import argparse
import importlib
import importlib.metadata
import os
import sys
from typing import Any

from slimebot.runlog.errors import UserInputError, closest

HELP_FLAGS = ("-h", "--help")

# command -> (module, one-line help)
COMMANDS: dict[str, tuple[str, str]] = {
    "train": ("slimebot.agents.train_cli", "run one training job from a job TOML file"),
    "sweep": ("slimebot.orchestrator.sweep_cli", "run, inspect, retry or cancel a sweep of jobs"),
    "search": ("slimebot.orchestrator.search", "run a random or Optuna search over job keys, or show its best trial"),
    "figures": ("slimebot.results.cli", "regenerate the thesis's figures and tables from a sweep's logs"),
    "replay": ("slimebot.agents.replay_cli", "watch trained agents play: video and 3D MCAP scene"),
    "eval": ("slimebot.agents.eval_cli", "evaluate a finished job's final policy at chosen depths (no forgetting)"),
    "fingerprint": ("slimebot.agents.fingerprint", "the bits this machine gives for two small jobs (portable floats)"),
}

# bench target -> (module, one-line help)
BENCHES: dict[str, tuple[str, str]] = {
    "env": ("slimebot.envs.bench", "game steps per second of the batched environment"),
    "train": ("slimebot.agents.bench", "training steps per second of each PPO preset"),
    "sweep": ("slimebot.orchestrator.bench", "worker scaling, queue overhead, the launcher's and Dask's rates, cluster projections"),
    "figures": ("slimebot.results.bench", "time and memory to regenerate every figure"),
    "replay": ("slimebot.agents.replay.bench", "frames per second to play, draw and write a replay"),
}


def _command_parser(prog: str, module_name: str, help_text: str) -> tuple[argparse.ArgumentParser, Any]:
    module = importlib.import_module(module_name)
    parser = argparse.ArgumentParser(prog=prog, description=help_text)
    module.add_arguments(parser)
    return parser, module


def _top_usage() -> str:
    lines = ["usage: slimebot COMMAND [options]", "       slimebot help [COMMAND]", "       slimebot --version",
             "", "commands:"]
    lines += [f"  {name:<10} {text}" for name, (_, text) in COMMANDS.items()]
    lines += ["  bench      measure speed: " + ", ".join(BENCHES), "  help       this list, or a command's options",
              "", "Run 'slimebot help COMMAND' or 'slimebot COMMAND --help' for a command's options."]
    return "\n".join(lines)


def _bench_usage() -> str:
    targets = "\n".join(f"  {name:<10} {text}" for name, (_, text) in BENCHES.items())
    return (f"usage: slimebot bench TARGET [--json]\n\ntargets:\n{targets}\n\n"
            "Run 'slimebot bench TARGET --help' for a target's options.")


def _did_you_mean(word: str, choices) -> str:
    """`` (did you mean 'sweep'?)`` for a near miss, else nothing."""
    close = closest(word, choices)
    return f" (did you mean {close!r}?)" if close else ""


def version() -> str:
    """The installed package's version (its metadata: what pip installed, not a copy in the code)."""
    try:
        return importlib.metadata.version("slimebot")
    except importlib.metadata.PackageNotFoundError:  # run from a checkout that was never installed
        return "unknown (not installed; pip install -e .)"


def main(argv: list[str] | None = None) -> int:
    """The ``slimebot`` command: its exit code. A reader that leaves early (``slimebot
    --help | head``, ``slimebot sweep status | head``) stops it quietly, as Unix tools stop."""
    try:
        code = _main(argv)
        sys.stdout.flush()  # here, not at exit, where a closed pipe would print a traceback
        return code
    except BrokenPipeError:
        # Python flushes stdout again as it exits: point it at /dev/null so nothing is left
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 141  # 128 + SIGPIPE, what a shell reports for a tool stopped by its reader


def _main(argv: list[str] | None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv:  # no command: a usage error, on stderr (as argparse does)
        print(_top_usage(), file=sys.stderr)
        return 2
    if argv[0] in HELP_FLAGS:
        print(_top_usage())
        return 0
    if argv[0] == "--version":
        print(f"slimebot {version()}")
        return 0
    command, rest = argv[0], argv[1:]
    if command == "help":
        # `help X Y` is `X Y --help`: one place knows each command's help
        return main([*rest, "--help"])
    if command == "bench":
        # bench is a family of commands: its own --help lists them (argparse never sees it)
        target = rest[0] if rest else None
        if target in HELP_FLAGS:
            print(_bench_usage())
            return 0
        if target not in BENCHES:
            unknown = f"slimebot bench: unknown target {target!r}{_did_you_mean(target, BENCHES)}\n\n" if target else ""
            print(unknown + _bench_usage(), file=sys.stderr)
            return 2
        module_name, help_text = BENCHES[rest[0]]
        prog, rest = f"slimebot bench {rest[0]}", rest[1:]
    elif command in COMMANDS:
        module_name, help_text = COMMANDS[command]
        prog = f"slimebot {command}"
    else:
        choices = [*COMMANDS, "bench", "help"]
        print(f"slimebot: unknown command {command!r}{_did_you_mean(command, choices)}; "
              f"choose one of: {', '.join(choices)}", file=sys.stderr)
        return 2
    parser, module = _command_parser(prog, module_name, help_text)
    args = parser.parse_args(rest)
    try:
        return int(module.main(args) or 0)
    except (UserInputError, FileNotFoundError) as err:
        # Bad input: one line naming the problem, not a traceback (a bug's error keeps its own).
        print(f"{prog}: error: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    raise SystemExit(main())
