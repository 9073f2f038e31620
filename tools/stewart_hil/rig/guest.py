"""The test guest's rig settings: what the TCG guest's pace needs in lockstep and at its realtime
rate (GUEST_LOCKSTEP, GUEST_RT, GUEST_RT_SLOW_PEER), and whether this is the guest."""

from __future__ import annotations

import os

# The lockstep rig's pace in the TCG guest: at least this long between SYNCs [ms]. lcm-logger's
# LCM library queues at most 2000 received messages (1 MB) for its writer, and an unpaced
# lockstep cycle in the guest (about 3 ms) publishes faster than the guest's logger writes: its
# log loses frames and telemetry. At a 10 ms pace the logger keeps every message
# (test_hil_run checks that the log has them all).
GUEST_LOCKSTEP_MIN_PERIOD_MS = 10.0
# The wall-time watchdogs of a lockstep run in the guest (rig-file keys). Lockstep takes the guest's
# timing out of the cycle, but the heartbeats are wall time, and the TCG guest at times freezes
# whole, for up to about a second (the longest truth gap of a realtime soak: 996 ms). Freezes
# made from outside (qemu SIGSTOP for 0.6 s every 4.6 s, docs/soak.md) trip
# config/rig.toml's 200 ms consumer time (0x1016: EMCY from every drive) and its 250 ms drive
# timeout ("drive heartbeat lost"); 1.2 s freezes trip the 0.5 s SDO timeout at boot. Twice the
# longest freeze, 2 s, for all three. A real loss still shows, 2 s later; the catalog's heartbeat
# cases use their own settings (faults.RT). The enable and stop timeouts count cycles, which a
# freeze does not run.
GUEST_LOCKSTEP = {
    "drive_consumer_time_ms": "2000",
    "drive_heartbeat_timeout_ms": "2000",
    "sdo_timeout_s": "2.0",
}


def in_guest() -> bool:
    """True inside the test guest (stewart_hil.vm sets STEWART_HIL_GUEST=1 there)."""
    return os.environ.get("STEWART_HIL_GUEST") == "1"


def lockstep_pace_args(clock: str) -> list[str]:
    """stewart-controller's arguments for the guest's lockstep pace (GUEST_LOCKSTEP_MIN_PERIOD_MS):
    none outside the guest or in realtime."""
    if clock == "lockstep" and in_guest():
        return ["--lockstep-min-period-ms", repr(GUEST_LOCKSTEP_MIN_PERIOD_MS)]
    return []


# The realtime settings of the test guest (rig-file keys; tests/python/test_hil_*.py, the fault
# catalog). 50 Hz in the guest: the controller's tick takes up to ~7 ms there and the plant's
# physics catch-up delays its TPDOs by up to ~8 ms (docs/controller.md); at 100 Hz cycles overran.
# The observer's poles follow the rate (omega T = 1), the plant steps 2 ms, and the drive's
# response allowance is 12 ms of the 20 ms period (the worst TPDO seen was 8.2 ms after SYNC).
# The TCG guest at times freezes both processes for 20-40 ms (a run's cycle 144: no TPDO within
# 12.7 ms, the next cycle 40 ms later, wake-up latency normal): two cycles in a row can miss, so
# the supervisor's tolerance here is 3 (docs/controller.md); the default config keeps 2.
GUEST_RT = {
    "rate_hz": "50.0",
    "observer_omega_rad_s": "50.0",
    # No disturbance observer in the guest's realtime runs: the fault catalog's bounds and its
    # measured reactions (docs/fault-catalog.md) were derived and measured without one.
    "disturbance_observer_omega_rad_s": "0.0",
    "substep_s": "2.0e-3",
    # The same 2 ms near contacts, stops and brakes: finer steps there would take the TCG
    # guest's plant more CPU than a 20 ms period has during every quick stop.
    "contact_substep_s": "2.0e-3",
    "drive_response_s": "0.012",
    "missing_tpdo_cycles": "3",
    # The drives' own watchdogs are not what the rig's realtime tests check (test_hil_plant and
    # the C++ tests do): off, and the master's heartbeat timed out after 2 s, over three times
    # the longest stall of the guest's plant measured (0.64 s, docs/timing.md). With them on, the
    # drives reacted to such a stall before the muted heartbeat did (1 of 7 repeated runs: EMCY
    # first).
    "sync_timeout_periods": "0",
    "rpdo_timeout_periods": "0",
    "drive_consumer_time_ms": "2000",
}
# A peer slower to answer: Python drives in the guest (tests/python/mini_drives.py) answer a SYNC
# 2.3-3.5 ms after it at the median but up to 16.9 ms (10 runs; p50 5.2-8.1 ms while they built
# each answer in the interpreter; docs/timing.md): at 50 Hz they get 16 ms to answer (the tick
# computes in ~1 ms, the RPDOs take 0.6 ms of bus) and a tolerance of 4 late cycles in a row.
# A lower rate is no way out: at 25 Hz (omega_r T = 1.4) the controller's prediction diverges
# even against fixed positions. If the peer is late more often than that, the supervisor's quick
# stop is the right answer: a test then checks that it was justified and does its other checks
# on the cycles before.
GUEST_RT_SLOW_PEER = {**GUEST_RT, "drive_response_s": "0.016", "missing_tpdo_cycles": "5"}
