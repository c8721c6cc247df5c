"""Whether a fresh ("spawn") process would re-run the code that is starting it.

multiprocessing's spawn (and Dask's local worker processes, which use it) re-imports the
main script in every child. A script run as ``python analysis.py`` whose top-level code
calls something that starts such processes, outside an ``if __name__ == "__main__":``
block, would make each child start its own children: multiprocessing then stops the
child with "An attempt has been made to start a new process before the current process
has finished its bootstrapping phase". Code that starts processes asks
:func:`unguarded_main_line` first, and then works another way (in this process, or in
processes that import nothing of the script) or fails at once naming the fix.
"""

from __future__ import annotations

import ast
import os
import sys
import types
from functools import lru_cache

GUARD_HINT = "put the call under 'if __name__ == \"__main__\":'"


def unguarded_main_line() -> tuple[str, int] | None:
    """``(script, line)`` when the main script is running its top-level code at ``line``,
    outside an ``if __name__ == "__main__":`` block (a fresh process would run it again);
    ``None`` otherwise (``python -c``, a notebook, the call under the guard, or made later
    from a thread)."""
    main = sys.modules.get("__main__")
    path = getattr(main, "__file__", None)
    if main is None or not path or not os.path.isfile(path):
        return None  # python -c, stdin, a notebook: a child has no script to re-run
    frame: types.FrameType | None = sys._getframe(1)
    line = None
    while frame is not None:  # the outermost frame of the script's own top level
        if frame.f_globals is main.__dict__ and frame.f_code.co_name == "<module>":
            line = frame.f_lineno
        frame = frame.f_back
    if line is None:
        return None
    try:
        guarded = _guarded_lines(os.path.abspath(path), os.stat(path).st_mtime_ns)
    except (OSError, SyntaxError, ValueError):
        return None
    return None if any(first <= line <= last for first, last in guarded) else (path, line)


@lru_cache(maxsize=8)
def _guarded_lines(path: str, mtime_ns: int) -> tuple[tuple[int, int], ...]:
    """The line spans of the bodies of the script's top-level ``if __name__ == "__main__":``."""
    with open(path, "rb") as f:
        tree = ast.parse(f.read(), path)
    spans = []
    for node in tree.body:
        if isinstance(node, ast.If) and _is_main_test(node.test) and node.body:
            spans.append((node.body[0].lineno, max(n.end_lineno or n.lineno for n in node.body)))
    return tuple(spans)


def _is_main_test(test: ast.expr) -> bool:
    """``__name__ == "__main__"``, either way round."""
    if not (isinstance(test, ast.Compare) and len(test.ops) == 1 and isinstance(test.ops[0], ast.Eq)):
        return False
    sides = [test.left, test.comparators[0]]
    names = [s for s in sides if isinstance(s, ast.Name) and s.id == "__name__"]
    strings = [s for s in sides if isinstance(s, ast.Constant) and s.value == "__main__"]
    return len(names) == 1 and len(strings) == 1
