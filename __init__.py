"""This checkout imported as ``slimebot`` from the folder above it.

A clone in a folder named ``slimebot``, used from its parent folder (``python -c "import
slimebot"`` there), would be found first on ``sys.path`` as that folder: without this file
Python makes it a namespace package, ``slimebot/__init__.py`` never runs and
``SlimebotVolley-v0`` is never registered. This file loads the real package (``slimebot/``
inside it) in its place; from anywhere else it is never imported.
"""

import importlib.util
import sys
from pathlib import Path

_PACKAGE = Path(__file__).resolve().parent / "slimebot" / "__init__.py"
_spec = importlib.util.spec_from_file_location(__name__, _PACKAGE, submodule_search_locations=[str(_PACKAGE.parent)])
_module = importlib.util.module_from_spec(_spec)
sys.modules[__name__] = _module  # what the import returns: the real package, not this file
_spec.loader.exec_module(_module)
