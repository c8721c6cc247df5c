"""The one class of error that means "bad input the user can fix", and not a bug.

A sweep or job file with a wrong key, an option out of range, a model file that is not a
model, a damaged checkpoint: whatever names what is wrong with what the user gave raises
:class:`UserInputError`. The ``slimebot`` command prints such an error as one line and exits
with code 2; any other exception escaping a command is a bug, and keeps its traceback (exit
code 1). It is a ``ValueError``, so callers of the Python API that catch ``ValueError`` keep
catching it.
"""

from __future__ import annotations

import difflib
from collections.abc import Iterable


class UserInputError(ValueError):
    """Bad input from the user (a file, a key, an option, an argument): the message says what
    is wrong and where, in one line."""


def closest(word: str, choices: Iterable[str]) -> str | None:
    """The choice ``word`` was most likely meant to be (a typo's near miss), or ``None``:
    what an error's "did you mean ...?" offers."""
    found = difflib.get_close_matches(word, list(choices), n=1, cutoff=0.6)
    return found[0] if found else None
