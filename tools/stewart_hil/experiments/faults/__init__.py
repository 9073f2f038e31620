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

# The package's modules are its rooms (settings, case, bounds, the cases, catalog, checks,
# plot, measure, run, sil, table); these are the names its users take from it.
from .bounds import (
    BRAKE_CLOSE_S,
    CIRCLE_SPEED_M_S,
    QUICK_STOP_DECEL,
    TARGET_UM,
    free_leg_band,
    open_loop_bound_um,
    stop_bound_um,
)
from .case import Result
from .catalog import CASES, case
from .checks import _check
from .measure import (
    ARRIVAL_EARLY_NS,
    Truth,
    cycles_to_safe,
    drift_effect,
    leg_rest_motion,
    missing_truth,
    reaction_start,
    rest_motion,
    truth_cycles,
)
from .run import ATTEMPTS, run_case_retrying
from .settings import AT_SYNC, DRIFT_NODE, DRIFT_STEP_M, DRIFT_SYNCS, HOME, IFACE, LCM_URL
from .sil import SilRun, run_case_sil, sil_problems, sil_takes
from .table import main

__all__ = [
    "ARRIVAL_EARLY_NS",
    "ATTEMPTS",
    "AT_SYNC",
    "BRAKE_CLOSE_S",
    "CASES",
    "CIRCLE_SPEED_M_S",
    "DRIFT_NODE",
    "DRIFT_STEP_M",
    "DRIFT_SYNCS",
    "HOME",
    "IFACE",
    "LCM_URL",
    "QUICK_STOP_DECEL",
    "Result",
    "SilRun",
    "TARGET_UM",
    "Truth",
    "_check",
    "case",
    "cycles_to_safe",
    "drift_effect",
    "free_leg_band",
    "leg_rest_motion",
    "main",
    "missing_truth",
    "open_loop_bound_um",
    "reaction_start",
    "rest_motion",
    "run_case_retrying",
    "run_case_sil",
    "sil_problems",
    "sil_takes",
    "stop_bound_um",
    "truth_cycles",
]
