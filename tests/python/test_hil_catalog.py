"""The fault catalog (docs/fault-catalog.md, tools/stewart_hil/faults.py), each case a HIL test in
the guest: the fault injected during a run at 50 Hz, lockstep or realtime as the case says (a
stewart-faultbridge rule between the controller on vcan0 and the plant on vcan1, a signal to a
process, a plant scenario, a command on vcan0; case 26's files are refused before any run), and
the expectation
the case derives from the configuration asserted: which reaction, how many cycles after the
first affected frame (the bound and its derivation are in the case's `Expect.why`), or that no
reaction came where the fault is within a tolerance; how far the platform moved from where the
reaction began (`Expect.excursion_um`, from the ramp, the delay and the load:
faults.stop_bound_um; where the drives stop on their own, from the time they hold their last
forces and the run's own motion before the fault: faults.open_loop_bound_um); the counters it
must leave; the drives' own reaction where the controller is gone; the fault reset where
recovery is meant to work."""

from __future__ import annotations

import signal

import pytest
from stewart_hil.experiments import faults

pytestmark = pytest.mark.hil


@pytest.mark.parametrize("number", [c.number for c in faults.CASES])
def test_catalog_case(number: str, tmp_path) -> None:
    c = faults.case(number)
    # A run the guest degraded before the injection (it reacted before the fault) measures
    # nothing and is run again (faults.ATTEMPTS, derived there from the measured rate).
    r = faults.run_case_retrying(c, tmp_path / f"case-{number}", plot=False)
    summary = {k: r.controller.get(k) for k in ("state", "cause", "latched_cycle", "overruns")}
    assert r.ok, (
        f"case {number} ({c.name}): {'; '.join(r.problems)}; expected: {c.expect.why}; "
        f"first affected cycle {r.first_cycle}, controller {summary}, "
        f"bridge rules {r.bridge.get('rules')}"
    )
    if c.expect.cause and c.expect.latency:
        assert r.latency is not None
    plant_killed = c.signal is not None and c.signal[:2] == ("plant", signal.SIGKILL)
    if r.cause and not plant_killed:  # a killed plant publishes no truth any more
        # Every reaction ends held: the drives disabled or on their brakes (plant truth). Brake
        # slips are reported, not asserted: a drive that resets (case 22) drops its leg for the
        # brake's closing time, and a leg the law drove on frozen data (case 15) is still moving
        # when its brake closes (178 slips in one run).
        assert r.safe_cycles is not None, "the drives never reached a held state"
    if faults.sil_takes(c):
        # The same case in the SIL (`stewart-sil --faults`: the bridge's rule engine between
        # in-memory buses, in simulated time), held against this run within the case's spread.
        sil = faults.run_case_sil(c, tmp_path / f"case-{number}-sil")
        problems = faults.sil_problems(r, sil)
        assert not problems, (
            f"case {number} ({c.name}) in the SIL: {'; '.join(problems)}; "
            f"SIL first affected cycle {sil.first_cycle}, latched {sil.latched_cycle}, "
            f"faults {sil.summary.get('faults')}"
        )
