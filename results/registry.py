"""Claims registered before the data: what a sweep was launched under, and what changed since.

``slimebot sweep run`` writes ``claims-registered.json`` into the sweep folder when it makes
the folder (:func:`register`): every claim's definition (:meth:`slimebot.results.claims.Claim.definition`:
statement, quoted sentence, test, parameters, and a digest of its check's code) and the
registry's digest over them. A resumed or extended sweep keeps the file it was launched with.

``slimebot figures`` decides every claim under the registered parameters
(:func:`decide_registered`); where the current code's definition differs, the result carries
the current verdict too and names what changed, and the report's History section lists it.
A claim the sweep did not register (added since) is decided under its current definition and
says so; a sweep made before registration existed is decided under the current definitions.
"""

from __future__ import annotations

import datetime as dt
import hashlib
import json
from importlib import metadata
from pathlib import Path

from slimebot.results.claims import CLAIMS, Claim, ClaimResult, Facts, decide
from slimebot.results.loaders import Sweep

REGISTRATION = "claims-registered.json"


def definitions(claims: tuple[Claim, ...] = CLAIMS) -> list[dict]:
    return [c.definition() for c in claims]


def digest(defs: list[dict]) -> str:
    """The registry's digest: SHA-256 of the definitions as canonical JSON (first 16 hex digits)."""
    return hashlib.sha256(json.dumps(defs, sort_keys=True).encode()).hexdigest()[:16]


def current_digest() -> str:
    return digest(definitions())


def registration(claims: tuple[Claim, ...] = CLAIMS) -> dict:
    defs = definitions(claims)
    try:
        version = metadata.version("slimebot")
    except metadata.PackageNotFoundError:
        version = "unknown"
    return {"digest": digest(defs), "registered_at": dt.datetime.now(dt.timezone.utc).isoformat(timespec="seconds"),
            "slimebot": version, "claims": defs}


def register(sweep_dir: Path | str) -> Path:
    """Write the registration into a sweep folder, unless it has one (the launch's stays)."""
    path = Path(sweep_dir) / REGISTRATION
    if not path.exists():
        path.write_text(json.dumps(registration(), indent=1) + "\n")
    return path


def load(sweep_dir: Path | str) -> dict | None:
    path = Path(sweep_dir) / REGISTRATION
    return json.loads(path.read_text()) if path.is_file() else None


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


def decide_registered(sweep: Sweep, registered: dict | None,
                      claims: tuple[Claim, ...] = CLAIMS) -> tuple[list[ClaimResult], list[str]]:
    """Every current claim decided under the sweep's registration, and the History's lines."""
    facts = Facts(sweep)
    if registered is None:
        return [decide(facts, c) for c in claims], [
            f"This sweep registered no claims when it was launched (its folder predates registration): every verdict "
            f"below is under the current definitions (digest `{current_digest()}`), which may have been written "
            f"after its data existed."]
    by_id = {d["id"]: d for d in registered["claims"]}
    results, history = [], []
    for c in claims:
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
        diff = changes(reg, json.loads(json.dumps(c.definition())))   # as the file holds it (tuples as lists)
        if diff:
            now = decide(facts, c)
            result.current, result.changes = now.verdict, "; ".join(diff)
            history.append(f"- `{c.id}`: changed since the launch ({result.changes}); verdict under the registered "
                           f"definition **{result.verdict}**, under the current one **{now.verdict}**.")
        results.append(result)
    current = {c.id for c in claims}
    history += [f"- `{i}`: registered at launch, no longer in the code; not decided." for i in by_id if i not in current]
    return results, history or ["No claim changed since the sweep registered them."]
