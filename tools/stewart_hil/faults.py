"""`stewart-hil faults`: the fault catalog, each case injected into a realtime rig run, measured
and written as one table (docs/fault-catalog.md) with one plot per case.

Each case runs the rig as the guest's realtime tests do (50 Hz, controller on vcan0, plant on
vcan1, stewart-faultbridge between them, lcm-logger recording the telemetry, the plant's truth
and every injection) and injects its fault on the wire (a bridge rule) or in a process (a
signal). From the controller's CSV, the processes' JSON summaries and the log it measures the
cycle of the first affected frame, the cycle the supervisor latched its reaction, the reaction,
the cycles until every drive was held or disabled, how far the platform moved from where the
reaction began (plant truth), whether a fault reset brought the rig back, and what was lost.
Each case states its expectation, derived from the configuration (`Case.expect`); the table
shows the measurement next to it and the HIL test (tests/python/test_hil_catalog.py) asserts it.
"""

from __future__ import annotations

import csv
import json
import math
import os
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from functools import cache
from pathlib import Path

import numpy as np

from .model import fk, open_loop_rate, simulate, statics
from .paths import (
    RESULTS_DIR,
    ROOT,
    binary,
    import_lcm_types,
    require,
    rig_settings,
    use_mpl_config_dir,
    write_rig_variant,
)
from .report import FAULTS
from .rig import (
    GUEST_RT_SLOW_PEER,
    _settle,
    _stop,
    _wait_for,
    lockstep_pace_args,
    start_faultbridge,
    start_logger,
)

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


@dataclass
class Expect:
    """What the case must show. `cause`: the supervisor's latched fault ("" = no reaction,
    "any" = a reaction, whichever fault the first cycle shows);
    `latency`: (lo, hi) cycles from the first affected cycle to the latch, inclusive."""

    cause: str = ""
    latency: tuple[int, int] | None = None
    why: str = ""  # the derivation of the bound, for the table and the test
    # controller summary key >= value; APPLIED: >= the bridge's rule applications
    counters: dict[str, int] = field(default_factory=dict)
    recover: bool = False  # a fault reset after the injection ended brings the rig back
    # The drives react on their own (their consumer of the master's heartbeat, 0x6007): each
    # times out (once per loss of the master), quick stops, closes its brake and disables.
    drives_react: bool = False
    # each of the six drives' counters in the plant summary >= value (e.g. sync_timeouts)
    drive_counters: dict[str, int] = field(default_factory=dict)
    # the platform origin's largest distance from its pose at the latching SYNC [um], and its
    # derivation (stop_bound_um), or without a bound the reason (UNBOUNDED)
    excursion_um: float | None = None
    excursion_why: str = ""
    # A stop the drives take on their own: the longest time [s] they hold their last forces
    # after the excursion's start (open_loop_bound_um gives the run's X from it), and whether
    # the excursion counts that time (False: the plant's figure, from each leg's own stop).
    open_loop_s: float | None = None
    open_loop_counted: bool = True
    # The node whose power stage goes off (STO, a reset): its free leg's speed when its brake
    # closes must be what the model gives for the brake's closing time (free_leg_band).
    free_leg: int | None = None
    # A drift the master cannot see (case 16): (node, its total drift [m]). The law follows the
    # drifting measurement, so that leg's true length moves by minus the drift, the lengths the
    # controller measures do not, and the platform goes where the model's forward kinematics
    # puts the drifted lengths (drift_effect measures all three).
    drift: tuple[int, float] | None = None


@dataclass
class Refusal:
    """A bad setpoint file the controller must refuse before it starts: exit code 2 and every
    string of `expect` (the file's line and the reason) in its message."""

    what: str
    csv: str
    expect: list[str]
    rig: dict[str, str] = field(default_factory=dict)


@dataclass
class Case:
    number: str
    name: str
    injection: str
    expect: Expect
    rules: str = ""
    trajectory: str = "hold"
    duration_s: float = 3.0
    rig: dict[str, str] = field(default_factory=dict)
    scenario: str = ""
    signal: tuple[str, int, float, float] | None = None  # (process, signal, at_s, resume_after_s)
    # A command on the guest's bus at at_s and its undo after_s later (at_s, cmd, after_s, undo):
    # the interface down and up, a TX queue discipline that fills
    action: tuple[float, list[str], float, list[str]] | None = None
    refusals: list[Refusal] = field(default_factory=list)  # refused before start: no rig run
    settle_s: float = 0.0  # the plant runs on this long after the controller ended
    # lockstep where timing is not what the case tests: the controller waits for each cycle's
    # TPDOs (a missing one for 1 s) and the plant integrates one period per SYNC, so the guest's
    # stalls change no number (in realtime they made healthy runs react: Result.invalid)
    clock: str = "lockstep"


def _cases() -> list[Case]:
    tpdo = 0x180
    n2 = f"{N_MISSING - 1}"
    return [
        Case(
            "1",
            "one TPDO1 lost (within tolerance)",
            "drop node 4's TPDO1 at SYNC 60 only",
            Expect(why=f"1 missing cycle < missing_tpdo_cycles = {N_MISSING}"),
            _rule(
                "one TPDO1 of node 4",
                "to_controller",
                "drop",
                cob_id=tpdo + 4,
                from_sync=AT_SYNC,
                until_sync=AT_SYNC + 1,
            ),
        ),
        Case(
            "2",
            "TPDO1 of one drive lost for good",
            f"drop node 2's TPDO1 from SYNC 60 on ({N_MISSING} cycles: the reaction's; in "
            "lockstep each missing TPDO costs its 2 s wait)",
            Expect(
                "missing TPDO",
                (N_MISSING - 1, N_MISSING - 1),
                f"missing from the first cycle, reaction after {N_MISSING} in a row: +{n2}",
            ),
            _rule(
                "node 2 TPDO1 lost",
                "to_controller",
                "drop",
                cob_id=tpdo + 2,
                from_sync=AT_SYNC,
                until_sync=AT_SYNC + N_MISSING,
            ),
        ),
        Case(
            "3",
            "all TPDOs lost (plant frozen)",
            "SIGSTOP the plant 1.2 s into the run, SIGCONT 0.2 s later",
            Expect(
                "missing TPDO",
                (N_MISSING - 2, N_MISSING - 1),
                f"all six missing from the first SYNC after the stop: +{n2}; one less where the "
                "signal fell between a SYNC and its TPDOs (that cycle misses them too: +3 seen). "
                "Drives and physics freeze "
                "together: on SIGCONT the plant integrates the 0.2 s with the last forces "
                "(a hung drive does the same), then takes the quick stop",
            ),
            signal=("plant", signal.SIGSTOP, 1.2, 0.2),
            clock="realtime",  # the plant stopped: wall time
        ),
        Case(
            "4",
            "plant killed",
            "SIGKILL the plant 1.2 s into the run",
            Expect(
                "missing TPDO", (N_MISSING - 2, N_MISSING - 1), f"as case 3: +{n2}, or one less"
            ),
            signal=("plant", signal.SIGKILL, 1.2, 0.0),
            clock="realtime",  # the plant gone
        ),
        Case(
            "5",
            "drive heartbeat lost",
            "drop node 5's heartbeat from SYNC 60 on",
            Expect(
                "drive heartbeat lost",
                (0, math.ceil(DRIVE_HB_TIMEOUT_S / T_S) + 1),
                f"lost {DRIVE_HB_TIMEOUT_S * 1e3:.0f} ms (drive_heartbeat_timeout_ms) after the "
                "last heartbeat that passed, which came at most one period before the first "
                "dropped one: at most +13, +1 for the cycle that sees it; at least 0, because "
                "the guest's heartbeats run late, so the first dropped one can come well after "
                "its due time (+6 seen once)",
            ),
            _rule(
                "node 5 heartbeat lost", "to_controller", "drop", cob_id=0x705, from_sync=AT_SYNC
            ),
            clock="realtime",  # heartbeats run on wall time
        ),
        Case(
            "6",
            "controller killed",
            "SIGKILL the controller 1.2 s into the run; the drives' consumer time "
            f"{CONSUMER_MS} ms",
            Expect(
                why="each drive's consumer of the master's heartbeat (0x1016:1 = "
                f"{CONSUMER_MS} ms, the default rig's) times out once; 0x6007 = 3: quick stop, "
                "brake, disable",
                drives_react=True,
            ),
            signal=("controller", signal.SIGKILL, 1.2, 0.0),
            settle_s=DRIVES_STOP_S,
            # The consumer alone (no SYNC watchdog): this case is the 0x6007 path.
            rig={"drive_consumer_time_ms": str(CONSUMER_MS)},
            clock="realtime",  # the drives' consumer runs on wall time
        ),
        Case(
            "7",
            "controller frozen",
            f"SIGSTOP the controller 1.2 s into the run, SIGCONT 2.5 s later; the drives' SYNC "
            f"watchdog on ({SYNC_TIMEOUT} periods), consumer time {CONSUMER_MS} ms",
            Expect(
                "any",
                None,
                f"each drive's SYNC watchdog ({SYNC_TIMEOUT} periods) quick stops it with "
                f"EMCY 0x8100, its consumer of the master's heartbeat ({CONSUMER_MS} ms) times "
                "out after; the resumed controller reacts (not re-enabling), to the EMCYs or to "
                "what the platform did meanwhile (all react at once)",
                drives_react=True,
                drive_counters={"sync_timeouts": 1},
            ),
            duration_s=5.0,
            signal=("controller", signal.SIGSTOP, 1.2, 2.5),
            rig={
                "sync_timeout_periods": str(SYNC_TIMEOUT),
                "drive_consumer_time_ms": str(CONSUMER_MS),
            },
            clock="realtime",  # the drives' watchdogs run on wall time
        ),
        Case(
            "8",
            "RPDO of one drive lost",
            "drop node 3's RPDO1 from SYNC 60 on; the drive's RPDO timeout on (3 SYNCs)",
            Expect(
                "EMCY",
                (3, 3),
                "the drive quick stops and sends EMCY 0x8250 at the 3rd SYNC without "
                "RPDO (rpdo_timeout_periods = 3); the controller reacts to the EMCY in that "
                "cycle (emcy_cycles = 1): +3",
            ),
            _rule("node 3 RPDO1 lost", "to_plant", "drop", cob_id=0x203, from_sync=AT_SYNC),
            rig={"rpdo_timeout_periods": "3"},
        ),
        Case(
            "9",
            "stale TPDO (held twice)",
            "node 3's TPDO1 replaced by its previous one at SYNCs 60 and 61, circle",
            Expect(
                why=f"2 frozen cycles < stale_position_cycles = {STALE_CYCLES}; the replayed "
                "value is one period behind, at most 0.6 mm on the circle (legs at up to "
                "30 mm/s), < max_prediction_error_m; the "
                "true one after it can be just over 1 mm from a prediction made from the stale "
                "ones (1.04 mm seen): one implausible cycle, in which the command in flight goes "
                "on and the observer takes the length clamped to 1 mm; the next prediction is "
                "close again"
            ),
            _rule(
                "node 3 TPDO1 held",
                "to_controller",
                "hold",
                cob_id=tpdo + 3,
                from_sync=AT_SYNC,
                until_sync=AT_SYNC + 2,
            ),
            trajectory="circle",
        ),
        Case(
            "10",
            "duplicated frames",
            "every TPDO1 forwarded twice for 10 cycles from SYNC 60",
            Expect(
                why="a duplicate carries the same data: each one the bridge made is counted (one "
                "that crosses the next SYNC too), not a fault",
                counters={"duplicate_tpdos": APPLIED},
            ),
            _rule(
                "TPDO1 twice",
                "to_controller",
                "duplicate",
                cob_ids=[tpdo + 1, tpdo + 6],
                from_sync=AT_SYNC,
                until_sync=AT_SYNC + 10,
            ),
        ),
        Case(
            "11",
            "one TPDO late beyond the deadline",
            "node 4's TPDO1 of SYNC 60 delayed 17 ms (deadline 16.75 ms, period 20 ms)",
            Expect(
                why=f"missing in cycle 60 (1 < {N_MISSING}); arriving after SYNC 61 it makes up "
                "for that miss (no surplus of TPDO1s over SYNCs)"
            ),
            _rule(
                "node 4 TPDO1 late",
                "to_controller",
                "delay",
                cob_id=tpdo + 4,
                from_sync=AT_SYNC,
                until_sync=AT_SYNC + 1,
                delay_us=17000,
            ),
            clock="realtime",  # the TPDO deadline exists only in realtime
        ),
        Case(
            "12",
            "wrong DLC on a TPDO",
            f"node 5's TPDO1 truncated to 3 bytes from SYNC 60 on ({N_MISSING} cycles)",
            Expect(
                "missing TPDO",
                (N_MISSING - 1, N_MISSING - 1),
                f"a 3-byte TPDO1 is refused (counted malformed), so missing: +{n2}",
                counters={"malformed_frames": N_MISSING},
            ),
            _rule(
                "node 5 TPDO1 3 bytes",
                "to_controller",
                "truncate",
                cob_id=tpdo + 5,
                from_sync=AT_SYNC,
                until_sync=AT_SYNC + N_MISSING,
                dlc=3,
            ),
        ),
        Case(
            "13",
            "RTR / extended-ID / FD frames with the rig's IDs",
            "node 1's TPDO1 as a remote frame at SYNC 60, as a 29-bit frame at SYNC 70, as "
            "an FD frame at SYNC 80",
            Expect(
                why=f"each is one missing TPDO1 (1 < {N_MISSING}); RTR and 29-bit are counted "
                "malformed; an FD frame cannot be sent on the classic vcan0 (the bridge's "
                "send fails)",
                counters={"malformed_frames": 2},
            ),
            _rule(
                "RTR",
                "to_controller",
                "flags",
                cob_id=tpdo + 1,
                from_sync=AT_SYNC,
                until_sync=AT_SYNC + 1,
                flags="rtr",
            )
            + _rule(
                "29-bit",
                "to_controller",
                "flags",
                cob_id=tpdo + 1,
                from_sync=AT_SYNC + 10,
                until_sync=AT_SYNC + 11,
                flags="extended",
            )
            + _rule(
                "FD",
                "to_controller",
                "flags",
                cob_id=tpdo + 1,
                from_sync=AT_SYNC + 20,
                until_sync=AT_SYNC + 21,
                flags="fd",
            ),
        ),
        Case(
            "14",
            "position jump (corrupted 0x6064)",
            "node 6's position xor 0x10000 counts (6.6 mm) at SYNCs 60 and 61",
            Expect(
                "implausible position",
                (IMPLAUSIBLE_CYCLES - 1, IMPLAUSIBLE_CYCLES + 1),
                "6.6 mm from the prediction > 1 mm, two cycles in a row "
                f"(implausible_position_cycles = {IMPLAUSIBLE_CYCLES}): +1; up to +3 where a "
                "skipped period (an overrun of the guest) in between leaves no one-period "
                "prediction to judge against (seen once: then the law took the jump and the "
                "next true value was implausible)",
            ),
            _rule(
                "node 6 position jump",
                "to_controller",
                "corrupt",
                cob_id=tpdo + 6,
                from_sync=AT_SYNC,
                until_sync=AT_SYNC + 2,
                bytes=[4],
                xor=[0x01],
            ),
        ),
        Case(
            "15",
            "frozen encoder while moving",
            "node 3's TPDO1 held from SYNC 60 on, circle",
            Expect(
                "stale position|implausible position",
                (1, STALE_CYCLES - 1),
                f"frozen while the prediction moves, {STALE_CYCLES} cycles in a row: "
                f"+{STALE_CYCLES - 1}; earlier where the frozen value falls behind the "
                "prediction by more than 1 mm twice in a row first (implausible position)",
            ),
            _rule(
                "node 3 encoder frozen", "to_controller", "hold", cob_id=tpdo + 3, from_sync=AT_SYNC
            ),
            trajectory="circle",
        ),
        Case(
            "16",
            "slow encoder drift on one leg",
            f"node {DRIFT_NODE}'s position drifts by {DRIFT_STEP_M * 1e6:.0f} um "
            f"({DRIFT_STEP_M / ENCODER_M:.0f} counts) per SYNC from SYNC {AT_SYNC} for "
            f"{DRIFT_SYNCS} SYNCs, then stays {DRIFT_STEP_M * DRIFT_SYNCS * 1e3:.1f} mm off; "
            "at rest",
            Expect(
                why="not detectable, and not to be faked: six legs measure the six degrees of "
                f"freedom with no redundancy; {DRIFT_STEP_M * 1e6:.0f} um per cycle is under the "
                f"one-cycle prediction check ({MAX_PREDICTION_ERROR_M * 1e3:.0f} mm) and the count "
                "is not frozen. The law follows the measurement: the leg's true length moves by "
                "minus the drift, the measured lengths stay",
                drift=(DRIFT_NODE, DRIFT_STEP_M * DRIFT_SYNCS),
            ),
            _rule(
                f"node {DRIFT_NODE} encoder drift",
                "to_controller",
                "drift",
                cob_id=tpdo + DRIFT_NODE,
                from_sync=AT_SYNC,
                byte=2,
                counts_per_sync=round(DRIFT_STEP_M / ENCODER_M),
                ramp_syncs=DRIFT_SYNCS,
            ),
            duration_s=3.5,
            rig=DRIFT_RIG,
        ),
        Case(
            "17",
            "drive fault with EMCY",
            "drive 2 faults 1.2 s after release (scenario drive_fault, EMCY 0x2310)",
            Expect("EMCY", (0, 0), "EMCY in the cycle the fault is first seen (emcy_cycles = 1)"),
            scenario='[[event]]\nat_s = 1.2\nkind = "drive_fault"\nnode = 2\ncode = 0x2310\n',
        ),
        Case(
            "18",
            "STO / power stage lost",
            "safe torque off on drive 4 1.2 s after release (scenario sto): switch on disabled, "
            "no fault, no EMCY",
            Expect(
                "drive left operation enabled",
                (0, 0),
                "the statusword comes with the TPDO1 of every SYNC: in the cycle it first shows "
                "the drive out of operation enabled (drive_disabled_cycles = 1)",
                free_leg=4,
            ),
            scenario='[[event]]\nat_s = 1.2\nkind = "sto"\nnode = 4\n',
        ),
        Case(
            "19",
            "force saturation (a payload the drives cannot hold)",
            "100 kg put on the platform 1.2 s after release (scenario payload), at 500 Hz",
            Expect(
                "force limit",
                (FORCE_CYCLES - 1, FORCE_CYCLES - 1),
                f"the command at its limit in {FORCE_CYCLES} cycles in a row "
                f"(force_limit_cycles): +{FORCE_CYCLES - 1}. At 500 Hz (at 50 Hz the sag of one "
                "period is an implausible position first); the brakes' holding force is below "
                "that load, so they slip (counted)",
            ),
            scenario='[[event]]\nat_s = 1.2\nkind = "payload"\nmass_kg = 100.0\n',
            rig=RIG_500HZ,
        ),
        Case(
            "20",
            "error frames: error passive, bus-off, restart",
            "error frames to the controller: error passive at SYNC 60, bus-off at SYNC 62, "
            "restarted at SYNC 80",
            Expect(
                "CAN bus down",
                (2, 3),
                "error passive is counted, no fault; bus-off two SYNCs later is a bus-down "
                f"fault in the cycle it arrives or the next (bus_down_cycles = {BUS_DOWN_CYCLES}): "
                "+2..+3; "
                "after the restart the fault reset brings the rig back",
                counters={"error_passives": 1, "bus_offs": 1, "bus_restarts": 1},
                recover=True,
            ),
            "".join(
                _rule(
                    name,
                    "to_controller",
                    "inject",
                    error=True,
                    id=cls,
                    data=data,
                    rate_hz=1,
                    from_sync=at,
                    until_sync=at + 1,
                )
                for name, cls, data, at in (
                    ("error passive", CAN_ERR_CRTL, [0, CAN_ERR_CRTL_TX_PASSIVE], AT_SYNC),
                    ("bus-off", CAN_ERR_BUSOFF, [], AT_SYNC + 2),
                    ("restarted", CAN_ERR_RESTARTED, [], AT_SYNC + 20),
                )
            ),
        ),
        Case(
            "21",
            "babbling idiot on 0x001 at full rate",
            f"a third node's 0x001 at every arbitration from SYNC {AT_SYNC} to {AT_SYNC + 10} "
            f"on the bus the bridge models ({BABBLE_BUS_BPS // 1000} kbit/s, arbitration by "
            "identifier, worst-case bit times); the drives' SYNC watchdog on "
            f"({SYNC_TIMEOUT} periods)",
            Expect(
                "missing TPDO",
                (N_MISSING - 2, N_MISSING),
                "0x001 wins every arbitration but NMT's (0x000), so from the SYNC that opens the "
                "window no SYNC, RPDO or TPDO gets onto the bus: the six TPDOs of that SYNC are "
                f"the first missing (+{N_MISSING - 1} for missing_tpdo_cycles = {N_MISSING}), or "
                "those of the one before where they were still waiting (+1); -1 where TPDOs the "
                "guest itself made late in the cycle before the window begin the run of missing "
                "cycles (e.g. nodes 4-6 17.2 ms after SYNC, past the 16 ms deadline, at the "
                "window's SYNC - 1: latched 1 cycle early). The reaction's "
                "quick stop cannot get through either: each drive's SYNC watchdog "
                f"(sync_timeout_periods = {SYNC_TIMEOUT}) quick stops it on its own; "
                "after the window the waiting frames go out in identifier order",
                drive_counters={"sync_timeouts": 1},
            ),
            f"bus_bitrate_bps = {BABBLE_BUS_BPS}\n"
            + _rule(
                "babbling idiot",
                "to_controller",
                "inject",
                id=0x001,
                data=[0],
                full_rate=True,
                from_sync=AT_SYNC,
                until_sync=AT_SYNC + 10,
            ),
            rig={"sync_timeout_periods": str(SYNC_TIMEOUT)},
            clock="realtime",  # bus time is wall-clock time
        ),
        Case(
            "22",
            "foreign NMT reset of a drive",
            "NMT reset node (0x81) to node 3 from a third node at SYNC 60",
            Expect(
                "drive left operational",
                (0, 1),
                "its boot-up (or its next heartbeat) is seen in that cycle or the next: "
                "drive_nmt_cycles = 1",
            ),
            _rule(
                "NMT reset node 3",
                "to_plant",
                "inject",
                id=0x000,
                data=[0x81, 0x03],
                rate_hz=1,
                from_sync=AT_SYNC,
                until_sync=AT_SYNC + 1,
            ),
            # a reset drive sends no TPDOs: lockstep would wait 2 s in each remaining cycle
            clock="realtime",
        ),
        Case(
            "23",
            "link down and back up",
            f"ip link set vcan0 down 1.2 s into the run, up 0.2 s later; the drives' SYNC watchdog "
            f"on ({SYNC_TIMEOUT} periods)",
            Expect(
                "CAN bus down",
                (0, 1),
                "the TPDO wait or the next SYNC's send meets ENETDOWN: the cycle in progress or "
                f"the next (bus_down_cycles = {BUS_DOWN_CYCLES}); the reaction's quick stop "
                "cannot reach the drives while the link is down: each drive's SYNC watchdog "
                f"({SYNC_TIMEOUT} periods; the link is down for {0.2 / T_S:.0f}) quick stops it "
                "first",
                counters={"net_down_cycles": 1},
                drive_counters={"sync_timeouts": 1},
            ),
            action=(
                1.2,
                ["ip", "link", "set", IFACE, "down"],
                0.2,
                ["ip", "link", "set", IFACE, "up"],
            ),
            # The default rig's SYNC watchdog: without it the drives hold their last forces for
            # the 0.2 s, an open loop (72-545 um measured).
            rig={"sync_timeout_periods": str(SYNC_TIMEOUT)},
            clock="realtime",  # the link is down for a wall-clock time
        ),
        Case(
            "24",
            "TX queue full (ENOBUFS) on the controller's socket",
            "a tbf queue on vcan0 (8 kbit/s, 64 byte burst) from 1.2 s for 0.2 s: sends beyond "
            "it are refused",
            Expect(
                "frames not sent|EMCY",
                (1, max(TX_REFUSED_CYCLES + 2, 2 + RPDO_TIMEOUT + 1)),
                "the burst and the queue hold 8 frames (64 + 10 bytes: 4 + 4 frames of 16 "
                "bytes), a cycle needs 13 (the controller's SYNC and 6 RPDOs, the bridge's 6 "
                "TPDO1s): the first refusal comes in the next cycle or the one after (+1..+2), "
                "is seen there (a SYNC) or in the cycle after (an RPDO, +1), and the reaction "
                f"follows tx_refused_cycles = {TX_REFUSED_CYCLES} in a row (+1): +1..+4; or a "
                "drive whose RPDOs were refused quick stops first on its own watchdog "
                f"(rpdo_timeout_periods = {RPDO_TIMEOUT} SYNCs after the first refusal, "
                "+1..+2) and its EMCY is seen in the cycle after (+1): up to "
                f"+{2 + RPDO_TIMEOUT + 1}",
                counters={"tx_refused": 1},
            ),
            action=(
                1.2,
                [
                    "tc",
                    "qdisc",
                    "add",
                    "dev",
                    IFACE,
                    "root",
                    "tbf",
                    "rate",
                    "8kbit",
                    "burst",
                    "64",
                    "latency",
                    "10ms",
                ],
                0.2,
                ["tc", "qdisc", "del", "dev", IFACE, "root"],
            ),
            # The drives' own watchdogs of the default rig (config/rig.toml: no SYNC, or no RPDO
            # while enabled, for 3 periods: quick stop + EMCY), which GUEST_RT turns off: with
            # the controller's sends refused its quick stop reaches some drives and not others,
            # and without them a drive that gets none holds its last force for the rest of the
            # window (measured without them: 0.25 to 71 mm of excursion, 1 to 27 cycles to safe;
            # with them: 136 to 177 um, 1 cycle).
            rig={
                "sync_timeout_periods": str(SYNC_TIMEOUT),
                "rpdo_timeout_periods": str(RPDO_TIMEOUT),
            },
            clock="realtime",  # a rate limit is wall-clock time
        ),
        Case(
            "25",
            "controller overrun",
            "SIGSTOP the controller for 0.1 s (5 periods) 1.2 s into the run",
            Expect(
                why="the clock skips the missed periods (counted overruns), the prediction "
                "is not judged across the gap; the drives' watchdogs (2 s) do not expire",
                counters={"overruns": 3},
            ),
            signal=("controller", signal.SIGSTOP, 1.2, 0.1),
            clock="realtime",  # an overrun exists only on the realtime clock
        ),
        Case(
            "26",
            "bad setpoints",
            "trajectory files with a NaN, out of the workspace, over the speed limit, over the "
            "force limit, near a singularity",
            Expect(
                why="each refused by the controller's start-up check (before it opens the bus) "
                "with exit code 2, the file's line(s) and the reason"
            ),
            refusals=[
                Refusal(
                    "NaN",
                    f"0,{HOME}\n1,nan,0,0.395,0,0,0\n",
                    ["traj.csv:2:", "not a finite number"],
                ),
                Refusal(
                    "out of the workspace",
                    f"t,x,y,z,alpha,beta,gamma\n0,{HOME}\n1,{HOME}\n2,0,0,0.60,0,0,0\n",
                    ["(lines 3-4)", "outside its stroke"],
                ),
                Refusal(
                    "over the speed limit",
                    _fast_csv(),
                    ["(line", "above the actuator's 0.5 m/s"],
                    STRONG_DRIVES,
                ),
                Refusal(
                    "over the force limit",
                    f"0,{HOME}\n1,{HOME}\n1.1,0.08,0,0.395,0,0,0\n",
                    ["(line 2)", "above the maximum force 1500 N"],
                ),
                Refusal(
                    "near a singularity",
                    f"0,{HOME}\n1,{HOME}\n6,0,0,0.45,0.4,-0.4,0\n",
                    ["(lines 2-3)", "near a singularity"],
                    STRONG_DRIVES,
                ),
            ],
        ),
        Case(
            "27",
            "second SYNC producer",
            "a SYNC from a third node every 20 ms from SYNC 60 to 65, on both sides",
            Expect(
                "foreign SYNC|EMCY",
                (0, 1),
                "the master sees every SYNC it did not send: in that cycle or the next "
                "(foreign_sync_cycles = 1); the drives see them too and may send an EMCY in the "
                "same cycle (30 in one run), and the supervisor names the lower fault bit, EMCY",
                recover=True,
            ),
            _rule(
                "SYNC to controller",
                "to_controller",
                "inject",
                id=0x080,
                data=[],
                rate_hz=50,
                from_sync=AT_SYNC,
                until_sync=AT_SYNC + 5,
            )
            + _rule(
                "SYNC to plant",
                "to_plant",
                "inject",
                id=0x080,
                data=[],
                rate_hz=50,
                from_sync=AT_SYNC,
                until_sync=AT_SYNC + 5,
            ),
        ),
        Case(
            "28",
            "a second, different TPDO1 of one node within a cycle",
            "a TPDO1 of node 2 with another position (10.5 cm off) from a third node every 2 ms "
            "from SYNC 60 on",
            Expect(
                "conflicting TPDO|implausible position",
                (CONFLICT_CYCLES - 1, CONFLICT_CYCLES + N_MISSING),
                f"more TPDO1s than SYNCs in {CONFLICT_CYCLES} cycles in a row "
                f"(conflicting_tpdo_cycles = {CONFLICT_CYCLES}): +1; +1 where the first forged "
                "frame came after the deadline, and +1 for each miss of node 2 in the "
                f"{N_MISSING + 1} cycles before that a forged frame first makes up for (at most "
                f"{N_MISSING} misses there without a missing-TPDO reaction). Where a forged frame "
                "comes last in a cycle it is the cycle's measurement (the newest counts) and "
                "10.5 cm from the prediction: implausible position after two such cycles, "
                "within the same bound",
            ),
            _rule(
                "forged TPDO1 of node 2",
                "to_controller",
                "inject",
                id=tpdo + 2,
                data=[0x37, 0x06, 0x00, 0x00, 0x10, 0x00],
                rate_hz=500,
                from_sync=AT_SYNC,
            ),
        ),
    ]


# "The platform stays within X of where the safe reaction began", X from the ramp, the delay
# and the load (a target of 100 um for the default rig). From the pose sample before
# the latching SYNC to the SYNC at which the drives take the quick stop (the RPDOs act at the
# next SYNC) are two periods; a platform at speed v covers v 2T, and its legs then stop on their
# ramps, a distance v^2 / (2 * 0x6085) at most. Each drive holds its leg on its ramp's constraint
# until its brake reports closed, and the static loads at home (1172 N at most, `stewart-model
# statics --pose 0 0 0.395 0 0 0`) are below the brakes' holding force: closed on a standing leg,
# a brake holds it. What the law itself moves the platform at rest in those two periods is what
# the target bounds: TARGET_UM.
TARGET_UM = 100.0
QUICK_STOP_DECEL = float(_RIG["drive"]["quick_stop_deceleration_m_per_s2"])  # 0x6085 [m/s^2]
# The catalog's circle, passed to the controller (--circle-radius, --circle-period) [m, s], and
# the platform's speed on it [m/s]
CIRCLE_RADIUS_M, CIRCLE_PERIOD_S = 0.01, 2.0
CIRCLE_SPEED_M_S = 2.0 * math.pi * CIRCLE_RADIUS_M / CIRCLE_PERIOD_S


def stop_bound_um(speed_m_s: float) -> tuple[float, str]:
    """X for a stop from a platform at `speed_m_s`: the target, two periods at that speed, the
    ramps' length; and its derivation."""
    travel, ramp = speed_m_s * 2.0 * T_S * 1e6, speed_m_s**2 / (2.0 * QUICK_STOP_DECEL) * 1e6
    if speed_m_s == 0.0:
        return TARGET_UM, (
            f"at rest: the ramps have no length and the brakes close on standing legs, so the "
            f"{TARGET_UM:.0f} um target"
        )
    return TARGET_UM + travel + ramp, (
        f"{TARGET_UM:.0f} um + {speed_m_s * 1e3:.1f} mm/s for 2 periods ({travel:.0f} um) + "
        f"its ramp at {QUICK_STOP_DECEL:g} m/s^2 ({ramp:.0f} um)"
    )


# A stop the drives take on their own begins after they held their last forces for a while: no
# law, an open loop of the unstable platform. From rest at speed v0 with the acceleration a0 the
# last forces give, the fastest mode (rate r: `stewart-model linearize` at home with the static
# forces, model.open_loop_rate) moves it v0 sinh(r t)/r + a0 (cosh(r t) - 1)/r^2 in a time t and
# leaves it at v0 cosh(r t) + a0 sinh(r t)/r, whose ramp follows. v0 and a0 are the same run's:
# the largest speed and period-mean acceleration of the origin in the 0.5 s before the fault
# (the law at rest in the guest: up to 0.5 mm/s and 30 mm/s^2). The time t each
# case holds the last forces, from the pose the excursion starts at, is derived here:
OPEN_LOOP = {
    # The plant frozen: the excursion starts at its last answer before the freeze (SYNC f-1);
    # the controller latches at most `latency` cycles after f and its quick stop acts at the SYNC
    # after that, which the resumed plant integrates at its arrival.
    "3": (lambda c: ((c.expect.latency or (0, 0))[1] + 2) * T_S, True),
    # The plant's figure starts at each leg's own stop, so only the ramp from the drift's speed
    # counts: the consumer time after the last heartbeat, and a period for the guest's plant to
    # wake up to its deadline.
    "6": (lambda c: CONSUMER_MS / 1000.0 + T_S, False),
    # From the answer to the last SYNC before the freeze, the link's loss or the queue's
    # refusals: the SYNC (or RPDO) watchdog's periods, the SYNC the latch may come after the
    # last one that got through, and a period for the plant's wake-up.
    "7": (lambda c: (SYNC_TIMEOUT + 2) * T_S, True),
    "23": (lambda c: (SYNC_TIMEOUT + 2) * T_S, True),
    "24": (lambda c: (max(SYNC_TIMEOUT, RPDO_TIMEOUT) + 2) * T_S, True),
}


def open_loop_bound_um(
    open_s: float, counted: bool, speed0_m_s: float, accel0_m_s2: float, rate_1_s: float
) -> tuple[float, str]:
    """X for a stop the drives take after `open_s` on their last forces, from a platform at rest
    under the law (speed0, accel0: the same run's, before the fault); and its derivation."""
    rt = rate_1_s * open_s
    travel = speed0_m_s * math.sinh(rt) / rate_1_s + accel0_m_s2 * (math.cosh(rt) - 1) / rate_1_s**2
    v_end = speed0_m_s * math.cosh(rt) + accel0_m_s2 * math.sinh(rt) / rate_1_s
    ramp = v_end**2 / (2.0 * QUICK_STOP_DECEL)
    x = TARGET_UM + (travel if counted else 0.0) * 1e6 + ramp * 1e6
    part = f"{travel * 1e6:.0f} um of open loop + " if counted else "the drift not counted + "
    return x, (
        f"{TARGET_UM:.0f} um + {open_s * 1e3:.0f} ms on the last forces from "
        f"{speed0_m_s * 1e3:.2f} mm/s and {accel0_m_s2 * 1e3:.1f} mm/s^2 at {rate_1_s:.2f} 1/s: "
        f"{part}its ramp from {v_end * 1e3:.1f} mm/s ({ramp * 1e6:.1f} um)"
    )


# Cases whose stop is not bounded so, and why (the table says it; docs/fault-catalog.md measures).
UNBOUNDED = {
    "4": "no plant truth once the plant is killed",
    "18": "a leg without power: free for the brake's closing time under its load, with the "
    "other legs still under the law until they stop",
    "19": "a payload beyond the drives' force: the platform goes down to its rest pads",
    "22": "as case 18: the reset drive's power stage is off until its brake closes",
}


# A leg without power is free until its brake holds: the plant commands the brake closed when
# the power stage goes off and reports it closed at the first substep's end at or after the
# closing time, so the leg is free for brake_close_delay_s plus up to one substep
# (plant.contact_substep_s near brakes). The other legs keep the forces they had until their
# quick stop acts: each RPDO acts at the next SYNC, so the forces applied up to the SYNC after
# the fault's were computed before it, and the quick stop acts at the SYNC after the latch. So
# where that SYNC comes after the brake holds, the free leg's speed at the closing is the
# model's (`stewart-model simulate` from rest at home with the static forces, this leg's
# removed: nonlinear, with the joints' friction), between the closing time and one substep
# more. The law at rest is not exactly that: its pose and forces differ from home's by what
# moves the leg at rest, so the band widens by the leg's own speed at the fault plus its
# acceleration at rest over the closing time, from the same run (leg_rest_motion).
# Case 18 (lockstep): the STO comes at a SYNC, which shows it (latency 0), and the quick stop
# acts a period (the closing time) later, on the substeps' grid: the leg is free for exactly the
# closing time under the old forces. Not case 22: in realtime the reset lands anywhere in the
# period, and one within a substep before the SYNC that shows it has the other legs' ramps
# start before the brake holds (their constraint then carries the free leg: 3.6 m/s^2 instead
# of 42 for leg 3, docs/fault-catalog.md).
BRAKE_CLOSE_S = float(_RIG["plant"]["brake_close_delay_s"])
CLOSE_SUBSTEP_S = float(RT.get("contact_substep_s", _RIG["plant"]["contact_substep_s"]))


@cache
def free_leg_band(node: int) -> tuple[float, float]:
    """The speeds [m/s] of leg `node` after BRAKE_CLOSE_S and after one substep more without its
    force, from rest at home with the other legs' static forces (the model's simulation)."""
    home = [float(x) for x in HOME.split(",")]
    f = [float(x) for x in statics(home)["f"]]
    f[node - 1] = 0.0
    dt = 1e-4
    sim = simulate(home, [0.0] * 6, f, BRAKE_CLOSE_S + CLOSE_SUBSTEP_S, dt)
    t, v = sim["t"], np.abs(sim[f"Ldot{node}"])
    return float(np.interp(BRAKE_CLOSE_S, t, v)), float(np.interp(t[-1], t, v))


def _with_bounds(cases: list[Case]) -> list[Case]:
    """Gives each case that ends in a stop its excursion bound (or the reason it has none); an
    open-loop stop gets its time here and its X from the run (_measure)."""
    for c in cases:
        e = c.expect
        if c.number in UNBOUNDED:
            e.excursion_why = UNBOUNDED[c.number]
        elif c.number in OPEN_LOOP:
            seconds, e.open_loop_counted = OPEN_LOOP[c.number]
            e.open_loop_s = seconds(c)
        elif e.cause and not c.refusals:
            speed = CIRCLE_SPEED_M_S if c.trajectory == "circle" else 0.0
            e.excursion_um, e.excursion_why = stop_bound_um(speed)
    return cases


CASES = _with_bounds(_cases())


def case(number: str) -> Case:
    for c in CASES:
        if c.number == number:
            return c
    raise KeyError(f"no fault case {number!r} (cases: {', '.join(c.number for c in CASES)})")


@dataclass
class Result:
    case: Case
    first_cycle: int | None = None  # the cycle of the first affected frame
    latched_cycle: int | None = None
    cause: str = ""
    latency: int | None = None  # latched - first
    safe_cycles: float | None = None  # from the latch until every drive held or disabled
    truth_missing: int = 0  # cycles without a plant truth sample in the log (missing_truth)
    excursion_um: float | None = None  # platform origin from where the reaction began
    excursion_mrad: float | None = None
    # X [um] and its derivation: the case's (Expect.excursion_um), or an open loop's from this
    # run's motion before the fault (open_loop_bound_um)
    bound_um: float | None = None
    bound_why: str = ""
    # Expect.free_leg: its leg's speed when its brake closed (plant summary) and the band
    # (free_leg_band, widened by the run's own motion at rest) [m/s], with its derivation
    free_leg_speed: float | None = None
    free_leg_band: tuple[float, float] | None = None
    free_leg_why: str = ""
    brake_slips: int = 0
    # Expect.drift (drift_effect): the changes [m] of the drifting leg's true and measured
    # lengths and the largest of the other legs' true ones, each with its tolerance [m], the
    # origin's true shift and the model's [m], the pose component furthest off the model's
    # and its tolerance [m or rad]; None where the run has too few cycles before or after
    drift: dict[str, float] | None = None
    recovered: bool | None = None
    kernel_drops: int = 0
    applied: int = 0  # bridge rule applications
    controller: dict = field(default_factory=dict)
    plant: dict = field(default_factory=dict)
    bridge: dict = field(default_factory=dict)
    problems: list[str] = field(default_factory=list)  # expectation not met
    out: Path | None = None

    attempts: int = 1  # runs it took to get one that was healthy up to the injection
    action_slack: int = 0  # SYNCs sent while the case's command ran (it acts somewhere in it)
    refused: int = 0  # refusals met (of case.refusals)

    @property
    def ok(self) -> bool:
        return not self.problems

    last_cycle: int | None = None  # the cycle of the last affected frame

    @property
    def invalid(self) -> bool:
        """The rig reacted before the fault was injected (or before a rule's window, so that
        nothing was injected), or, where the fault is within a tolerance, more than
        LONGEST_TOLERANCE cycles after its last frame: the guest degraded the run (overruns, late
        TPDOs) and nothing about the case can be measured from it."""
        if self.latched_cycle is None:
            return False
        if self.first_cycle is None:
            # Nothing was injected although the case has rules: the rig had reacted before
            # their window (they act on SYNCs from AT_SYNC on, and a reacting rig's frames
            # stop matching some of them).
            return bool(self.case.rules) and self.applied == 0 and self.latched_cycle < AT_SYNC
        if self.latched_cycle < self.first_cycle:
            return True
        last = self.last_cycle if self.last_cycle is not None else self.first_cycle
        return not self.case.expect.cause and self.latched_cycle > last + LONGEST_TOLERANCE


def _reset_at(ctl: subprocess.Popen, csv_path: Path, rows: int) -> None:
    """SIGUSR1 to the controller once its CSV has `rows` cycles, and twice more 5 cycles apart."""
    for target in (rows, rows + 5, rows + 10):
        while ctl.poll() is None:
            if csv_path.exists() and csv_path.read_bytes().count(b"\n") > target:
                ctl.send_signal(signal.SIGUSR1)
                break
            time.sleep(0.02)


def _summary(path: Path) -> dict:
    """The JSON summary a process printed last on stdout ({} if none: it was killed)."""
    text = path.read_text().strip() if path.exists() else ""
    return json.loads(text.splitlines()[-1]) if text else {}


def _start(name: str, argv: list[str], out: Path) -> subprocess.Popen:
    """`argv` with stdout to out/NAME.json and stderr to out/NAME.log."""
    with (out / f"{name}.json").open("w") as js, (out / f"{name}.log").open("w") as err:
        return subprocess.Popen(argv, stdout=js, stderr=err)


# A run the guest degraded (a reaction outside the injection's reach, Result.invalid) is run
# again, up to this many runs in all. The catalog's first three full runs: 4 such runs in 60
# (before the injection: case 10, late TPDOs in cycles 45-47; case 12, 16 overruns and late TPDOs
# by cycle 43; case 22, FK failed at cycle 27; after it: case 25, a missing TPDO run 57 cycles
# after a 5-period stall), so three runs leave about (4/60)^3 = 3e-4 per case, 0.6 % per
# catalog.
ATTEMPTS = 3


def run_case_retrying(c: Case, out: Path, plot: bool = True) -> Result:
    """run_case, again (into out/attempt-N) while the rig reacted before the injection."""
    r = run_case(c, out, plot)
    for k in range(2, ATTEMPTS + 1):
        if not r.invalid:
            break
        print(f"case {c.number}: {'; '.join(r.problems)}: running it again ({k} of {ATTEMPTS})")
        r = run_case(c, out / f"attempt-{k}", plot)
        r.attempts = k
    return r


def run_case(c: Case, out: Path, plot: bool = True) -> Result:
    """Runs case `c` here (vcan0 and vcan1 must exist: the guest or hil-env.sh's namespace);
    `plot`: also write out/case-N.png (matplotlib takes seconds to load in the guest)."""
    out.mkdir(parents=True, exist_ok=True)
    if c.refusals:
        return _run_refusals(c, out)
    for iface in (IFACE, PLANT_IFACE):
        if not Path(f"/sys/class/net/{iface}").exists():
            raise RuntimeError(f"the fault catalog needs {iface} (tools/vm/hil-env.sh)")
    cfg = write_rig_variant(out, {**RT, **c.rig})
    rules = out / "rules.toml"
    rules.write_text("seed = 1\n" + c.rules)
    url = os.environ.get("LCM_DEFAULT_URL", LCM_URL)
    log = out / "case.lcmlog"
    procs: list[subprocess.Popen] = [start_logger(log, url)]
    res = Result(c, out=out)
    sig_ns: int | None = None
    acted_ns: int | None = None
    try:
        bridge = start_faultbridge(out, url, rules, cfg)
        procs.append(bridge)
        plant_cmd = [str(binary("stewart-plant")), "--can", PLANT_IFACE, "--config", str(cfg)]
        plant_cmd += ["--lcm", url, "--clock", c.clock]
        if c.scenario:
            (out / "scenario.toml").write_text(c.scenario)
            plant_cmd += ["--scenario", str(out / "scenario.toml")]
        plant = _start("plant", plant_cmd, out)
        procs.append(plant)
        _wait_for(out / "plant.log", "6 drives on", plant, "stewart-plant", 30.0)
        ctl_cmd = [str(binary("stewart-controller")), "--can", IFACE, "--config", str(cfg)]
        ctl_cmd += ["--trajectory", c.trajectory, "--duration", repr(c.duration_s)]
        if c.trajectory == "circle":
            ctl_cmd += ["--circle-radius", repr(CIRCLE_RADIUS_M)]
            ctl_cmd += ["--circle-period", repr(CIRCLE_PERIOD_S)]
        ctl_cmd += ["--clock", c.clock]
        # The guest's lockstep pace (rig.GUEST_LOCKSTEP_MIN_PERIOD_MS: lcm-logger keeps every
        # truth message at it). Unpaced, the next SYNC followed the sixth TPDO within the
        # tick's compute time, so a duplicate the bridge sent late (case 10) could cross that
        # SYNC and be taken as the next cycle's TPDO1 (TPDO1 carries no SYNC counter); the
        # controller then runs one SYNC behind, and when the plant's frames catch up, two in
        # one cycle are a conflict (case 10 reacted so in about one unpaced run in five).
        ctl_cmd += lockstep_pace_args(c.clock)
        ctl_cmd += ["--csv", str(out / "controller.csv")]
        ctl_cmd += ["--fault-record", str(out / "fault-record.csv")]
        ctl = _start("controller", ctl_cmd, out)
        procs.append(ctl)
        _wait_for(out / "controller.log", "-> running", ctl, "stewart-controller", 120.0)
        if c.signal:
            who, sig, at_s, resume_s = c.signal
            target = plant if who == "plant" else ctl
            time.sleep(at_s)
            sig_ns = time.monotonic_ns()
            target.send_signal(sig)
            if sig == signal.SIGSTOP:
                time.sleep(resume_s)
                target.send_signal(signal.SIGCONT)
        elif c.action:
            at_s, cmd, after_s, undo = c.action
            with _Link() if cmd[:2] == ["ip", "link"] else _Batch(cmd[0]) as b:
                time.sleep(at_s)
                sig_ns = time.monotonic_ns()
                b.do(cmd[1:])
                acted_ns = time.monotonic_ns()
                time.sleep(after_s)
                b.do(undo[1:])
        if c.expect.recover:
            # The fault reset (SIGUSR1) at 3/4 of the run's cycles, well after the injection's
            # window, three times 5 cycles apart as an operator presses it again: a reset is
            # refused while TPDOs are missing, which a guest stall made them once (cycle 118),
            # and ignored once the rig is back.
            at = int(0.75 * c.duration_s / T_S)
            threading.Thread(
                target=_reset_at, args=(ctl, out / "controller.csv", at), daemon=True
            ).start()
        try:
            ctl.wait(timeout=120 + 60 * c.duration_s)
        except subprocess.TimeoutExpired:
            res.problems.append("the controller did not finish")
        time.sleep(c.settle_s)
        for p in (plant, bridge):
            _stop(p)
        _settle(log, quiet_s=1.0)
    finally:
        for p in reversed(procs):
            _stop(p)
    res.controller = _summary(out / "controller.json")
    res.plant = _summary(out / "plant.json")
    res.bridge = _summary(out / "faultbridge.json")
    _measure(res, out, sig_ns, plot, acted_ns)
    return res


class _Link:
    """`ip link set IFACE up|down` as the one ioctl it is (SIOCSIFFLAGS): done when it
    returns, in microseconds where an `ip` process under TCG took 5 cycles."""

    SIOCGIFFLAGS, SIOCSIFFLAGS, IFF_UP = 0x8913, 0x8914, 0x1

    def do(self, args: list[str]) -> None:
        import fcntl
        import socket
        import struct

        _, _, iface, state = args  # link set IFACE up|down
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            req = struct.pack("16sH", iface.encode(), 0)
            flags = struct.unpack("16sH", fcntl.ioctl(s, self.SIOCGIFFLAGS, req)[:18])[1]
            flags = flags | self.IFF_UP if state == "up" else flags & ~self.IFF_UP
            fcntl.ioctl(s, self.SIOCSIFFLAGS, struct.pack("16sH", iface.encode(), flags))

    def __enter__(self) -> _Link:
        return self

    def __exit__(self, *exc: object) -> None:
        pass


class _Batch:
    """`ip` or `tc` reading commands from stdin (-batch), started ahead of time: under TCG
    starting either takes 0.2-0.9 s (measured: 13 and 43 cycles at 50 Hz), a command given to a
    running one takes effect at once. do() returns once a `show` after the command answered, so
    the command has acted by then."""

    def __init__(self, tool: str) -> None:
        self.tool = tool
        self.p = subprocess.Popen(
            ["stdbuf", "-oL", tool, "-force", "-batch", "-"],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            bufsize=1,
        )

    def do(self, args: list[str]) -> None:
        assert self.p.stdin and self.p.stdout
        self.p.stdin.write(" ".join(args) + f"\n{args[0]} show dev {IFACE}\n")
        self.p.stdin.flush()
        while True:  # the answer to the show: a line naming the interface or its qdisc
            line = self.p.stdout.readline()
            if not line:
                err = self.p.stderr.read() if self.p.stderr else ""
                raise RuntimeError(f"{self.tool} {' '.join(args)}: ended: {err.strip()}")
            if f"{IFACE}:" in line or line.startswith("qdisc "):
                return

    def __enter__(self) -> _Batch:
        return self

    def __exit__(self, *exc: object) -> None:
        if self.p.stdin:
            self.p.stdin.close()
        try:
            self.p.wait(timeout=10)
        except subprocess.TimeoutExpired:
            self.p.kill()


def _run_refusals(c: Case, out: Path) -> Result:
    """Each bad setpoint file of `c` given to stewart-controller, which must refuse it before it
    opens the bus: exit code 2, the file's line and the reason in the message."""
    res = Result(c, out=out)
    for k, f in enumerate(c.refusals, 1):
        d = out / f"refusal-{k}"
        cfg = write_rig_variant(d, {**RT, **f.rig})
        traj = d / "traj.csv"
        traj.write_text(f.csv)
        cmd = [str(binary("stewart-controller")), "--can", IFACE, "--config", str(cfg)]
        cmd += ["--trajectory", str(traj), "--duration", "8"]
        p = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
        (d / "controller.log").write_text(p.stderr)
        missing = [s for s in f.expect if s not in p.stderr]
        if p.returncode != 2 or missing:
            res.problems.append(
                f"{f.what}: exit code {p.returncode} (expected 2), missing {missing} in "
                f"{p.stderr.strip()[-300:]!r}"
            )
        else:
            res.refused += 1
    return res


@dataclass
class Truth:
    """The plant's truth from a run's LCM log, one row per sample (once per SYNC answered)."""

    sync_ns: np.ndarray  # arrival of the SYNC each sample answers (guest CLOCK_MONOTONIC) [ns]
    t_s: np.ndarray  # simulated time [s]
    pose: np.ndarray  # (n, 6) [m, rad]
    twist: np.ndarray  # (n, 6) [m/s, rad/s]
    legs: np.ndarray  # (n, 6) [m]
    force: np.ndarray  # (n, 6) [N]
    drive: np.ndarray  # (n, 6) CiA 402 state
    brake: np.ndarray  # (n, 6) 0 open, 1 holding, 2 slipping
    injections: list


def _truth(log: Path) -> Truth:
    import lcm

    types = import_lcm_types()
    t, ts, pose, twist, legs, force, drive, brake, inj = [], [], [], [], [], [], [], [], []
    ev_log = lcm.EventLog(str(log), "r")
    try:
        for ev in ev_log:
            if ev.channel == "PLANT_TRUTH":
                m = types.plant_truth_t.decode(ev.data)
                # Each sample on the time of the SYNC it answers (its arrival on the bus, on
                # the controller's clock), not of its publication: a lockstep controller may
                # send the next SYNC before the plant has published the last one's truth.
                t.append(m.sync_utime * 1e3)
                ts.append(m.t_s)
                pose.append(m.pose_m_rad)
                twist.append(m.twist)
                legs.append(m.leg_length_m)
                force.append(m.force_applied_n)
                drive.append(list(m.drive_state))
                brake.append(list(m.brake_state))
            elif ev.channel == "FAULT_INJECTION":
                inj.append(types.fault_injection_t.decode(ev.data))
    finally:
        ev_log.close()
    p, w, le, f, d, b = (
        np.array(x, dtype=float).reshape(-1, 6) for x in (pose, twist, legs, force, drive, brake)
    )
    return Truth(np.array(t), np.array(ts), p, w, le, f, d, b, inj)


def _peaks(t_s: np.ndarray, v: np.ndarray) -> tuple[float, float]:
    """The largest |v| and period-mean |dv/dt| of a series of vectors v (n, k) at times t_s."""
    dt = np.diff(t_s)
    dv = np.linalg.norm(np.diff(v, axis=0), axis=1)
    a = dv[dt > 1e-6] / dt[dt > 1e-6]
    return float(np.linalg.norm(v, axis=1).max()), float(a.max()) if len(a) else 0.0


def _window(tr: Truth, before: int, window_s: float) -> np.ndarray:
    return (tr.t_s >= tr.t_s[before] - window_s) & (np.arange(len(tr.t_s)) <= before)


def rest_motion(tr: Truth, before: int, window_s: float = 0.5) -> tuple[float, float]:
    """The origin's largest speed [m/s] and period-mean acceleration [m/s^2] in the `window_s`
    of truth up to sample `before` (inclusive): the law's motion at rest, open_loop_bound_um's
    v0 and a0."""
    w = _window(tr, before, window_s)
    return _peaks(tr.t_s[w], tr.twist[w, :3])


def leg_rest_motion(
    tr: Truth, before: int, node: int, window_s: float = 0.5
) -> tuple[float, float]:
    """Leg `node`'s largest speed [m/s] and period-mean acceleration [m/s^2] in the `window_s`
    of truth up to sample `before`, its speeds from its lengths between samples (plant truth
    has no leg speeds): free_leg_band's widening."""
    w = np.nonzero(_window(tr, before, window_s))[0]
    t, length = tr.t_s[w], tr.legs[w, node - 1]
    ok = np.diff(t) > 1e-6
    v = (np.diff(length)[ok] / np.diff(t)[ok]).reshape(-1, 1)
    return _peaks(t[1:][ok], v) if len(v) else (0.0, 0.0)


@cache
def _open_loop_rate() -> float:
    return open_loop_rate([float(x) for x in HOME.split(",")])


# How far a SYNC's arrival as the plant computes it may read early [ns]. The plant maps each
# frame's kernel stamp (REALTIME) onto MONOTONIC with an offset it reads once a second
# (stewart-plant's arrivalNs); a clock read in the TCG guest can wait for ms, and an offset read
# per frame put arrivals up to 2.63 ms before the controller's send. With the offset read once a
# second every arrival of the lockstep cases lies 72 µs or more after its send; the margin is for
# what a guest may still do. The next send comes at least 4.1 ms after a true arrival: the
# guest's lockstep pace sends a SYNC 10 ms after the last at the earliest
# (rig.GUEST_LOCKSTEP_MIN_PERIOD_MS) and the bridge delays one by 5.9 ms at most (case 2); in
# realtime it is a period less that delay. 4 ms lies between the two.
ARRIVAL_EARLY_NS = 4_000_000


def truth_cycles(truth_sync_ns: np.ndarray, sync_ns: np.ndarray, cyc: np.ndarray) -> np.ndarray:
    """The controller cycle whose SYNC each plant truth sample answered last (`truth_sync_ns`:
    that SYNC's arrival at the plant, from `_truth`): the last SYNC the controller sent
    (`sync_ns`, stamped before its send) by that arrival plus ARRIVAL_EARLY_NS.

    A SYNC reaches the plant after it was sent, and the next one is sent later still: in
    lockstep only once the TPDOs answering this one are in, in realtime a period later. A
    midpoint between two sends would not do: through the bridge a lockstep SYNC reached the plant
    5.9 ms after its send, past the middle to the next one, sent 11.2 ms after it (case 2).
    Nor would publication times: the plant may publish a truth after the next SYNC was sent,
    which moves the start of an excursion one period back (one more period of travel). Nor
    sample indices: a cycle the log has no sample of would shift every count after it.
    """
    if not len(sync_ns):
        return np.zeros(len(truth_sync_ns), dtype=int)
    k = np.searchsorted(sync_ns, truth_sync_ns + ARRIVAL_EARLY_NS, side="right") - 1
    return cyc[np.clip(k, 0, None)]


def reaction_start(
    truth_sync_ns: np.ndarray, sync_ns: np.ndarray, cyc: np.ndarray, latched_cycle: int
) -> int | None:
    """The plant truth sample a reaction's excursion is measured from: the last one answering a
    SYNC before the latching one (`truth_cycles`), or None where the controller logged no
    latching cycle."""
    if not (cyc == latched_cycle).any():
        return None
    before = np.nonzero(truth_cycles(truth_sync_ns, sync_ns, cyc) < latched_cycle)[0]
    return int(before[-1]) if len(before) else 0


def cycles_to_safe(
    tcycles: np.ndarray, held: np.ndarray, k0: int, latched_cycle: int
) -> int | None:
    """Cycles from the latching SYNC to the first truth sample from `k0` on that shows every
    drive held or disabled (`held`: per sample, all six), counted on the SYNCs the samples
    answer (`truth_cycles`); None where none does."""
    safe = np.nonzero(held & (np.arange(len(held)) >= k0))[0]
    return int(tcycles[safe[0]]) - latched_cycle if len(safe) else None


def missing_truth(tcycles: np.ndarray, cyc: np.ndarray) -> int:
    """Controller cycles within the span the plant truth answers that have no sample of their
    own: the plant publishes one per SYNC it reads, so any is a SYNC it never read (the bus
    down or stolen, the plant stopped) or a sample lost on the way to the log."""
    if not len(tcycles):
        return 0
    span = cyc[(cyc >= tcycles.min()) & (cyc <= tcycles.max())]
    return int(len(np.setdiff1d(span, tcycles)))


def _settled_shift(
    series: np.ndarray, cycles: np.ndarray, before: range, after: range
) -> tuple[np.ndarray, np.ndarray] | None:
    """The change of the means of `series` (n, k) over the samples whose cycle lies in `after`
    and in `before`, and its tolerance: the sum of the two windows' ranges (max - min). A settled
    law at rest keeps each value within its range around where it settled, so a window's mean
    lies within that range of it. None if a window has fewer than half its cycles."""
    b = np.isin(cycles, list(before))
    a = np.isin(cycles, list(after))
    if b.sum() < len(before) // 2 or a.sum() < len(after) // 2:
        return None

    def spread(w: np.ndarray) -> np.ndarray:
        return series[w].max(axis=0) - series[w].min(axis=0)

    return series[a].mean(axis=0) - series[b].mean(axis=0), spread(a) + spread(b)


def drift_effect(
    node: int,
    truth_legs: np.ndarray,
    truth_pose: np.ndarray,
    tcycles: np.ndarray,
    measured_legs: np.ndarray,
    cyc: np.ndarray,
    model_shift: np.ndarray,
) -> dict[str, float] | None:
    """Case 16's figures: how the drifting leg's true length (plant truth, per sample's cycle
    `tcycles`) and its measured length (the controller's L, per cycle `cyc`) changed from the
    DRIFT_WINDOW cycles before the drift to the DRIFT_WINDOW cycles from DRIFT_SETTLE after its
    ramp, the other legs' largest true change, and each one's tolerance (_settled_shift) [m];
    and the platform's true shift against `model_shift` (6: the pose the model's forward
    kinematics gives the reference lengths with the drift taken off this leg, less the pose
    without: drift_model_shift) [m, rad], by the component furthest off for its tolerance."""
    before = range(AT_SYNC - DRIFT_WINDOW, AT_SYNC)
    start = AT_SYNC + DRIFT_SYNCS + DRIFT_SETTLE
    after = range(start, start + DRIFT_WINDOW)
    truth = _settled_shift(truth_legs, tcycles, before, after)
    seen = _settled_shift(measured_legs, cyc, before, after)
    pose = _settled_shift(truth_pose, tcycles, before, after)
    if truth is None or seen is None or pose is None:
        return None
    i = node - 1
    others = [k for k in range(6) if k != i]
    worst = max(others, key=lambda k: abs(truth[0][k]) - truth[1][k])
    off = pose[0] - model_shift
    p = int(np.argmax(np.abs(off) - pose[1]))
    return {
        "truth_m": float(truth[0][i]),
        "truth_tol_m": float(truth[1][i]),
        "seen_m": float(seen[0][i]),
        "seen_tol_m": float(seen[1][i]),
        "others_m": float(truth[0][worst]),
        "others_tol_m": float(truth[1][worst]),
        "origin_m": float(np.linalg.norm(pose[0][:3])),
        "model_origin_m": float(np.linalg.norm(model_shift[:3])),
        "pose_component": p,
        "pose_off": float(off[p]),
        "pose_tol": float(pose[1][p]),
    }


def drift_model_shift(reference_lengths: np.ndarray, node: int, drift_m: float) -> np.ndarray:
    """Where the model puts the platform when the law holds the measured lengths at
    `reference_lengths` [m] and leg `node` measures `drift_m` too long: the forward kinematics
    of the true lengths less that of the reference [m, rad] (6)."""
    true = np.array(reference_lengths, dtype=float)
    true[node - 1] -= drift_m
    a, b = fk(true.tolist()), fk(list(reference_lengths))
    if not (a["converged"] and b["converged"]):
        raise RuntimeError(f"stewart-model fk did not converge for {true} or {reference_lengths}")
    return np.asarray(a["pose"]) - np.asarray(b["pose"])


def _measure(
    r: Result, out: Path, sig_ns: int | None, plot: bool, acted_ns: int | None = None
) -> None:
    c, e = r.case, r.case.expect
    with (out / "controller.csv").open() as fh:
        # A SIGKILLed controller may leave its last row cut short.
        rows = [x for x in csv.DictReader(fh) if None not in x.values() and x["overruns"]]
    cyc = np.array([int(x["cycle"]) for x in rows])
    sync_ns = np.array([int(x["sync_ns"]) for x in rows])
    states = [x["state"] for x in rows]
    tr = _truth(out / "case.lcmlog")
    t_ns, pose, legs, force = tr.sync_ns, tr.pose, tr.legs, tr.force
    drive, brake, inj = tr.drive, tr.brake, tr.injections
    np.savez(out / "truth.npz", sync_ns=t_ns, pose=pose, legs=legs, force=force)
    if inj:
        r.first_cycle = int(min(m.sync for m in inj))
        r.last_cycle = int(max(m.sync for m in inj))
    elif sig_ns is not None and c.signal:
        # A stopped plant: the first SYNC after the signal gets no TPDOs. A stopped controller:
        # the cycle in progress at the signal is the first that ends late.
        after = cyc[sync_ns > sig_ns]
        before = cyc[sync_ns <= sig_ns]
        if c.signal[0] == "controller":
            r.first_cycle = int(before[-1]) if len(before) else None
        else:
            r.first_cycle = int(after[0]) if len(after) else None
        resumed = cyc[sync_ns > sig_ns + int(c.signal[3] * 1e9)]
        r.last_cycle = int(resumed[0]) if len(resumed) else None
    elif sig_ns is not None and acted_ns is not None and c.action:
        # The command acts somewhere between its start and its return: the cycle in progress
        # at its start is the first it may affect; SYNCs sent while it ran widen the bound.
        before = cyc[sync_ns <= sig_ns]
        r.first_cycle = int(before[-1]) if len(before) else None
        r.action_slack = int(((sync_ns > sig_ns) & (sync_ns <= acted_ns)).sum())
        undone = cyc[sync_ns > acted_ns + int(c.action[2] * 1e9)]
        r.last_cycle = int(undone[0]) if len(undone) else None
    elif c.scenario and c.expect.cause in FAULTS:
        # The first cycle that shows the expected fault (a late TPDO earlier is not it).
        bit = 1 << FAULTS.index(c.expect.cause)
        faulty = [int(x["cycle"]) for x in rows if int(x["faults"]) & bit]
        r.first_cycle = faulty[0] if faulty else None
    r.applied = sum(int(x.get("applied", 0)) for x in r.bridge.get("rules", []))
    js = r.controller
    # The reaction from the CSV: a successful fault reset clears the summary's latch.
    latched = [x for x in rows if x["state"] == "reacting"]
    if latched:
        r.latched_cycle = int(latched[0]["cycle"])
        bits = int(latched[0]["cause"])
        r.cause = next((FAULTS[k] for k in range(len(FAULTS)) if bits == 1 << k), f"0x{bits:x}")
    if r.latched_cycle is not None and r.first_cycle is not None:
        r.latency = r.latched_cycle - r.first_cycle
    r.kernel_drops = sum(int(x.get("kernel_drops", 0)) for x in (js, r.plant, r.bridge))
    r.brake_slips = int(r.plant.get("brake_slips", 0))
    tcycles = truth_cycles(t_ns, sync_ns, cyc)
    r.truth_missing = missing_truth(tcycles, cyc)
    if r.latched_cycle is not None and len(t_ns):
        k0 = reaction_start(t_ns, sync_ns, cyc, r.latched_cycle)
        if k0 is not None:
            held = (drive != OPERATION_ENABLED) & (
                (brake == BRAKE_HOLDING) | (drive < OPERATION_ENABLED)
            )
            safe = cycles_to_safe(tcycles, held.all(axis=1), k0, r.latched_cycle)
            r.safe_cycles = None if safe is None else float(safe)
            d = pose[k0:] - pose[k0]
            r.excursion_um = float(np.linalg.norm(d[:, :3], axis=1).max() * 1e6)
            r.excursion_mrad = float(np.abs(d[:, 3:]).max() * 1e3)
    if e.drives_react and r.excursion_um is None and "stop_excursion_max_m" in r.plant:
        # No SYNC, no plant truth on LCM: the plant's own figure (from where the first drive's
        # stop began, the largest leg excursion while stopping) stands in.
        r.excursion_um = float(r.plant["stop_excursion_max_m"]) * 1e6
    r.bound_um, r.bound_why = e.excursion_um, e.excursion_why
    if e.open_loop_s is not None and r.first_cycle is not None and len(t_ns):
        kf = reaction_start(t_ns, sync_ns, cyc, r.first_cycle)
        if kf is not None:
            v0, a0 = rest_motion(tr, kf)
            r.bound_um, r.bound_why = open_loop_bound_um(
                e.open_loop_s, e.open_loop_counted, v0, a0, _open_loop_rate()
            )
    if e.free_leg is not None and r.first_cycle is not None and len(t_ns):
        kf = reaction_start(t_ns, sync_ns, cyc, r.first_cycle)
        if kf is not None:
            v0, a0 = leg_rest_motion(tr, kf, e.free_leg)
            lo, hi = free_leg_band(e.free_leg)
            widen = v0 + a0 * BRAKE_CLOSE_S
            r.free_leg_band = (lo - widen, hi + widen)
            r.free_leg_why = (
                f"leg {e.free_leg} free for {BRAKE_CLOSE_S * 1e3:.0f} to "
                f"{(BRAKE_CLOSE_S + CLOSE_SUBSTEP_S) * 1e3:.0f} ms from rest at home: "
                f"{lo:.4f}..{hi:.4f} m/s (stewart-model simulate), +- {widen * 1e3:.2f} mm/s "
                f"of the leg's motion at rest ({v0 * 1e3:.2f} mm/s, {a0 * 1e3:.1f} mm/s^2)"
            )
        if "brake_close_speed_max_m_per_s" in r.plant:
            r.free_leg_speed = float(r.plant["brake_close_speed_max_m_per_s"])
    if e.drift is not None:
        measured = np.array([[float(x[f"L{i}"]) for i in range(1, 7)] for x in rows])
        ref = [x for x in rows if int(x["cycle"]) == AT_SYNC - 1]
        if ref:
            ref_l = np.array([float(ref[0][f"L_ref{i}"]) for i in range(1, 7)])
            shift = drift_model_shift(ref_l, *e.drift)
            r.drift = drift_effect(e.drift[0], legs, pose, tcycles, measured, cyc, shift)
    if e.recover and "reacting" in states:
        # Back to running after the reaction: the reset was taken and the drives re-enabled.
        r.recovered = "running" in states[states.index("reacting") :]
    _check(r)
    if not plot:
        return
    try:
        _plot(r, out, t_ns, legs, force, sync_ns, cyc)
    except Exception as ex:  # a plot must not hide the measurement
        r.problems.append(f"plot failed: {ex}")


def _check(r: Result) -> None:
    e, js = r.case.expect, r.controller
    if e.drives_react:
        drives = r.plant.get("drives", [])
        # Once per loss of the master: a killed master never re-arms the consumer; a frozen one
        # does on SIGCONT, and its exit at the run's end is a second loss wherever the plant
        # outlives it by the consumer time (200 ms).
        killed = r.case.signal is not None and r.case.signal[:2] == ("controller", signal.SIGKILL)
        most = 1 if killed else 2
        if len(drives) != 6 or any(not 1 <= d.get("heartbeat_timeouts", 0) <= most for d in drives):
            r.problems.append(f"not every drive timed the master out 1..{most} times: {drives}")
        if r.plant.get("brake_closings", 0) < 6:
            r.problems.append(f"brakes closed {r.plant.get('brake_closings')} times, expected 6")
        # Held: without a slip no leg moved from where its brake closed by more than a tenth of a
        # count (the constraint's stabilisation leaves only the integrator's round-off). Where
        # the 2 s of drift left a pose whose static load exceeds the holding force, or a brake
        # closed on a leg still moving (10 um of "hold drift" in a CI run before the plant made
        # that a slip), the brake slips, and the slip is its drift (0.27 and 0.49 mm seen):
        # reported, not bounded here.
        held_still = r.plant.get("brake_slips", 0) == 0
        if held_still and r.plant.get("brake_hold_drift_max_m", 1.0) >= 1e-8:
            r.problems.append(f"brake hold drift {r.plant.get('brake_hold_drift_max_m')} m")
    for k, v in e.drive_counters.items():
        drives = r.plant.get("drives", [])
        if len(drives) != 6 or any(int(d.get(k, 0)) < v for d in drives):
            r.problems.append(f"not every drive counted {k} >= {v}: {drives}")
    if e.open_loop_s is not None and r.bound_um is None:
        r.problems.append("no plant truth before the fault to bound its open loop from")
    if e.free_leg is not None:
        band, v = r.free_leg_band, r.free_leg_speed
        if band is None or v is None:
            r.problems.append(f"no plant truth or summary to check leg {e.free_leg}'s fall by")
        elif not band[0] <= v <= band[1]:
            # The brake's closing speed is the fastest of any brake, and the others close on
            # legs at standstill: this is the free leg's.
            r.problems.append(
                f"leg {e.free_leg}'s brake closed at {v:.4f} m/s, outside "
                f"{band[0]:.4f}..{band[1]:.4f} m/s ({r.free_leg_why})"
            )
    if e.drift is not None:
        d = r.drift
        node, total = e.drift
        if d is None:
            r.problems.append("too few cycles before or after the drift to measure it")
        else:
            # The law follows the measurement: the true length moves by minus the drift, the
            # measured one and the other legs' true ones stay, each within its tolerance.
            for what, got, want, tol in (
                (f"leg {node}'s true length", d["truth_m"], -total, d["truth_tol_m"]),
                (f"leg {node}'s measured length", d["seen_m"], 0.0, d["seen_tol_m"]),
                ("another leg's true length", d["others_m"], 0.0, d["others_tol_m"]),
            ):
                if abs(got - want) > tol:
                    r.problems.append(
                        f"{what} changed {got * 1e6:.1f} um, expected {want * 1e6:.0f} "
                        f"+- {tol * 1e6:.1f} um"
                    )
            # And the platform went where the model's forward kinematics puts those lengths.
            k = d["pose_component"]
            if abs(d["pose_off"]) > d["pose_tol"]:
                unit = "um" if k < 3 else "urad"
                r.problems.append(
                    f"the platform's {POSE_NAMES[k]} moved {d['pose_off'] * 1e6:+.1f} {unit} off "
                    f"the model's forward kinematics of the drifted lengths (+- "
                    f"{d['pose_tol'] * 1e6:.1f} {unit})"
                )
    if r.bound_um is not None and (r.cause or e.drives_react):
        if r.excursion_um is None:
            r.problems.append("no plant truth to measure the excursion from")
        elif r.excursion_um > r.bound_um:
            r.problems.append(
                f"the platform moved {r.excursion_um:.1f} um, over its bound "
                f"{r.bound_um:.0f} um ({r.bound_why})"
            )
    if not js:
        if not (r.case.signal and r.case.signal[:2] == ("controller", signal.SIGKILL)):
            r.problems.append("the controller printed no summary")
        return
    if r.case.rules and r.applied == 0:
        r.problems.append("no rule was ever applied")
    if e.cause:
        if r.cause not in e.cause.split("|") and not (e.cause == "any" and r.cause):
            r.problems.append(f"reaction {r.cause or 'none'}, expected {e.cause}")
        elif e.latency and (
            r.latency is None or not e.latency[0] <= r.latency <= e.latency[1] + r.action_slack
        ):
            slack = f" + {r.action_slack} (SYNCs while the command ran)" if r.action_slack else ""
            r.problems.append(
                f"latency {r.latency} cycles, expected {e.latency[0]}..{e.latency[1]}{slack}"
            )
    if r.invalid:
        r.problems.append(
            f"reacted ({r.cause}) at cycle {r.latched_cycle}, outside the injection's reach "
            f"(cycles {r.first_cycle}..{r.last_cycle}, + {LONGEST_TOLERANCE} for a tolerance)"
        )
    elif r.cause and not e.cause:
        r.problems.append(f"reacted ({r.cause}) where no reaction is expected")
    for k, v in e.counters.items():
        want = r.applied if v == APPLIED else v
        if int(js.get(k, 0)) < want:
            r.problems.append(f"{k} = {js.get(k)}, expected >= {want}")
    if e.recover and not r.recovered:
        r.problems.append("the fault reset did not bring the rig back")


def _plot(
    r: Result,
    out: Path,
    t_ns: np.ndarray,
    legs: np.ndarray,
    force: np.ndarray,
    sync_ns: np.ndarray,
    cyc: np.ndarray,
) -> None:
    use_mpl_config_dir()
    matplotlib = require("matplotlib", "plots")

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if not len(t_ns):
        return
    t0 = sync_ns[cyc == r.first_cycle][0] if r.first_cycle in set(cyc.tolist()) else t_ns[0]
    t = (t_ns - t0) * 1e-9
    win = (t > -0.5) & (t < 1.5)
    fig, (a1, a2) = plt.subplots(2, 1, sharex=True, figsize=(8, 5.5))
    k0 = int(np.searchsorted(t_ns, t0))
    ref = legs[min(k0, len(legs) - 1)]
    for i in range(6):
        a1.plot(t[win], (legs[win, i] - ref[i]) * 1e6, label=f"leg {i + 1}")
        a2.plot(t[win], force[win, i])
    for a in (a1, a2):
        a.axvline(0, color="k", ls="--", lw=0.8)
        if r.latched_cycle is not None and r.latched_cycle in set(cyc.tolist()):
            a.axvline((sync_ns[cyc == r.latched_cycle][0] - t0) * 1e-9, color="r", lw=0.8)
    a1.set_ylabel("leg length - at injection [µm]")
    a2.set_ylabel("force applied [N]")
    a2.set_xlabel("time from the first affected cycle [s] (dashed: injection, red: reaction)")
    a1.legend(ncol=6, fontsize=7)
    a1.set_title(f"case {r.case.number}: {r.case.name} (plant truth)")
    fig.tight_layout()
    fig.savefig(out / f"case-{r.case.number}.png", dpi=90)
    plt.close(fig)


def _fmt(x: float | None, spec: str = ".0f") -> str:
    return "—" if x is None else format(x, spec)


def table(results: list[Result]) -> str:
    head = (
        "| case | injection | detected by | latency cycles (bound) | reaction | cycles to safe "
        "state | max excursion µm / mrad (bound µm) | recovered | frames lost | as expected |\n"
        "|---|---|---|---|---|---|---|---|---|---|\n"
    )
    lines = []
    for r in results:
        e = r.case.expect
        bound = f"{e.latency[0]}..{e.latency[1]}" if e.latency else "no reaction"
        if e.cause and not e.latency:
            bound = "any reaction"
        if e.latency and e.latency[0] == e.latency[1]:
            bound = str(e.latency[0])
        if r.action_slack:
            bound += f" + {r.action_slack} while the command ran"
        lat = f"{_fmt(r.latency, 'd') if r.latency is not None else '—'} ({bound})"
        counted = ", ".join(f"{k} {r.controller.get(k)}" for k in e.counters)
        detected = r.cause or (f"— (counted: {counted})" if counted else "—")
        if e.drift is not None and r.drift is not None and not r.cause:
            d, (node, total) = r.drift, e.drift
            detected = (
                f"— (not detectable: leg {node} truth {d['truth_m'] * 1e6:+.1f} um "
                f"({-total * 1e6:+.0f} +- {d['truth_tol_m'] * 1e6:.0f}), measured "
                f"{d['seen_m'] * 1e6:+.1f} um (+- {d['seen_tol_m'] * 1e6:.0f}), other legs "
                f"{d['others_m'] * 1e6:+.1f} um (+- {d['others_tol_m'] * 1e6:.0f}); the origin "
                f"moved {d['origin_m'] * 1e6:.0f} um, the model's forward kinematics "
                f"{d['model_origin_m'] * 1e6:.0f} um)"
            )
        if r.case.refusals:
            detected = f"refused before start: {r.refused} of {len(r.case.refusals)} files"
            lat = "— (before start)"
        exc = "—"
        if r.excursion_um is not None and r.excursion_mrad is None:
            exc = f"{r.excursion_um:.1f} (a leg, plant summary)"
        elif r.excursion_um is not None:
            exc = f"{r.excursion_um:.1f} / {r.excursion_mrad:.3f}"
            if r.brake_slips:
                exc += f" ({r.brake_slips} brake slips)"
        if r.bound_um is not None:
            exc += f" ({r.bound_um:.0f})"
        elif e.excursion_why and exc != "—":
            exc += " (none: below the table)"
        if r.free_leg_speed is not None and r.free_leg_band is not None:
            lo, hi = r.free_leg_band
            exc += f"; free leg at its brake {r.free_leg_speed:.3f} m/s ({lo:.3f}..{hi:.3f})"
        rec = "—" if r.recovered is None else ("yes" if r.recovered else "no")
        ok = "yes" if r.ok else "**no**: " + "; ".join(r.problems)
        lines.append(
            f"| {r.case.number} {r.case.name} | {r.case.injection} | {detected} | {lat} | "
            f"{'quick stop' if r.cause else 'none'} | {_fmt(r.safe_cycles, '.0f')} | {exc} | "
            f"{rec} | {r.kernel_drops} | {ok} |"
        )
    return head + "\n".join(lines) + "\n"


BEGIN, END = "<!-- fault catalog: begin (stewart-hil faults) -->", "<!-- fault catalog: end -->"


def write_doc(table_md: str, doc: Path) -> None:
    """Replaces the catalog block of `doc` (between BEGIN and END) with `table_md`."""
    text = doc.read_text()
    realtime = ", ".join(c.number for c in CASES if c.clock == "realtime")
    # The plots stay with the run (results/ is no part of a clone): the doc names no folder.
    block = (
        f"{BEGIN}\nMade by `./hil faults --write-docs` on {time.strftime('%Y-%m-%d')} (the test "
        f"guest, 50 Hz, lockstep but for cases {realtime} in realtime; plots next to the run's "
        f"`table.md`).\n\n{table_md}{END}"
    )
    if BEGIN in text and END in text:
        a, b = text.index(BEGIN), text.index(END) + len(END)
        text = text[:a] + block + text[b:]
    else:
        text = text.rstrip() + "\n\n" + block + "\n"
    doc.write_text(text)


def run_catalog(numbers: list[str] | None, out: Path, repeat: int = 1) -> list[Result]:
    """Each chosen case `repeat` times (a false-alarm count: each repetition after the first
    goes to out/case-N/repeat-K)."""
    chosen = [case(n) for n in numbers] if numbers else CASES
    results = []
    runs = [(k, c) for k in range(repeat) for c in chosen]
    start = time.monotonic()
    for i, (k, c) in enumerate(runs, 1):
        t0 = time.monotonic()
        print(f"[{i} of {len(runs)}] case {c.number} {c.name} ...", flush=True)
        where = out / f"case-{c.number}" / (f"repeat-{k + 1}" if k else "")
        try:
            r = run_case_retrying(c, where)
        except RuntimeError as ex:
            r = Result(c, problems=[str(ex)])
        results.append(r)
        left = (time.monotonic() - start) / i * (len(runs) - i)  # at the mean pace so far
        print(
            f"case {c.number:>3} {c.name}: {'ok' if r.ok else 'NOT AS EXPECTED'} "
            f"(reaction {r.cause or 'none'}, latency {r.latency}, {time.monotonic() - t0:.0f} s)"
            + ("" if r.ok else ": " + "; ".join(r.problems))
            + (f"; {r.truth_missing} cycles without plant truth" if r.truth_missing else "")
            + (f"; about {left / 60:.0f} min left" if i < len(runs) else ""),
            flush=True,
        )
    return results


def main(cases: str | None, out: Path | None, write_docs: bool, repeat: int = 1) -> int:
    """`stewart-hil faults`: here where vcan0 and vcan1 exist, else in the test guest; writes
    out/table.md and the plots, and with `write_docs` the table into docs/fault-catalog.md.
    Returns 0 if every case met its expectation, 1 otherwise, 2 for an unknown case."""
    numbers = [n.strip() for n in cases.split(",")] if cases else None
    try:
        for n in numbers or []:
            case(n)
    except KeyError as e:
        print(f"stewart-hil faults: error: {e.args[0]}")
        return 2
    out = Path(out or RESULTS_DIR / "faults" / time.strftime("%Y%m%d-%H%M%S")).resolve()
    out.mkdir(parents=True, exist_ok=True)
    if Path(f"/sys/class/net/{IFACE}").exists():
        results = run_catalog(numbers, out, repeat)
        (out / "table.md").write_text(table(results))
        for r in results:
            if r.out and (r.out / f"case-{r.case.number}.png").exists():
                (r.out / f"case-{r.case.number}.png").replace(out / f"case-{r.case.number}.png")
        rc = 0 if all(r.ok for r in results) else 1
    else:
        from .paths import bin_dir
        from .vm import run_in_vm

        print("stewart-hil faults: no vcan0 here; running the catalog in the test guest (TCG)")
        cmd = ["env", f"STEWART_HIL_BIN={bin_dir()}", sys.executable, "-m", "stewart_hil.cli"]
        cmd += ["faults", "--out", str(out), "--repeat", str(repeat)]
        cmd += ["--cases", cases] if cases else []
        rc = run_in_vm(cmd, rwdirs=[RESULTS_DIR.resolve(), out])
    if write_docs and (out / "table.md").exists():
        doc = ROOT / "docs" / "fault-catalog.md"
        try:
            write_doc((out / "table.md").read_text(), doc)
        except OSError as e:
            # In the test guest the repository is read-only: the table stays in `out`.
            print(
                f"stewart-hil faults: error: cannot write {doc} ({e.strerror}); the table is in "
                f"{out / 'table.md'}: run with --write-docs from the host to put it there",
                file=sys.stderr,
            )
            rc = rc or 2
    print((out / "table.md").read_text() if (out / "table.md").exists() else "no table written")
    print(f"table and plots: {out}")
    return rc
