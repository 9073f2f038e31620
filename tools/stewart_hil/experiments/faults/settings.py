"""The fault catalog's settings: the guest's realtime rig it runs on, the supervisor's and
the drives' tolerances from the rig file, and the helpers that write a case's rules."""

from __future__ import annotations

import numpy as np

from stewart_hil.paths import (
    rig_settings,
)
from stewart_hil.rig.guest import GUEST_RT_SLOW_PEER

IFACE, PLANT_IFACE = "vcan0", "vcan1"
LCM_URL = "udpm://239.255.76.67:7667?ttl=0"

# The guest's realtime settings for a peer slow to answer: every TPDO crosses the bridge twice
# (stewart_hil.rig.GUEST_RT_SLOW_PEER says why: 16 ms to answer, five late cycles tolerated). A
# case that needs one of the drives' watchdogs (off there) turns it on in its own `rig`.
RT = GUEST_RT_SLOW_PEER
_RIG = rig_settings()["resolved"]  # the keys RT does not change, as the loader reads them
T_S = 1.0 / float(RT["rate_hz"])  # the cycle [s]
N_MISSING = int(RT["missing_tpdo_cycles"])
AT_SYNC = 60  # bridge rules start at the bridge's 60th SYNC: 1.1 s after the law took over
# Case 21's bus: config/rig.toml's 1 Mbit/s (bus.nominal_bitrate_bps).
BABBLE_BUS_BPS = int(_RIG["bus"]["nominal_bitrate_bps"])
# The drives' watchdogs of the default rig, which GUEST_RT turns off or lengthens: no SYNC for 3
# periods (plant.sync_timeout_periods) and the master's heartbeat missing for 200 ms
# (controller.drive_consumer_time_ms, 0x1016:1). The cases that end in the drives' own stop run
# with them, as a real rig would: with the guest's 2 s consumer time and no SYNC watchdog the
# platform is thrown 0.2-0.5 m before the drives stop (case 7; a leg moves by up to 68 mm in
# case 6). A whole
# guest frozen longer than that before the injection trips them early, a run the catalog repeats
# (ATTEMPTS); the realtime soak runs 5 minutes with a 10-period SYNC watchdog without one.
SYNC_TIMEOUT = int(_RIG["plant"]["sync_timeout_periods"])
CONSUMER_MS = int(_RIG["controller"]["drive_consumer_time_ms"])
RPDO_TIMEOUT = int(_RIG["plant"]["rpdo_timeout_periods"])  # the drives' RPDO watchdog [SYNCs]
DRIVE_HB_TIMEOUT_S = _RIG["controller"]["drive_heartbeat_timeout_ms"] / 1000.0
STALE_CYCLES = _RIG["supervisor"]["stale_position_cycles"]
IMPLAUSIBLE_CYCLES = _RIG["supervisor"]["implausible_position_cycles"]
CONFLICT_CYCLES = _RIG["supervisor"]["conflicting_tpdo_cycles"]
FORCE_CYCLES = _RIG["supervisor"]["force_limit_cycles"]
BUS_DOWN_CYCLES = _RIG["supervisor"]["bus_down_cycles"]
TX_REFUSED_CYCLES = _RIG["supervisor"]["tx_refused_cycles"]
ENCODER_M = float(_RIG["drive"]["encoder_resolution_m"])  # 0x6064's count [m]
MAX_PREDICTION_ERROR_M = float(_RIG["supervisor"]["max_prediction_error_m"])
# Case 16, a slow drift of one encoder: node DRIFT_NODE's 0x6064 gains DRIFT_STEP_M per SYNC for
# DRIFT_SYNCS SYNCs from AT_SYNC, then keeps that offset. The step is 1/40 of the supervisor's
# one-cycle prediction check (max_prediction_error_m = 1 mm) and the count keeps moving, so no
# check of the master can see it. Its effect is measured on the means of DRIFT_WINDOW cycles
# before AT_SYNC and DRIFT_WINDOW cycles from DRIFT_SETTLE cycles after the ramp's end (the law
# settled on the new measurement: with the disturbance observer below, leg 2 is back within its
# rest motion about 15 cycles after the ramp: the case's plot shows it).
DRIFT_NODE, DRIFT_STEP_M, DRIFT_SYNCS = 2, 25e-6, 40
DRIFT_WINDOW, DRIFT_SETTLE = 25, 30
POSE_NAMES = ("x", "y", "z", "alpha", "beta", "gamma")
# With the disturbance observer: without integral action the law settles off its reference
# wherever its model is wrong, and a drifted length is a wrong geometry (1.6 mm of leg 2 and 0.5
# mm of the estimated z off for a 1 mm drift without the observer), so where the
# platform ends would depend on the law's stiffness. The observer takes the steady error out,
# so the measured lengths end at the reference and the true ones at the reference minus the
# drift. Its pole a fifth of the guest's velocity observer, as the rig file's 40 of 200 rad/s.
DRIFT_RIG = {"disturbance_observer_omega_rad_s": repr(float(RT["observer_omega_rad_s"]) / 5.0)}
# The default rig's rate and what goes with it (config/rig.toml), for a case whose fault needs
# 500 Hz: at 50 Hz a payload's sag moves a leg by more than max_prediction_error_m in one
# period, and the supervisor sees an implausible position before any force limit.
RIG_500HZ = {
    k: repr(v)
    for k, v in {
        "rate_hz": _RIG["control"]["rate_hz"],
        "observer_omega_rad_s": _RIG["control"]["observer_omega_rad_s"],
        "disturbance_observer_omega_rad_s": 0.0,  # as GUEST_RT (rig.py)
        "substep_s": _RIG["plant"]["substep_s"],
        "contact_substep_s": _RIG["plant"]["contact_substep_s"],
        "drive_response_s": _RIG["controller"]["drive_response_s"],
        "missing_tpdo_cycles": _RIG["supervisor"]["missing_tpdo_cycles"],
    }.items()
}
# Drives rated ten times stronger (0x6072 = 30000 per-mille: 15 kN): on the default rig the
# force limit is what a fast or near-singular setpoint meets first (the statics grow without
# bound near a singularity), so the speed and cond(H) checks are shown with this one.
STRONG_DRIVES = {"max_force_per_mille": "30000"}
# SocketCAN error frame classes and controller-status bits (linux/can/error.h)
CAN_ERR_CRTL, CAN_ERR_BUSOFF, CAN_ERR_RESTARTED = 0x4, 0x40, 0x100
CAN_ERR_CRTL_TX_PASSIVE = 0x20
HOME = "0,0,0.395,0,0,0"  # config/paper.toml's home pose [m, rad]


def _fast_csv(accel_m_s2: float = 4.0, speed_m_s: float = 0.8) -> str:
    """A pass along x through home: up to `speed_m_s` at `accel_m_s2` and down again, sampled
    every 10 ms (a leg then moves at just over 0.5 m/s)."""
    ta = speed_m_s / accel_m_s2
    t = np.arange(0.0, 2 * ta + 1e-9, 0.01)
    s = np.where(
        t < ta, 0.5 * accel_m_s2 * t**2, speed_m_s * ta - 0.5 * accel_m_s2 * (2 * ta - t) ** 2
    )
    x0 = -s[-1] / 2
    rows = [f"0,{HOME}", f"0.5,{x0:.6f},0,0.395,0,0,0"]
    rows += [f"{1 + ti:.4f},{x0 + si:.6f},0,0.395,0,0,0" for ti, si in zip(t, s, strict=True)]
    return "\n".join(rows) + "\n"


# From a dead master to every drive disabled on its brake [s]: the consumer time, the ramp
# from the drift's speed (at most 0.1 s: 2 m/s at quick_stop_deceleration_m_per_s2 = 20), a
# period, the brake's closing time, the drive's 0.5 s wait for standstill before it closes the
# brake anyway (drive::DriveSettings::standstill_timeout_ns), and 1 s for the guest's stalls
# (0.64 s the longest measured, docs/timing.md). Waiting 2.5 s, 3 brakes of 6 had closed once.
DRIVES_STOP_S = (
    CONSUMER_MS / 1000.0
    + 2.0 / _RIG["drive"]["quick_stop_deceleration_m_per_s2"]
    + T_S
    + _RIG["plant"]["brake_close_delay_s"]
    + 0.5
    + 1.0
)
# The longest tolerance of any fault kind [cycles]: every kind reacts to faulty cycles in a row,
# so a fault within its tolerance cannot cause a reaction later than this after its last frame.
_TOLERANCES = [
    v for k, v in _RIG["supervisor"].items() if k.endswith("_cycles") and k != "record_cycles"
]
LONGEST_TOLERANCE = max(*_TOLERANCES, N_MISSING)

# plant_truth_t.drive_state (stewart::can::cia402::State: below 4 the power stage is off) and
# brake_state
OPERATION_ENABLED = 4
BRAKE_HOLDING = 1
APPLIED = -1  # Expect.counters: as many as the bridge's rules were applied


def _rule(name: str, direction: str, action: str, **keys: object) -> str:
    lines = ["[[rule]]", f'name = "{name}"', f'direction = "{direction}"', f'action = "{action}"']
    for k, v in keys.items():
        if isinstance(v, bool):
            lines.append(f"{k} = {'true' if v else 'false'}")
        elif isinstance(v, str):
            lines.append(f'{k} = "{v}"')
        elif isinstance(v, list):
            lines.append(f"{k} = [{', '.join(hex(x) if k != 'bytes' else str(x) for x in v)}]")
        elif isinstance(v, int) and k in ("cob_id", "id"):
            lines.append(f"{k} = {hex(v)}")
        else:
            lines.append(f"{k} = {v}")
    return "\n".join(lines) + "\n"
