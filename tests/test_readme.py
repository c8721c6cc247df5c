"""The Python snippets of the README and of docs/ run as written, in seconds; README and docs name only files the repository holds.

Each ```python block is saved as a file and run as a script (``python snippet.py``, no
``__main__`` guard, as a reader would save it), in a fresh interpreter from the
repository's root. A block may be
marked, on the line before it, with an HTML comment (invisible on GitHub):

- ``<!-- readme-test: skip (why) -->``: not run (it needs a cluster, say), only compiled;
- ``<!-- readme-test: synthetic-sweep (...) -->``: run from a scratch folder that holds a
  small synthetic sweep at the ``runs/<name>`` its ``load_sweep`` names, for a block that
  reads a sweep's logs.
"""

from __future__ import annotations

import ast
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from slimebot.results.synthetic import job_config, job_id_of, simulate_incremental_run, write_job

REPO = Path(__file__).resolve().parents[1]
README = REPO / "README.md"
# the pages whose code blocks are run: the README and every page of docs/
PAGES = [README, *sorted((REPO / "docs").glob("*.md"))]
SNIPPET_TIMEOUT_S = 120  # "in seconds", with room for a machine busy with other work
BLOCK = re.compile(r"(?:<!-- readme-test: (?P<mark>[\w-]+)(?P<why>[^>]*)-->\n)?```python\n(?P<code>.*?)```", re.S)
# a path inside the repository, as the docs write one: a top-level folder, then a name
REPO_PATH = re.compile(r"(?<![\w./<>-])((?:runlog|envs|agents|orchestrator|results|sweeps|tools|tests|docs|shared)/[\w./-]*)")


def python_blocks() -> list[tuple[str, str | None, str]]:
    """(page: first line, mark, code) of every ```python block of the pages."""
    return [(f"{page.relative_to(REPO)}: {m['code'].splitlines()[0]}", m["mark"], m["code"])
            for page in PAGES for m in BLOCK.finditer(page.read_text())]


LOADED_SWEEP = re.compile(r"load_sweep\(\"runs/([\w.-]+)\"")


def synthetic_sweep(root: Path, name: str) -> None:
    """Two short incremental jobs (delta x eta) under ``root/runs/<name>``."""
    for seed, (delta, eta) in enumerate([(500.0, 1.0), (800.0, 4.0)]):
        config = job_config(delta=delta, eta=eta, seed=seed, total_steps=1_000_000, checkpoint_every=500_000,
                            name=name)
        write_job(root / "runs" / name / job_id_of(config), config, simulate_incremental_run(config))


@pytest.mark.parametrize("first_line, mark, code", python_blocks(), ids=[first for first, _, _ in python_blocks()])
def test_readme_python_block_runs(first_line, mark, code, tmp_path):
    compile(code, f"block {first_line!r}", "exec")
    if mark == "skip":
        pytest.skip(f"marked readme-test: skip ({first_line})")
    cwd = REPO
    if mark == "synthetic-sweep":
        loaded = LOADED_SWEEP.search(code)
        assert loaded, f"block {first_line!r}: a synthetic-sweep block loads runs/<name>"
        synthetic_sweep(tmp_path, loaded[1])
        cwd = tmp_path
    else:
        assert mark is None, f"unknown readme-test mark {mark!r}"
    # one torch thread: on a machine busy with other work, two OpenMP threads that wait for
    # each other make a second of PPO take half a minute (the jobs run one thread too)
    # PYTHONPATH: this checkout's code, as the script saved in the repository's root would
    # import it (saved in tmp_path, it would import whatever slimebot is installed)
    env = dict(os.environ, OMP_NUM_THREADS="1", MKL_NUM_THREADS="1", PYTHONPATH=str(REPO))
    script = tmp_path / "snippet.py"
    script.write_text(code)
    done = subprocess.run([sys.executable, str(script)], cwd=cwd, env=env, capture_output=True, text=True,
                          timeout=SNIPPET_TIMEOUT_S)
    assert done.returncode == 0, f"block {first_line!r} failed:\n{done.stderr[-3000:]}"


def test_the_readme_python_block_reads_a_sweep_its_tour_makes():
    """The tour's commands make the folder the Python block loads (a reader runs them in order)."""
    import tomllib

    text = README.read_text()
    tour = text[text.index("## A ten-line tour"):text.index("## Documentation")]
    made = {tomllib.loads((REPO / path).read_text())["sweep"]["name"]
            for path in re.findall(r"slimebot sweep run (sweeps/[\w.-]+\.toml) --results runs", tour)}
    loaded = LOADED_SWEEP.findall(tour)
    assert made and loaded and set(loaded) <= made, (loaded, made)


def test_the_pages_have_python_blocks_and_skip_only_with_a_reason():
    blocks = python_blocks()
    assert len(blocks) >= 8 and any(first.startswith("README.md") for first, _, _ in blocks)
    for page in PAGES:
        for m in BLOCK.finditer(page.read_text()):
            if m["mark"] == "skip":
                assert m["why"].strip(" ()"), f"{page.name}: a skipped block says why"


def test_the_readme_is_a_short_entry_that_links_every_page_of_docs():
    text = README.read_text()
    assert len(text.splitlines()) <= 313  # half of the 626 lines it had when it held everything
    for page in sorted((REPO / "docs").glob("*.md")):
        assert f"docs/{page.name}" in text, f"README does not link docs/{page.name}"
    assert "pip install -c constraints.txt -e . && slimebot sweep run sweeps/smoke.toml --results runs && " \
           "slimebot figures --results runs --out runs/figures" in text
    assert 'pip install -c constraints.txt -e ".[test]" && python -m pytest' in text


def _doc_texts() -> dict[str, str]:
    """README, the docs pages and every module docstring: what a reader follows to a file."""
    texts = {"README.md": README.read_text()}
    texts.update({str(p.relative_to(REPO)): p.read_text() for p in sorted((REPO / "docs").glob("*.md"))})
    for path in sorted(REPO.glob("*/**/*.py")):
        rel = str(path.relative_to(REPO))
        if rel.split("/")[0] in {"runlog", "envs", "agents", "orchestrator", "results", "slimebot", "tools", "tests"}:
            texts[rel] = ast.get_docstring(ast.parse(path.read_text())) or ""
    return texts


def test_docs_refer_only_to_files_the_repository_holds():
    missing = []
    for name, text in _doc_texts().items():
        for m in REPO_PATH.finditer(text):
            ref = m[1].rstrip(".")  # a path may end a sentence
            if text[m.end():m.end() + 1] in ("<", "*"):
                continue  # a pattern (tests/test_<package>_*.py), not a file
            if ref.startswith("shared/") or not (REPO / ref).exists():  # shared/: the specs beside the checkout
                missing.append(f"{name}: {ref}")
    assert not missing, "references to files the repository does not hold:\n" + "\n".join(missing)


def test_the_docs_say_how_to_install_the_cpu_torch_and_open_a_log_in_foxglove():
    readme = README.read_text()
    assert "PyTorch's CPU wheel index" in readme and "--index-url" in readme
    figures = (REPO / "docs" / "figures.md").read_text()
    assert "docs/foxglove/training.json" in figures and "log/segment-*.mcap" in figures
    envs = (REPO / "docs" / "envs.md").read_text()
    assert 'gym.make("slimebot:SlimebotVolley-v0"' in envs and "envs:SlimebotVolley" not in envs
    assert 'gym.make("slimebot:SlimebotVolley-v0")' in readme
