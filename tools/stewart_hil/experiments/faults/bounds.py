"""The bounds of the catalog: how far the platform may move after a safe reaction (X), an
open-loop stop's bound, the free leg's band, and what cannot be bounded and why."""

from __future__ import annotations

import math
from functools import cache

import numpy as np

from stewart_hil.model import simulate, statics

from .settings import _RIG, CONSUMER_MS, HOME, RPDO_TIMEOUT, RT, SYNC_TIMEOUT, T_S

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
