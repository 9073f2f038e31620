"""Timing tier (markers `timing` and `hil`, in the HIL environment of `./hil test`): the rig's
controller with the wall clock against cyclictest measured in the same run, on the same CPU, at
the same interval and priority, with the rig's traffic on the bus from a lower-priority copy of
the controller (stewart_hil.timing_run.run_point); and the negative control, a higher-priority
SCHED_FIFO process on the controller's CPU stalling it for 1.5 periods, that makes the same
checks fail. Every bound is relative to the same run's baseline or the period; docs/timing.md
has the repeated runs behind K_P99 and the measured false-alarm rate.
"""

from __future__ import annotations

import pytest
from hil_fixtures import require_hil_env
from stewart_hil.experiments import timing, timing_run

pytestmark = [pytest.mark.hil, pytest.mark.timing]

# Where it runs decides what it measures (timing.current_profile, docs/timing.md "Where the checks
# run"): in the TCG guest and on a native kernel without PREEMPT_RT one point at 50 Hz (the rate
# whose false alarms were measured in the guest: at 100 Hz its plant misses the half-period TPDO
# deadline in a large share of cycles); on a PREEMPT_RT kernel 500 Hz and 1 kHz (CAN FD).
PROFILE = timing.current_profile()
RATE_HZ, FD = PROFILE.points[0]
# 20 s: 1000 cycles and 1000 cyclictest samples at 50 Hz, so a p99 is the 10th-largest of each.
DURATION_S = 20.0
# The negative control stalls every 5 periods (plus 0.37 T): 20 % of the cycles, far above
# cyclictest's late fraction plus the margin, and with latencies up to a period on them.
STALL_EVERY = 5


def _report(pt: timing.Point, verdicts: list[timing.Verdict]) -> str:
    lines = [timing.table_row(pt)] + [
        f"{'ok' if v.ok else 'FAIL'} {v.check}: {v.detail}" for v in verdicts
    ]
    return "\n".join(lines)


@pytest.mark.parametrize(
    ("rate_hz", "fd"),
    PROFILE.points,
    ids=[f"{r:g}Hz{'-fd' if fd else ''}" for r, fd in PROFILE.points],
)
def test_timing_is_within_the_same_run_baseline(tmp_path, rate_hz, fd):
    require_hil_env()
    pt = timing_run.run_point(rate_hz, False, fd, DURATION_S, tmp_path, plot=False)
    verdicts = timing.evaluate(pt)
    print(_report(pt, verdicts))
    assert pt.cycles >= 0.9 * DURATION_S * rate_hz, pt.cycles
    assert all(v.ok for v in verdicts), _report(pt, verdicts)
    assert pt.frames_missing_from_log == 0


def test_the_negative_control_makes_the_timing_checks_fail(tmp_path):
    require_hil_env()
    pt = timing_run.run_point(
        RATE_HZ, False, FD, DURATION_S, tmp_path, stall_every=STALL_EVERY, plot=False
    )
    verdicts = {v.check: v for v in timing.evaluate(pt)}
    print(_report(pt, list(verdicts.values())))
    # The late wake-up check must fail. The p99 check is reported: on a busy host cyclictest's
    # own p99 rises toward the stalled controller's (ratio 1.6 with a build beside it, where
    # the late wake-ups still failed at z > 3: docs/timing.md "The negative control").
    missed = next(v for k, v in verdicts.items() if k.startswith("late wake-up fraction"))
    assert not missed.ok, _report(pt, list(verdicts.values()))
    # Each stall costs the controller one cycle (woken more than T/2 late, or a skipped period):
    # at least one in STALL_EVERY + 1 periods (the step is STALL_EVERY + 0.37 periods).
    assert pt.missed_fraction >= 1.0 / (STALL_EVERY + 1), pt.missed_fraction
    # The clock skips what it missed, it never catches up: still no SYNCs closer than T/2.
    catch_up = next(v for k, v in verdicts.items() if k.startswith("no two SYNCs"))
    assert catch_up.ok, catch_up.detail
