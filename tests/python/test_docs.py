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
    r"\b(?:issue|session)s? #?\d+"  # issue 17, session 15
    r"|\bstops? \d+\b(?!\s*(?:ms|s\b|us|µs|mm|µm|cycles?|periods?|SYNCs?))"  # stop 27, not 200 ms
    r"|results/[\w.-]+/(?:s|t)\d+[\w-]*"  # results/faults/s22a, results/soak/s16-rt6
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
        and p not in ("CHANGELOG.md", "tests/python/test_docs.py")  # history; the pattern's tests
        and (ROOT / p).is_file()
    ]
    hits = []
    for p in files:
        for n, line in enumerate((ROOT / p).read_text(errors="replace").splitlines(), 1):
            if m := HISTORY.search(line):
                hits.append(f"{p}:{n}: {m.group(0)}")
    assert not hits, "\n".join(hits)


def test_the_history_pattern_catches_what_it_should() -> None:
    for text in ("issue 17", "session 15's last", "Stop 27", "results/faults/s22a", "results/t20"):
        assert HISTORY.search(text), text
    for text in ("quick stop 200 ms into it", "the stop 3 cycles later", "results/run/<time>/"):
        assert not HISTORY.search(text), text
