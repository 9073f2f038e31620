"""The test runner itself: pytest's exit code 5 (nothing collected) fails the run."""

from __future__ import annotations

import sys

from stewart_hil.commands.test import Tally, _junit_counts, run_pytest


def test_pytest_collecting_nothing_is_a_failure(tmp_path):
    empty = tmp_path / "empty"
    empty.mkdir()
    tally = Tally()
    run_pytest("pytest [empty]", tmp_path / "r.xml", tally, sys.executable, [str(empty)])
    assert any("collected no tests" in f for f in tally.failures), tally.failures


def test_junit_counts_of_pytest_and_ctest_reports(tmp_path):
    py = tmp_path / "py.xml"
    py.write_text(
        '<testsuites><testsuite name="pytest" errors="1" failures="2" skipped="3" tests="10">'
        "</testsuite></testsuites>"
    )
    assert _junit_counts(py) == (4, 3, 3)
    ct = tmp_path / "ct.xml"
    ct.write_text('<testsuite name="x" tests="25" failures="1" disabled="0" skipped="0"/>')
    assert _junit_counts(ct) == (24, 1, 0)
