"""The catalog's cases in the SIL (stewart-sil --faults, faults.run_case_sil) on the host: each
case the SIL takes reacts as its expectation says (the fault, the latency in its band), and the
comparison with a guest run (faults.sil_problems) flags a different reaction, a latency out of
the band and an excursion over the bound, and lets the alternatives a case allows pass.
The comparison with the guest's own run of each case is in test_hil_catalog."""

from __future__ import annotations

import pytest
from stewart_hil.experiments import faults
from stewart_hil.experiments.faults.sil import SilRun

TAKEN = [c.number for c in faults.CASES if faults.sil_takes(c)]


def test_the_sil_takes_the_lockstep_cases_without_a_signal_or_a_command():
    for c in faults.CASES:
        if c.number in TAKEN:
            assert c.clock == "lockstep" and c.signal is None and c.action is None, c.number
        elif c.clock == "lockstep" and not c.refusals:
            assert c.signal is not None or c.action is not None, c.number
    assert len(TAKEN) >= 10, TAKEN


@pytest.mark.parametrize("number", TAKEN)
def test_each_case_reacts_in_the_sil_as_its_expectation_says(number: str, tmp_path) -> None:
    c = faults.case(number)
    sil = faults.run_case_sil(c, tmp_path)
    allowed = c.expect.cause.split("|") if c.expect.cause else [""]
    assert sil.cause in allowed, (sil.cause, c.expect.cause, sil.summary.get("faults"))
    if c.expect.latency is not None:
        lo, hi = c.expect.latency
        assert sil.latency is not None and lo <= sil.latency <= hi, (sil.latency, c.expect.why)
    if c.rules:
        assert sil.applied > 0 and sil.first_cycle == faults.AT_SYNC, sil.summary["faults"]
    if c.expect.excursion_um is not None and sil.excursion_um is not None:
        assert sil.excursion_um <= c.expect.excursion_um, (sil.excursion_um, c.expect.excursion_why)


def _guest(number: str, cause: str, latency: int | None, excursion_um: float | None, applied=1):
    c = faults.case(number)
    r = faults.Result(c, cause=cause, latency=latency, applied=applied)
    r.excursion_um, r.bound_um = excursion_um, c.expect.excursion_um
    return r


def test_the_comparison_flags_what_differs_and_passes_what_the_case_allows() -> None:
    # Case 2: one latency (4), one reaction, a bound of 100 um.
    r = _guest("2", "missing TPDO", 4, 3.0)
    same = SilRun({}, cause="missing TPDO", latency=4, applied=5, excursion_um=2.9)
    assert faults.sil_problems(r, same) == []
    other = SilRun({}, cause="EMCY", latency=4, applied=5, excursion_um=2.9)
    assert any(p.startswith("reaction:") for p in faults.sil_problems(r, other))
    late = SilRun({}, cause="missing TPDO", latency=5, applied=5, excursion_um=2.9)
    assert any(p.startswith("latency:") for p in faults.sil_problems(r, late))
    far = SilRun({}, cause="missing TPDO", latency=4, applied=5, excursion_um=150.0)
    assert any(p.startswith("excursion:") for p in faults.sil_problems(r, far))
    idle = SilRun({}, cause="missing TPDO", latency=4, applied=0, excursion_um=2.9)
    assert any(p.startswith("rule applications:") for p in faults.sil_problems(r, idle))
    # Case 28 allows either reaction, in a band of 1-7 cycles: the SIL may give the other one.
    r = _guest("28", "implausible position", 5, 4.0)
    alt = SilRun({}, cause="conflicting TPDO", latency=2, applied=41, excursion_um=4.0)
    assert faults.sil_problems(r, alt) == []
