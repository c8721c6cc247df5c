"""Where the reproduction's prose quotes a verdict's numbers, they are claims.json's.

Each list that follows a ``<!-- claims-prose ... -->`` marker (in README.md and
docs/reproduction/README.md) has one bullet per claim: `` `claim-id` **verdict**: ...``. The
verdict must be the one ``docs/reproduction/claims.json`` holds, and every number in the
bullet must appear in that claim's statement, quoted sentence, test, measured values or reason there.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
CLAIMS = {c["id"]: c for c in json.loads((REPO / "docs" / "reproduction" / "claims.json").read_text())}
PAGES = ("README.md", "docs/reproduction/README.md")
NUMBER = re.compile(r"\d[\d,]*(?:\.\d+)?")


def bullets(page: str) -> list[str]:
    """The bullets of every claims-prose list of ``page`` (a bullet's continuation lines joined)."""
    out = []
    for block in (REPO / page).read_text().split("<!-- claims-prose")[1:]:
        lines = block.split("-->", 1)[1].strip("\n").split("\n\n")[0].splitlines()
        for line in lines:
            if line.startswith("- "):
                out.append(line)
            elif out:
                out[-1] += " " + line.strip()
    return out


@pytest.mark.parametrize("page", PAGES)
def test_every_quoted_number_is_the_claims_json_s(page):
    found = bullets(page)
    assert len(found) >= 10, f"{page}: no claims-prose list"
    for bullet in found:
        claim_id, verdict = re.match(r"- `([a-z0-9-]+)` \*\*([a-z ]+)\*\*", bullet).groups()
        claim = CLAIMS[claim_id]
        assert verdict == claim["verdict"], bullet
        haystack = " ".join(claim[k] for k in ("statement", "quote", "test", "measured", "reason")).replace(",", "")
        missing = [n for n in NUMBER.findall(bullet.split("**", 2)[2]) if n.replace(",", "").rstrip(".") not in haystack]
        assert not missing, f"{page}: {bullet}\nnumbers not in claims.json's {claim_id}: {missing}"
