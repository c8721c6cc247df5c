"""``mypy`` over the packages (the project ships ``py.typed``): default settings with
``--ignore-missing-imports``, on the layout pip installs (``slimebot.envs`` is ``envs/``, ...).

The tree mypy reads is made of links into this checkout under ``.mypy/`` (ignored by git),
with mypy's cache beside it: a fresh checkout's first run takes about 30 CPU seconds, later
ones a few.

The files in :data:`PENDING` are hashed by the thesis-v3 program's registration (a change to
them moves its digest), so their errors are counted, not yet refused, until the program's
decision is in. Each count may only fall; once a file is clean, take it out, and when
``PENDING`` is empty every file is held to zero.
"""

from __future__ import annotations

import collections
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from slimebot import PACKAGES

pytest.importorskip("mypy")

REPO = Path(__file__).resolve().parents[1]
WORK = REPO / ".mypy"
FACADE = ("__init__.py", "__main__.py", "_gym.py", "py.typed")  # slimebot/'s own files

# file (as mypy names it) -> its errors when this test was written, at most
PENDING = {
    # registered for the thesis-v3 program (docs/reproduction/thesis-v3/): a change moves the
    # program's digest, so they wait until the program's decision is in
    "slimebot/agents/evaluation.py": 1,
    "slimebot/results/bundle.py": 4,
    "slimebot/results/claims.py": 14,
    "slimebot/results/claims_v3.py": 4,
    "slimebot/results/jobfacts.py": 1,
    "slimebot/results/stats.py": 2,
}
ERROR = re.compile(r"^(?P<file>slimebot/[\w/]+\.py):\d+: error: ", re.M)


def installed_layout() -> Path:
    """``.mypy/tree/slimebot/``: this checkout as pip installs it, made of links."""
    package = WORK / "tree" / "slimebot"
    package.mkdir(parents=True, exist_ok=True)
    links = {**{name: REPO / "slimebot" / name for name in FACADE}, **{name: REPO / name for name in PACKAGES}}
    for name, target in links.items():
        link = package / name
        if not (link.is_symlink() and link.resolve() == target.resolve()):
            link.unlink(missing_ok=True)
            link.symlink_to(target, target_is_directory=target.is_dir())
    return package.parent


def test_mypy_finds_no_errors_outside_the_files_still_being_rewritten():
    tree = installed_layout()
    done = subprocess.run([sys.executable, "-m", "mypy", "--ignore-missing-imports", "--cache-dir", str(WORK / "cache"),
                           "-p", "slimebot"], cwd=tree, capture_output=True, text=True, timeout=600,
                          env=dict(os.environ, MYPY_FORCE_COLOR="0"))
    assert done.returncode in (0, 1), done.stdout + done.stderr  # 2: mypy itself failed
    errors = collections.Counter(m["file"] for m in ERROR.finditer(done.stdout))
    outside = {file: n for file, n in errors.items() if file not in PENDING}
    assert not outside, f"mypy errors outside the pending files:\n{done.stdout}"
    grown = {file: (n, PENDING[file]) for file, n in errors.items() if n > PENDING[file]}
    assert not grown, f"more errors than counted (now, then): {grown}\n{done.stdout}"
