"""The soak (tools/stewart_hil/soak.py, docs/soak.md): the rig on the circle for
five minutes in the guest, once in lockstep and once at the guest's realtime rate, with no frame
lost, no allocation in the tick and the safe stop at the end.

In lockstep no reaction is allowed at all (a guest stall only slows the run down). In realtime
the TCG guest freezes for up to about 0.5 s and starves a process for longer, far beyond any
tolerance, so reactions come; each must be explained by such a stall, seen independently of the
supervisor (the soak's attribution), and the fault reset must bring the rig back. The drives'
SYNC watchdog is on (soak.SOAK_REALTIME): a freeze of the whole guest then ends in the drives'
quick stop once 200 ms of it have passed, not in an open-loop flight as long as the freeze.
The false-alarm rate, measured in repeated runs, is in docs/soak.md."""

from __future__ import annotations

import pytest
from stewart_hil.experiments import soak

pytestmark = pytest.mark.hil

SOAK_S = 300.0  # five minutes of the circle [s]


def test_the_rig_runs_five_minutes_without_losing_a_frame_or_reacting(tmp_path) -> None:
    r = soak.run_soak(SOAK_S, tmp_path / "soak", clock="lockstep")
    text = soak.summary_text(r)
    print(text)
    assert r.ok, text
    assert not r.reactions, text
    # All of it ran: in lockstep one cycle per period of trajectory time, plus the enabling
    # and the safe stop.
    assert r.cycles >= SOAK_S / soak.T_S, text


def test_the_rig_runs_five_minutes_at_the_guests_realtime_rate(tmp_path) -> None:
    r = soak.run_soak(SOAK_S, tmp_path / "soak-rt", clock="realtime")
    text = soak.summary_text(r)
    print(text)
    # No frame lost, no allocation, the safe stop at the end, every reaction explained by a
    # stall of the guest and followed by a fault reset that was taken (a reset refused for
    # soak.STUCK_S is a problem of its own).
    assert r.ok, text
    assert r.resets >= len(r.reactions), text
    # The whole five minutes on the wall clock: a cycle per grid point of trajectory time, but
    # for the grid points the controller's clock skipped (its overruns).
    assert r.cycles + int(r.controller["overruns"]) >= SOAK_S / soak.T_S, text
