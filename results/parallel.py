"""Worker processes for decoding logs and drawing figures: one policy for both."""

from __future__ import annotations

import os
import sys
from concurrent.futures import ProcessPoolExecutor
from multiprocessing import get_context
from typing import Callable, Iterable

from slimebot.runlog.mainscript import unguarded_main_line


def can_spawn() -> bool:
    """Whether fresh ("spawn") worker processes can start: they re-import the main module, so
    a main script must be a real file (not ``python - <<EOF`` or ``python -c``)."""
    main_file = getattr(sys.modules.get("__main__"), "__file__", None)
    return main_file is None or os.path.isfile(main_file)


def pool_map(function: Callable, items: list, *more: Iterable, workers: int | None = None) -> list:
    """``[function(item, ...) for item in items]``, on ``workers`` processes (default: the
    cores) when there is enough to share, else here. Spawned, not forked: safe whatever
    threads the caller runs. Called from a script's top level without a main guard (where a
    spawned process would run the script again), it works here, on one process."""
    workers = min(len(items), workers or os.cpu_count() or 1)
    extra = [list(m) for m in more]
    if workers <= 1 or len(items) < 3 or not can_spawn() or unguarded_main_line() is not None:
        return [function(item, *(m[i] for m in extra)) for i, item in enumerate(items)]
    with ProcessPoolExecutor(workers, mp_context=get_context("spawn")) as pool:
        return list(pool.map(function, items, *extra, chunksize=max(1, len(items) // (4 * workers))))
