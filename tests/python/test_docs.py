"""The repository reads as a product: user docs no larger than a reader takes in (25 KB a page),
and no process history in README, docs or source comments (issue, session or stop numbers, run
folders under results/ that a clone does not have). Dated history belongs in CHANGELOG.md."""

from __future__ import annotations

import re
import subprocess

import pytest
from stewart_hil.paths import ROOT

MAX_PAGE_BYTES = 25_000
HISTORY = re.compile(
    # an issue or session number; a stop number (not a stop of a duration or a count); a run
    # folder named by its session under results/
    r"\b(?:issue|session)s? #?\d+"
    r"|\bstops? \d+\b(?!\s*(?:ms|s\b|us|µs|mm|µm|cycles?|periods?|SYNCs?))"
    r"|results/[\w.-]+/(?:s|t)\d+[\w-]*"
    r"|results/(?:s|t)\d+[\w-]*",
    re.IGNORECASE,
)
SOURCE_SUFFIXES = (".py", ".cpp", ".hpp", ".cmake", ".toml", ".sh", ".txt", ".md", ".lcm")


def tracked(*patterns: str) -> list[str]:
    r = subprocess.run(["git", "ls-files", *patterns], cwd=ROOT, capture_output=True, text=True)
    if r.returncode != 0:
        pytest.fail(f"git ls-files failed: {r.stderr}")
    return [p for p in r.stdout.splitlines() if p]


def test_no_doc_page_is_over_25_kb() -> None:
    pages = tracked("README.md", "docs/*.md")
    assert pages
    big = {p: (ROOT / p).stat().st_size for p in pages}
    assert not {p: n for p, n in big.items() if n > MAX_PAGE_BYTES}, big


def test_no_process_history_in_readme_docs_or_source() -> None:
    files = [
        p
        for p in tracked()
        if p.endswith(SOURCE_SUFFIXES)
        and p != "CHANGELOG.md"  # the place for dated history
        and (ROOT / p).is_file()
    ]
    hits = []
    for p in files:
        for n, line in enumerate((ROOT / p).read_text(errors="replace").splitlines(), 1):
            if m := HISTORY.search(line):
                hits.append(f"{p}:{n}: {m.group(0)}")
    assert not hits, "\n".join(hits)


def test_the_history_pattern_catches_what_it_should() -> None:
    # Built here, so that this file holds no such text itself.
    n = 17
    for text in (
        f"issue {n}",
        f"session {n}'s last",
        f"Stop {n}",
        f"results/faults/s{n}a",
        f"results/t{n}",
    ):
        assert HISTORY.search(text), text
    for text in (f"quick stop {n} ms into it", f"the stop {n} cycles later", "results/run/<time>/"):
        assert not HISTORY.search(text), text
