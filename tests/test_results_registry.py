"""The registration covers the whole decision, is committed beside its report, and flags extensions.

The digest is over every claim's definition and every source file a verdict reads
(``slimebot.results.registry.decision_files``); these tests edit one helper in a copy of the
checkout and see it named, check the committed registrations against the code, and extend a
job of the committed fixture logs after its "launch" to see the report flag it.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from slimebot.results import registry
from slimebot.results.loaders import load_sweep

REPO = Path(__file__).resolve().parent.parent
FIXTURE = REPO / "tests" / "fixtures" / "claims-smoke"
DOCS = REPO / "docs" / "reproduction"


def copy_of_the_decision(tmp_path: Path) -> Path:
    for rel in registry.decision_files():
        (tmp_path / rel).parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(REPO / rel, tmp_path / rel)
    return tmp_path


def test_the_digest_covers_the_helpers_the_constants_and_slimebot_eval():
    files = registry.decision_files()
    for needed in ("results/claims.py", "results/claims_v3.py", "results/jobfacts.py", "results/stats.py",
                   "results/loaders.py", "results/figures.py", "results/bundle.py", "runlog/game.py",
                   "agents/eval_cli.py", "agents/evaluation.py"):
        assert needed in files, needed
    assert not any(f.startswith(("envs/", "orchestrator/")) for f in files)   # only results and runlog are followed


@pytest.mark.parametrize("edited, old, new", [
    ("results/jobfacts.py", "LATE_FRACTION = 0.25", "LATE_FRACTION = 0.3"),   # a helper's constant
    ("runlog/game.py", "MAX_DEPTH", "MAX_DEPTH "),                          # the game's constants
    ("agents/evaluation.py", "def evaluate(", "def evaluate( "),             # the code behind slimebot eval's numbers
])
def test_editing_one_file_a_verdict_reads_moves_the_digest_and_names_it(tmp_path, edited, old, new):
    registered = registry.registration(registry.LATEST)
    tree = copy_of_the_decision(tmp_path)
    assert registry.current_digest(root=tree) == registered["digest"]
    assert any("**Registered:**" in line for line in registry.status(registered, root=tree)[2])

    text = (tree / edited).read_text()
    assert old in text
    (tree / edited).write_text(text.replace(old, new, 1))
    then, now, lines = registry.status(registered, root=tree)
    assert now != then == registered["digest"]
    assert [line for line in lines if "Not the registered code" in line] == [
        f"- **Not the registered code:** {edited} changed. Each claim's verdict below is the current code's with the "
        "registered parameters; the report is not a registered one."]


def test_a_registration_edited_after_it_was_written_says_so():
    registered = registry.registration(registry.LATEST)
    registered["claims"][0]["params"]["level"] = 0.1
    assert "does not match its own digest" in registry.status(registered)[2][0]


def test_the_committed_registrations_are_the_code_s():
    """repro-v2's, reconstructed: scheme 1, the digest its launch recorded. thesis-v3's: registered
    before the program runs, so until its first bundle is committed it must be the current code's
    (a change to a file a verdict reads: rerun tools/register_program.py before the first part)."""
    v2 = json.loads((DOCS / registry.REGISTRATION).read_text())
    assert v2["digest"] == "1fd8a1ab3ca2e6e7" == registry.digest(v2["claims"]) == registry.current_digest(registry.REPRO_V2, 1)
    assert registry.claim_set_of(v2) == registry.REPRO_V2

    v3 = json.loads((DOCS / "thesis-v3" / registry.REGISTRATION).read_text())
    assert v3["claim_set"] == "thesis-v3" and v3["digest"] == registry.digest(v3["claims"], v3["sources"])
    fresh = registry.program_registration(REPO / "sweeps" / "thesis-v3" / "program.toml")
    assert v3["plan"] == fresh["plan"] and v3["parts"] == fresh["parts"] and v3["extension"] == fresh["extension"]
    assert len(v3["plan"]) == 220 and set(v3["plan"].values()) == {20_000_000, 40_000_000, 200_000_000}
    if not list((DOCS / "thesis-v3").glob("*.bundle.zip")):
        assert v3["digest"] == fresh["digest"], registry.source_changes(v3["sources"], fresh["sources"])

    # The shaped 3D arm at 40M: thesis-v3's part 12 jobs (the same ids: total_steps is not in
    # an id) to 40M, a program of its own under the same claims and code.
    shaped = json.loads((DOCS / "thesis-v3-shaped-40m" / registry.REGISTRATION).read_text())
    fresh = registry.program_registration(REPO / "sweeps" / "thesis-v3-shaped-40m" / "program.toml")
    assert shaped["plan"] == fresh["plan"] and shaped["parts"] == fresh["parts"] and shaped["extension"] == fresh["extension"]
    assert shaped["digest"] == v3["digest"] and set(shaped["plan"].values()) == {40_000_000}
    assert sorted(shaped["plan"]) == sorted(j for j, steps in v3["plan"].items() if steps == 200_000_000)
    if not list((DOCS / "thesis-v3-shaped-40m").glob("*.bundle.zip")):
        assert shaped["digest"] == fresh["digest"], registry.source_changes(shaped["sources"], fresh["sources"])


def test_an_extension_chosen_after_the_data_is_flagged_with_what_it_could_move(tmp_path):
    sweep = load_sweep(FIXTURE, workers=1)
    plan = {j: int(sweep.configs[j]["total_steps"]) for j in sweep.jobs["job_id"]}
    assert registry.decide_registered(sweep, registry.registration(registry.REPRO_V2, plan))[1][-1] == \
        "- No extension: every job ran under the budget registered at the launch, and no job was added."

    extended = "incremental-delta800-eta4-seed0-35116fc6"       # as if launched at 1M and raised to 2M later
    plan[extended] = 1_000_000
    results, history = registry.decide_registered(sweep, registry.registration(registry.REPRO_V2, plan))
    line = history[-1]
    assert line.startswith(f"- **Extension:** 1 job(s) raised past the registered budget (`{extended}` 1,000,000 -> "
                           "2,000,000)") and "registered no extension rule" in line
    could = line.split("which it could move: ")[1].split(". Verdicts")[0]
    assert "`incremental-beats-stationary-24`" in could and "`depth-0-learned`" not in could
    # at 1M the job was not at depth 24: the one incremental job left there cannot make the comparison
    assert "`incremental-beats-stationary-24` not enough data -> holds" in line

    ruled = registry.decide_registered(sweep, registry.registration(registry.REPRO_V2, plan, "every job to 2M"))[1][-1]
    assert 'registered this extension rule before it ran: "every job to 2M"' in ruled
