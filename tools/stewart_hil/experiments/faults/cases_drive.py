"""The catalog's cases 15-28: encoders, drives and power stages, the bus itself (error
frames, a babbling node, the link, the TX queue), and the controller's own faults."""

from __future__ import annotations

import signal

from .case import Case, Expect, Refusal
from .settings import (
    AT_SYNC,
    BABBLE_BUS_BPS,
    BUS_DOWN_CYCLES,
    CAN_ERR_BUSOFF,
    CAN_ERR_CRTL,
    CAN_ERR_CRTL_TX_PASSIVE,
    CAN_ERR_RESTARTED,
    CONFLICT_CYCLES,
    DRIFT_NODE,
    DRIFT_RIG,
    DRIFT_STEP_M,
    DRIFT_SYNCS,
    ENCODER_M,
    FORCE_CYCLES,
    HOME,
    IFACE,
    MAX_PREDICTION_ERROR_M,
    N_MISSING,
    RIG_500HZ,
    RPDO_TIMEOUT,
    STALE_CYCLES,
    STRONG_DRIVES,
    SYNC_TIMEOUT,
    T_S,
    TX_REFUSED_CYCLES,
    _fast_csv,
    _rule,
)


def drive_cases() -> list[Case]:
    """Cases 15-28: encoders, drives and their power stages, the bus itself, and the
    controller's own faults."""
    tpdo = 0x180
    return [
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
