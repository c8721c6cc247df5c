"""How the game's step is compiled: numba's ``njit``, with the settings that keep its bits.

- No ``fastmath``: every multiply and add stays one IEEE operation in the written order
  (no FMA contraction, no reassociation), so the compiled game plays bit for bit as the
  numpy core it replaced (``tests/test_envs_golden.py``).
- ``error_model="numpy"``: a division by zero gives inf or nan as numpy does, with no
  check on every division (the game never divides by zero).
- ``cache=True``: the machine code is written beside the source (``__pycache__``, or
  ``NUMBA_CACHE_DIR``) on the first call in a fresh checkout and loaded from there by every
  later process; numba writes the cache files atomically, so processes starting together
  are fine. numba renews a function's cache when the function's own file changes, not when
  a compiled function it calls in another file does, nor when these settings do: the
  step's functions all live in ``envs/core.py``, and after a change here delete
  ``envs/__pycache__/core.*.nbi`` and ``.nbc`` (or touch ``envs/core.py``).

``NUMBA_DISABLE_JIT=1`` runs the same functions as plain Python (the same rules, slowly).
"""

from __future__ import annotations

import numba

compiled = numba.njit(cache=True, nogil=True, error_model="numpy")
