"""Register a program's claims before it runs: ``python tools/register_program.py sweeps/thesis-v3/program.toml``.

Writes ``docs/reproduction/<program>/claims-registered.json``
(:func:`slimebot.results.registry.program_registration`): the claim set's definitions, the
digest of every source file a verdict depends on, the plan (every part's job ids and budgets,
in the order the parts run) and the extension rule. Commit it before the first part runs; each
part, launched with ``slimebot sweep run``, then registers the same digest in its own folder.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))   # this checkout's slimebot (its __init__ maps slimebot.* onto the checkout's folders)

from slimebot.results.registry import REGISTRATION, program_registration  # noqa: E402


def main(argv: list[str]) -> int:
    if len(argv) != 1:
        print(__doc__.strip().splitlines()[0], file=sys.stderr)
        return 2
    registered = program_registration(Path(argv[0]))
    out = REPO / "docs" / "reproduction" / registered["program"] / REGISTRATION
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(registered, indent=1) + "\n")
    print(f"{out.relative_to(REPO)}: claim set {registered['claim_set']}, digest {registered['digest']}, "
          f"{len(registered['claims'])} claims, {len(registered['plan'])} jobs in {len(registered['parts'])} parts")
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
