"""Claims registered before the data: what a sweep was launched under, and what changed since.

``slimebot sweep run`` writes ``claims-registered.json`` into the sweep folder when it makes
the folder (:func:`register`). It holds the whole decision as it stood at the launch:

- the claim set's name (:data:`CLAIM_SETS`: ``repro-v2`` for the `fast`-recipe program,
  ``thesis-v3`` for the thesis-recipe one and every sweep launched since) and every claim's
  definition (:meth:`slimebot.results.claims.Claim.definition`: statement, quoted sentence,
  test, parameters, and a digest of its check's own code);
- ``sources``: a digest of every source file a verdict depends on (:func:`decision_files`):
  the results modules the claims import, followed import by import through
  ``slimebot.results`` and ``slimebot.runlog`` (the loaders, the statistics, the per-job
  facts, the figures' grouping of jobs, the game's constants such as ``MAX_DEPTH``), and the
  code behind the numbers ``slimebot eval`` writes (``agents/eval_cli.py``,
  ``agents/evaluation.py``). Whole files are hashed, not functions: a change anywhere in a
  file that a verdict reads shows, at the price of also showing changes that move no
  verdict (a comment), which the report then names so a reader can judge;
- ``plan``: each job's budget (``total_steps``) at the launch, and the sweep's ``extension``
  rule, if it states one: a budget raised later is an extension (:func:`extensions`);
- ``digest``: SHA-256 over all of the above but the plan (first 16 hex digits).

``slimebot figures`` decides every claim under the registered parameters
(:func:`decide_registered`). The report calls its verdicts registered only when the current
code's digest equals the registered one; otherwise its History section names each claim
and each file that changed, with the verdict under the current code beside it.

A registration written before 0.7.0 (scheme 1, the ``repro-v2`` program's) covers each
claim's own check only, not the helpers, constants or ``slimebot eval``: its digest is
checked as it was made, and the report says what it did not cover.
"""

from __future__ import annotations

import ast
import datetime as dt
import hashlib
import json
import subprocess
from importlib import metadata
from pathlib import Path

from slimebot.results.claims import CLAIMS, Claim, ClaimResult, Facts, decide
from slimebot.results.claims_v3 import CLAIM_SET as THESIS_V3
from slimebot.results.claims_v3 import CLAIMS_V3
from slimebot.results.loaders import Sweep
from slimebot.runlog.errors import UserInputError

REGISTRATION = "claims-registered.json"
SCHEME = 2
REPRO_V2 = "repro-v2"
CLAIM_SETS: dict[str, tuple[Claim, ...]] = {REPRO_V2: CLAIMS, THESIS_V3: CLAIMS_V3}
LATEST = THESIS_V3                       # what a sweep launched now registers

CHECKOUT = Path(__file__).resolve().parents[1]   # the folder holding results/, runlog/, agents/
# Where the decision starts: the claims and their verdict rules, and slimebot eval's numbers;
# decision_files follows their imports within FOLLOWED.
DECISION_ROOTS = ("results/claims.py", "results/claims_v3.py", "results/registry.py", "results/jobfacts.py",
                  "results/stats.py", "results/bundle.py", "runlog/game.py", "agents/eval_cli.py", "agents/evaluation.py")
FOLLOWED = ("results", "runlog")


# ----------------------------------------------------------------------------- what is hashed

def _imports(path: Path) -> set[str]:
    """The ``slimebot.<package>.<module>`` names a source file imports, anywhere in it."""
    names = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.ImportFrom) and node.module:
            names |= {node.module, *(f"{node.module}.{a.name}" for a in node.names)}
        elif isinstance(node, ast.Import):
            names |= {a.name for a in node.names}
    return names


def decision_files(root: Path = CHECKOUT) -> list[str]:
    """Every source file a verdict depends on, relative to ``root``: :data:`DECISION_ROOTS` and,
    import by import, the modules of :data:`FOLLOWED` they reach."""
    todo, seen = list(DECISION_ROOTS), set()
    while todo:
        rel = todo.pop()
        if rel in seen or not (root / rel).is_file():
            continue
        seen.add(rel)
        for name in _imports(root / rel):
            parts = name.split(".")
            if len(parts) >= 3 and parts[0] == "slimebot" and parts[1] in FOLLOWED:
                todo += [f"{parts[1]}/{parts[2]}.py", f"{parts[1]}/{parts[2]}/__init__.py"]
    return sorted(seen)


def source_digests(root: Path = CHECKOUT) -> dict[str, str]:
    """``{file: SHA-256 of its bytes (16 hex digits)}`` for :func:`decision_files`."""
    return {rel: hashlib.sha256((root / rel).read_bytes()).hexdigest()[:16] for rel in decision_files(root)}


def definitions(claims: tuple[Claim, ...] = CLAIMS_V3) -> list[dict]:
    # as the file holds them (tuples as lists), so that a loaded registration compares equal
    return json.loads(json.dumps([c.definition() for c in claims]))


def digest(defs: list[dict], sources: dict[str, str] | None = None) -> str:
    """SHA-256 of the definitions (and, from scheme 2 on, the source digests) as canonical JSON,
    first 16 hex digits. Without ``sources``: scheme 1's digest, the definitions alone."""
    content = defs if sources is None else {"claims": defs, "sources": sources}
    return hashlib.sha256(json.dumps(content, sort_keys=True).encode()).hexdigest()[:16]


def claim_set_of(registered: dict | None) -> str:
    """The claim set a registration names; one from before claim sets (scheme 1) is ``repro-v2``'s."""
    if registered is None:
        return LATEST
    return registered.get("claim_set", REPRO_V2)


def current_digest(claim_set: str = LATEST, scheme: int = SCHEME, root: Path = CHECKOUT) -> str:
    """The digest the current code gives ``claim_set`` under ``scheme`` (1: the claims alone)."""
    defs = definitions(CLAIM_SETS[claim_set])
    return digest(defs) if scheme == 1 else digest(defs, source_digests(root))


def _commit(root: Path = CHECKOUT) -> str:
    try:
        out = subprocess.run(["git", "-C", str(root), "rev-parse", "--short", "HEAD"], capture_output=True, text=True,
                             timeout=10)
        return out.stdout.strip() if out.returncode == 0 else "unknown"
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def registration(claim_set: str = LATEST, plan: dict[str, int] | None = None, extension: str = "") -> dict:
    """The registration of ``claim_set`` as the current code defines it, with the sweep's plan."""
    defs = definitions(CLAIM_SETS[claim_set])
    sources = source_digests()
    try:
        version = metadata.version("slimebot")
    except metadata.PackageNotFoundError:
        version = "unknown"
    return {"scheme": SCHEME, "claim_set": claim_set, "digest": digest(defs, sources),
            "registered_at": dt.datetime.now(dt.timezone.utc).isoformat(timespec="seconds"),
            "slimebot": version, "commit": _commit(), "plan": dict(plan or {}), "extension": extension,
            "sources": sources, "claims": defs}


def register(sweep_dir: Path | str, plan: dict[str, int] | None = None, extension: str = "") -> Path:
    """Write the registration into a sweep folder, unless it has one (the launch's stays)."""
    path = Path(sweep_dir) / REGISTRATION
    if not path.exists():
        path.write_text(json.dumps(registration(LATEST, plan, extension), indent=1) + "\n")
    return path


def program_registration(program_file: Path | str) -> dict:
    """The registration of a program run in parts (``sweeps/<program>/program.toml``: ``[program]``
    ``name``, ``claims`` (a claim set), ``extension`` (its rule) and ``parts``, the part sweep
    files in the order they run): every part's jobs and budgets as one plan, in that order."""
    from slimebot.orchestrator.sweep import read_sweep_file   # the sweep files' own expansion into job ids
    from slimebot.runlog.config_keys import read_toml

    program_file = Path(program_file)
    program = read_toml(program_file, "program file").get("program", {})
    missing = [k for k in ("name", "claims", "extension", "parts") if k not in program]
    if missing or program.get("claims") not in CLAIM_SETS:
        raise UserInputError(f"{program_file}: [program] needs name, claims (one of {', '.join(CLAIM_SETS)}), extension "
                             f"and parts (missing or wrong: {', '.join(missing) or 'claims'})")
    plan, order = {}, []
    for part in program["parts"]:
        sweep = read_sweep_file(program_file.parent / part)
        if sweep.extension != program["extension"]:
            raise UserInputError(f"{program_file.parent / part}: its [sweep] extension differs from the program's")
        plan.update({job.id: int(job.config["total_steps"]) for job in sweep.jobs})
        order.append({"part": Path(part).stem, "sweep": sweep.name, "jobs": sweep.job_ids})
    return dict(registration(program["claims"], plan, program["extension"]), program=program["name"], parts=order)


def load(sweep_dir: Path | str) -> dict | None:
    path = Path(sweep_dir) / REGISTRATION
    return json.loads(path.read_text()) if path.is_file() else None


# ----------------------------------------------------------------------------- what changed

def changes(registered: dict, current: dict) -> list[str]:
    """What differs between a claim's registered and current definitions, in words."""
    out = []
    for key in ("statement", "quote", "figures"):
        if registered.get(key) != current.get(key):
            out.append(key)
    old, new = registered.get("params", {}), current.get("params", {})
    for key in sorted(set(old) | set(new)):
        if old.get(key) != new.get(key):
            out.append(f"{key} {old.get(key, '(none)')} -> {new.get(key, '(none)')}")
    if registered.get("code") != current.get("code"):
        out.append("the check's code (the registered verdict is the current code run with the registered parameters)")
    elif registered.get("test") != current.get("test") and not any(old.get(k) != new.get(k) for k in set(old) | set(new)):
        out.append("the test's wording")
    return out


def source_changes(registered: dict[str, str], current: dict[str, str]) -> list[str]:
    """The decision's files that changed, appeared or went since the registration."""
    return ([f"{f} changed" for f in sorted(set(registered) & set(current)) if registered[f] != current[f]]
            + [f"{f} is new" for f in sorted(set(current) - set(registered))]
            + [f"{f} is gone" for f in sorted(set(registered) - set(current))])


def status(registered: dict | None, root: Path = CHECKOUT) -> tuple[str, str, list[str]]:
    """(the registered digest, the current code's digest under the same scheme, the History's
    opening lines): whether the report's verdicts are registered ones, and if not, what changed."""
    claim_set = claim_set_of(registered)
    if registered is None:
        return "", current_digest(claim_set, root=root), [
            f"This sweep registered no claims when it was launched (its folder predates registration): every verdict "
            f"below is under the current definitions of the `{claim_set}` claims (digest "
            f"`{current_digest(claim_set, root=root)}`), which may have been written after its data existed."]
    scheme = int(registered.get("scheme", 1))
    sources = registered.get("sources") if scheme >= 2 else None
    current = current_digest(claim_set, scheme, root)
    lines = []
    if digest(registered["claims"], sources) != registered["digest"]:
        lines.append(f"- **The registration file does not match its own digest** `{registered['digest']}`: it was edited "
                     "after it was written. The verdicts below are under its contents as they are now.")
    if scheme < 2:
        lines.append(f"- The registration (scheme 1, claim set `{claim_set}`) covers each claim's words, parameters and "
                     "own check; the helpers it calls, the constants, the loaders and `slimebot eval`'s code were not "
                     "registered, so a change there does not show below.")
    if current == registered["digest"] and not lines:
        lines.append(f"- **Registered:** the current code's digest `{current}` equals the registered one: the whole "
                     "decision (every claim and every file it depends on) is as it was at the launch.")
    elif sources is not None:
        moved = source_changes(sources, source_digests(root))
        if moved:
            lines.append("- **Not the registered code:** " + "; ".join(moved) + ". Each claim's verdict below is the "
                         "current code's with the registered parameters; the report is not a registered one.")
    return registered["digest"], current, lines


def decide_registered(sweep: Sweep, registered: dict | None) -> tuple[list[ClaimResult], list[str]]:
    """Every claim of the registered set decided under the sweep's registration, and the History's
    lines; a sweep with none is decided under the latest set's current definitions."""
    claims = CLAIM_SETS[claim_set_of(registered)]
    facts = Facts(sweep)
    _, _, history = status(registered)
    if registered is None:
        return [decide(facts, c) for c in claims], history
    by_id = {d["id"]: d for d in registered["claims"]}
    results, reads = [], {}
    for c in claims:
        facts.read = set()
        reg = by_id.get(c.id)
        if reg is None:
            result = decide(facts, c)
            result.changes = "not registered at launch (added since)"
            result.current = result.verdict
            history.append(f"- `{c.id}`: added after the launch; decided under its current definition: {result.verdict}.")
            results.append(result)
            continue
        result = decide(facts, c, reg["params"])
        result.test = reg["test"]
        diff = changes(reg, definitions((c,))[0])
        if diff:
            now = decide(facts, c)
            result.current, result.changes = now.verdict, "; ".join(diff)
            history.append(f"- `{c.id}`: changed since the launch ({result.changes}); verdict under the registered "
                           f"definition **{result.verdict}**, under the current one **{now.verdict}**.")
        results.append(result)
        reads[c.id] = facts.read
    current = {c.id for c in claims}
    history += [f"- `{i}`: registered at launch, no longer in the code; not decided." for i in by_id if i not in current]
    if not any(line.startswith("- `") for line in history):
        history.append("No claim changed since the sweep registered them.")
    return results, history + extension_lines(sweep, registered, results, reads)


# ----------------------------------------------------------------------------- extensions

def extensions(sweep: Sweep, registered: dict) -> tuple[dict[str, tuple[int, int]], list[str]]:
    """Against the registered plan: the jobs whose budget was raised since the launch
    (``{job: (registered, now)}``) and the jobs added since (none of these is an extension the
    plan made; the sweep's registered ``extension`` rule says whether it allowed them)."""
    plan = registered.get("plan") or {}
    budgets = {j: int(sweep.configs[j].get("total_steps", 0)) for j in sweep.jobs["job_id"]}
    raised = {j: (int(plan[j]), b) for j, b in budgets.items() if j in plan and b > int(plan[j])}
    return raised, sorted(j for j in budgets if j not in plan)


def extension_lines(sweep: Sweep, registered: dict, results: list[ClaimResult], reads: dict[str, set[str]]) -> list[str]:
    """The History's lines on extensions: which jobs, under which rule, which claims read them (the
    extension could move those) and which verdicts it did move (decided without it)."""
    if not registered.get("plan"):
        return ["- The registration holds no plan (it predates 0.7.0): an extension of this sweep cannot be told from "
                "its files. Any the program made is told in its report by hand."]
    raised, added = extensions(sweep, registered)
    if not raised and not added:
        return ["- No extension: every job ran under the budget registered at the launch, and no job was added."]
    rule = registered.get("extension", "")
    what = [f"{len(raised)} job(s) raised past the registered budget (" + ", ".join(
        f"`{j}` {a:,} -> {b:,}" for j, (a, b) in sorted(raised.items())) + ")"] if raised else []
    what += [f"{len(added)} job(s) added since the launch (" + ", ".join(f"`{j}`" for j in added) + ")"] if added else []
    judged = (f"The sweep registered this extension rule before it ran: \"{rule}\"; each extension above is to be read "
              "against it." if rule else "**The sweep registered no extension rule: this extension was chosen after "
              "data existed.**")
    touched = set(raised) | set(added)
    could = [r.id for r in results if reads.get(r.id, set()) & touched]
    from slimebot.results.bundle import truncated   # the data without the extension

    before, _ = decide_registered(truncated(sweep, {j: a for j, (a, _) in raised.items()}, set(added)),
                                  dict(registered, plan={}))
    moved = [f"`{r.id}` {b.verdict} -> {r.verdict}" for r, b in zip(results, before) if b.verdict != r.verdict]
    return [f"- **Extension:** {'; '.join(what)}. {judged} Claims that read these jobs, which it could move: "
            + (", ".join(f"`{c}`" for c in could) or "none") + ". Verdicts without it -> with it: "
            + (", ".join(moved) or "none moved") + "."]
