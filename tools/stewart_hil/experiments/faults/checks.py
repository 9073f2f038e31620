"""A case's verdict: its measurement against its expectation, each problem in words."""

from __future__ import annotations

import signal

from .case import Result
from .settings import APPLIED, LONGEST_TOLERANCE, POSE_NAMES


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
