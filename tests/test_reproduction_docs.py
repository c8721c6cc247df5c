"""Where the reproduction's prose quotes a verdict's numbers, they are claims.json's.

Each list that follows a ``<!-- claims-prose ... -->`` marker (in README.md and
docs/reproduction/README.md) has one bullet per claim: `` `claim-id` **verdict**: ...``. The
verdict must be the one the program's ``claims.json`` holds (``docs/reproduction/claims.json``,
or the file a marker names as ``claims-prose [path/claims.json]``), and every number in the
bullet must appear in that claim's statement, quoted sentence, test, measured values or reason there.
"""

from __future__ import annotations

import json
import re
import tomllib
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
DEFAULT_CLAIMS = "docs/reproduction/claims.json"
PAGES = ("README.md", "docs/reproduction/README.md")
NUMBER = re.compile(r"\d[\d,]*(?:\.\d+)?")
NAMED = re.compile(r"^\s*\[([^\]]+)\]")
# The programs run in parts (sweeps/<program>/program.toml), and those with a committed bundle.
PROGRAMS = sorted(p.parent.name for p in (REPO / "sweeps").glob("*/program.toml"))
BUNDLED = [p for p in PROGRAMS if any((REPO / "docs" / "reproduction" / p).glob("part-*.bundle.zip"))]


def claims_of(path: str) -> dict[str, dict]:
    return {c["id"]: c for c in json.loads((REPO / path).read_text())}


def bullets(page: str) -> list[tuple[str, str]]:
    """(the claims file, the bullet) for every bullet of every claims-prose list of ``page``
    (a bullet's continuation lines joined)."""
    out: list[tuple[str, str]] = []
    for block in (REPO / page).read_text().split("<!-- claims-prose")[1:]:
        marker, body = block.split("-->", 1)
        named = NAMED.match(marker)
        source = named.group(1) if named else DEFAULT_CLAIMS
        for line in body.strip("\n").split("\n\n")[0].splitlines():
            if line.startswith("- "):
                out.append((source, line))
            elif out:
                out[-1] = (out[-1][0], out[-1][1] + " " + line.strip())
    return out


@pytest.mark.parametrize("page", PAGES)
def test_every_quoted_number_is_the_claims_json_s(page):
    found = bullets(page)
    assert len(found) >= 10, f"{page}: no claims-prose list"
    for source, bullet in found:
        claim_id, verdict = re.match(r"- `([a-z0-9-]+)` \*\*([a-z ]+)\*\*", bullet).groups()
        claim = claims_of(source)[claim_id]
        assert verdict == claim["verdict"], bullet
        haystack = " ".join(claim[k] for k in ("statement", "quote", "test", "measured", "reason")).replace(",", "")
        missing = [n for n in NUMBER.findall(bullet.split("**", 2)[2]) if n.replace(",", "").rstrip(".") not in haystack]
        assert not missing, f"{page}: {bullet}\nnumbers not in claims.json's {claim_id}: {missing}"


@pytest.mark.parametrize("program", BUNDLED)
def test_a_program_s_report_is_what_its_committed_bundles_give(tmp_path, program):
    """``slimebot figures`` on the committed part bundles regenerates the committed report:
    the same claims.json, and the same report.md but for the line that says when it was made."""
    import subprocess
    import sys

    folder = REPO / "docs" / "reproduction" / program
    bundles = sorted(str(p.relative_to(REPO)) for p in folder.glob("part-*.bundle.zip"))  # as the report names them
    done = subprocess.run([sys.executable, "-m", "slimebot", "figures", "--results", *bundles, "--out", str(tmp_path),
                           "--workers", "1"], capture_output=True, text=True, cwd=REPO, timeout=300)
    assert done.returncode == 0, done.stderr[-3000:]
    assert json.loads((tmp_path / "claims.json").read_text()) == json.loads((folder / "claims.json").read_text())
    made = re.compile(r"generated \d{4}-\d\d-\d\d \d\d:\d\d UTC")
    assert made.sub("", (tmp_path / "report.md").read_text()) == made.sub("", (folder / "report.md").read_text())


@pytest.mark.parametrize("program", PROGRAMS)
def test_a_part_split_by_seeds_runs_its_part_s_jobs_once(program):
    """program.toml lets a part run in pieces by seeds (the same [base], a subset of [grid] seed):
    the pieces' jobs are the part's registered jobs, and each committed piece's bundle holds only
    its own file's jobs, none of them in another bundle. A piece cut at a job boundary leaves its
    last jobs to a later piece (part-03b's seed 9 to part-03c), so files may share jobs; bundles may not."""
    from slimebot.orchestrator.sweep import read_sweep_file
    from slimebot.results.bundle import read_bundle

    folder = REPO / "sweeps" / program
    docs = REPO / "docs" / "reproduction" / program
    plan = json.loads((docs / "claims-registered.json").read_text())["plan"]
    parts = tomllib.loads((folder / "program.toml").read_text())["program"]["parts"]
    split = {f[:7]: f for f in parts if any(folder.glob(f"{f[:7]}?-*.toml"))}   # "part-03": its file
    assert split, "no part of program.toml has pieces"
    bundled: set[str] = set()
    for name, part_file in split.items():
        part = set(read_sweep_file(folder / part_file).job_ids)
        pieces = {f.name[:8]: set(read_sweep_file(f).job_ids) for f in sorted(folder.glob(f"{name}?-*.toml"))}
        assert len(pieces) >= 2 and set().union(*pieces.values()) == part, name
        assert part <= set(plan)
        for piece, jobs in pieces.items():
            bundle = docs / f"{piece}.bundle.zip"
            if bundle.exists():
                manifest, _ = read_bundle(bundle)
                ids = {job["id"] for job in manifest["jobs"]}
                assert ids <= jobs, f"{bundle.name} holds jobs its piece file does not"
                assert not ids & bundled, f"{bundle.name} shares jobs with another bundle"
                bundled |= ids
