"""The soak (tools/stewart_hil/soak.py, docs/reliability.md): the realtime rig on the circle for
five minutes in the guest, with no frame lost and every reaction explained by a stall of the
guest seen outside the supervisor (a gap in the plant's truth messages, a skipped period of the
controller's clock). A one-hour run is documented in docs/reliability.md."""

from __future__ import annotations

import pytest
from stewart_hil import soak

pytestmark = pytest.mark.hil

SOAK_S = 300.0  # issue 17: five minutes in CI


def test_the_realtime_rig_runs_five_minutes_without_losing_a_frame(tmp_path) -> None:
    r = soak.run_soak(SOAK_S, tmp_path / "soak")
    text = soak.summary_text(r)
    print(text)
    assert r.ok, text
    # It ran the whole time: the cycles of SOAK_S at the rate, less the periods the clock
    # skipped (counted overruns) and the boot before the first SYNC.
    assert r.cycles + r.controller["overruns"] >= SOAK_S / soak.T_S, text
