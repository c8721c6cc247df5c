"""What a package carries besides code: its license, how to cite it, its type hints, its
changes, each where the tools that read them look."""

from __future__ import annotations

import tomllib
from pathlib import Path

import yaml

REPO = Path(__file__).resolve().parents[1]
THESIS_TITLE = ("Learning Decentralized Policies with Incremental Reinforcement Learning, Reward Shaping "
                "and Self-Play Learning")


def test_the_license_is_apache_2_and_the_package_metadata_says_so():
    assert (REPO / "LICENSE").read_text().lstrip().startswith("Apache License\n                           Version 2.0")
    project = tomllib.loads((REPO / "pyproject.toml").read_text())["project"]
    assert project["license"] == "Apache-2.0" and set(project["license-files"]) == {"LICENSE", "NOTICE"}
    assert "slimevolleygym" in (REPO / "NOTICE").read_text()  # the physics' origin, as its license asks


def test_citation_cites_this_software_and_the_thesis():
    citation = yaml.safe_load((REPO / "CITATION.cff").read_text())
    assert citation["cff-version"] == "1.2.0" and citation["type"] == "software" and citation["authors"]
    version = tomllib.loads((REPO / "pyproject.toml").read_text())["project"]["version"]
    assert citation["version"] == version
    thesis = citation["preferred-citation"]
    assert thesis["type"] == "thesis" and thesis["title"] == THESIS_TITLE and thesis["authors"]
    assert "Stellenbosch University" in thesis["institution"]["name"]


def test_every_package_is_typed_and_ships_its_marker():
    for package in ("runlog", "envs", "agents", "orchestrator", "results"):
        assert (REPO / package / "py.typed").is_file(), package
    data = tomllib.loads((REPO / "pyproject.toml").read_text())["tool"]["setuptools"]["package-data"]
    assert "py.typed" in data["*"]


def test_the_changelog_holds_the_0_2_0_migration_note():
    text = (REPO / "CHANGELOG.md").read_text()
    version = tomllib.loads((REPO / "pyproject.toml").read_text())["project"]["version"]
    assert f"## {version}" in text and "[curriculum]" in text and "Finish it with the version that made it" in text
