"""The catalog's cases 1-14: frames lost, late, duplicated or malformed on the wire, and the
processes at either end of it lost or frozen."""

from __future__ import annotations

import math
import signal

from .case import Case, Expect
from .settings import (
    APPLIED,
    AT_SYNC,
    CONSUMER_MS,
    DRIVE_HB_TIMEOUT_S,
    DRIVES_STOP_S,
    IMPLAUSIBLE_CYCLES,
    N_MISSING,
    STALE_CYCLES,
    SYNC_TIMEOUT,
    T_S,
    _rule,
)


def wire_cases() -> list[Case]:
    """Cases 1-14: frames lost, late, duplicated or malformed, and the processes at
    either end of the bus lost or frozen."""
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
    ]
