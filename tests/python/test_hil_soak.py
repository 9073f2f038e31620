"""The soak (tools/stewart_hil/soak.py, docs/reliability.md, "Soak"): the rig on the circle for
five minutes of its time in the guest, in lockstep, with no frame lost, no allocation in the
tick, no reaction and the safe stop at the end.

Lockstep, not realtime: the realtime soak in the TCG guest failed 1 of 8 healthy five-minute runs
at the code that judges late TPDOs (2026-12-17): a 440 ms freeze of the whole guest let the
platform fly open loop under the last forces, and the quick stop from that speed left it where the
drives cannot hold it, so no fault reset could bring it back (docs/reliability.md "Soak"). A test
that fails healthy runs stops every submission. The realtime soak is `./hil soak`, its measured
runs in docs/reliability.md."""

from __future__ import annotations

import pytest
from stewart_hil import soak

pytestmark = pytest.mark.hil

SOAK_S = 300.0  # issue 17: five minutes


def test_the_rig_runs_five_minutes_without_losing_a_frame_or_reacting(tmp_path) -> None:
    r = soak.run_soak(SOAK_S, tmp_path / "soak", clock="lockstep")
    text = soak.summary_text(r)
    print(text)
    assert r.ok, text
    assert not r.reactions, text
    # All of it ran: in lockstep one cycle per period of trajectory time, plus the enabling
    # and the safe stop.
    assert r.cycles >= SOAK_S / soak.T_S, text
