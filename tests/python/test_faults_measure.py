"""How the fault catalog measures a reaction from the logs (stewart_hil.faults), on synthetic
series whose answer is known, so a measuring error cannot pass for a plant or controller one."""

from __future__ import annotations

import numpy as np
from stewart_hil import model
from stewart_hil.experiments import faults

T_NS = 20_000_000  # the catalog's 50 Hz period [ns]
WALL_NS = 10_000_000  # a lockstep cycle's wall time in the guest (docs/fault-catalog.md) [ns]
BUS_NS = 50_000  # a SYNC's way from the controller to the plant, through the bridge [ns]


def lockstep_series(n: int, publish_lag_ns: int) -> tuple[np.ndarray, ...]:
    """Controller cycles 0..n-1 sent every WALL_NS; plant truth sample k answers SYNC k, arrives
    BUS_NS after it and is published `publish_lag_ns` after that."""
    cyc = np.arange(n)
    sync_ns = 1_000_000_000 + cyc * WALL_NS
    arrival_ns = sync_ns + BUS_NS
    return cyc, sync_ns, arrival_ns, arrival_ns + publish_lag_ns


def test_the_excursion_starts_at_the_answer_to_the_sync_before_the_latching_one():
    # Published a period and more after the SYNC it answers (as the lockstep plant does in the
    # guest: up to 12 ms), the sample of SYNC L-1 comes after SYNC
    # L was sent. On its SYNC's arrival it is still the one before: k0 = L - 1.
    latched = 63
    for lag_ns in (0, WALL_NS // 2, WALL_NS + 2_000_000):
        cyc, sync_ns, arrival_ns, _ = lockstep_series(120, lag_ns)
        assert faults.reaction_start(arrival_ns, sync_ns, cyc, latched) == latched - 1


def test_publication_times_would_start_it_a_period_early():
    # What the catalog did before: on publication times the late sample of SYNC L-1 counts as
    # after SYNC L, so the start moved to L-2 and the excursion gained a period of travel
    # (1906 against 1281 um for case 15 on the circle). This pins that the arrival is what
    # separates them.
    latched = 63
    cyc, sync_ns, _, published_ns = lockstep_series(120, WALL_NS + 2_000_000)
    assert faults.reaction_start(published_ns, sync_ns, cyc, latched) == latched - 2


def test_a_missing_sample_or_cycle_is_not_guessed():
    cyc, sync_ns, arrival_ns, _ = lockstep_series(120, 0)
    # The plant did not answer SYNC 62 (frozen): the last answer before the latch is 61's.
    keep = cyc != 62
    assert faults.reaction_start(arrival_ns[keep], sync_ns, cyc, 63) == 61
    # No row for the latching cycle: nothing to measure from.
    assert faults.reaction_start(arrival_ns, sync_ns, cyc, 500) is None


def test_a_stop_bound_is_the_target_plus_two_periods_and_the_ramp():
    # X(v) = 100 um + v 2T + v^2 / (2 a) (faults.stop_bound_um); at rest the target alone.
    assert faults.stop_bound_um(0.0)[0] == faults.TARGET_UM
    v = faults.CIRCLE_SPEED_M_S
    want = faults.TARGET_UM + (v * 2 * T_NS * 1e-9 + v * v / (2 * faults.QUICK_STOP_DECEL)) * 1e6
    assert abs(faults.stop_bound_um(v)[0] - want) < 1e-9


def test_an_open_loop_bound_is_the_target_plus_its_travel_and_its_ramp():
    a = faults.QUICK_STOP_DECEL
    # Standing still with balanced forces: nothing moves, the target alone.
    assert faults.open_loop_bound_um(0.1, True, 0.0, 0.0, 9.0)[0] == faults.TARGET_UM
    # A slow mode (r t -> 0) is the rigid body's v0 t + a0 t^2 / 2, ending at v0 + a0 t.
    t, v0, a0 = 0.1, 0.5e-3, 20e-3
    x, why = faults.open_loop_bound_um(t, True, v0, a0, 1e-4)
    v_end = v0 + a0 * t
    want = faults.TARGET_UM + (v0 * t + a0 * t * t / 2 + v_end**2 / (2 * a)) * 1e6
    assert abs(x - want) < 1e-3 and "open loop" in why
    # The unstable mode grows both: at r = 9 1/s, cosh(0.9) - 1 = 0.433 against (0.9)^2/2.
    assert faults.open_loop_bound_um(t, True, v0, a0, 9.0)[0] > x
    # Not counted (the plant's figure from each leg's own stop): only the ramp.
    only_ramp = faults.open_loop_bound_um(t, False, v0, a0, 1e-4)[0]
    assert abs(only_ramp - (faults.TARGET_UM + v_end**2 / (2 * a) * 1e6)) < 1e-6


def test_rest_motion_is_the_largest_speed_and_period_mean_acceleration_before_the_fault():
    # 50 samples a period apart; the origin accelerates at 30 mm/s^2 along y for samples 20-30,
    # then coasts. The window up to sample 40 (0.5 s: samples 15-40) holds all of it.
    n, dt = 50, T_NS * 1e-9
    t_s = np.arange(n) * dt
    vy = np.clip((np.arange(n) - 20) * dt * 30e-3, 0.0, 10 * dt * 30e-3)
    twist = np.zeros((n, 6))
    twist[:, 1] = vy
    z = np.zeros((n, 6))
    tr = faults.Truth(t_s * 1e9, t_s, z, twist, z, z, z, z, [])
    v0, a0 = faults.rest_motion(tr, 40)
    assert abs(v0 - 10 * dt * 30e-3) < 1e-12 and abs(a0 - 30e-3) < 1e-9
    # Up to sample 10 nothing had moved yet.
    assert faults.rest_motion(tr, 10) == (0.0, 0.0)


def test_a_free_legs_speed_at_its_brake_is_the_joint_space_estimate():
    # Two derivations of the same fall. Linearised at home, A L'' = delta f: with the other legs'
    # forces held, leg i accelerates at (A^-1)_ii |f_i| (A and f from stewart-model). The
    # model's nonlinear simulation without friction agrees with that to what the open loop's
    # fastest mode adds to a speed over t, sinh(r t)/(r t) - 1 = (r t)^2 / 6 = 0.5 % at 9.03 1/s
    # and 20 ms, and the pose's change of a few millimetres adds less than that: 1 %. The joints'
    # friction (faults.free_leg_band's simulation has it) only slows the fall, and the band's top,
    # one substep later, is faster.
    home = [float(x) for x in faults.HOME.split(",")]
    a_inv = np.linalg.inv(np.array(model.dynamics(home, [0.0] * 6)["A"]))
    f = np.array(model.statics(home)["f"])
    t_b = faults.BRAKE_CLOSE_S
    for node in (3, 4):
        linear = a_inv[node - 1, node - 1] * abs(f[node - 1]) * t_b
        forces = f.copy()
        forces[node - 1] = 0.0
        sim = model.simulate(home, [0.0] * 6, forces, t_b, 1e-4, frictionless=True)
        frictionless = abs(sim[f"Ldot{node}"][-1])
        assert abs(frictionless - linear) < 0.01 * linear
        lo, hi = faults.free_leg_band(node)
        assert lo < frictionless < hi


def test_leg_rest_motion_is_the_legs_largest_speed_and_acceleration_from_its_lengths():
    # Leg 4 creeps at 0.2 mm/s, then speeds up at 10 mm/s^2 for samples 30-40; the other legs
    # move ten times faster and must not count.
    n, dt = 60, T_NS * 1e-9
    t_s = np.arange(n) * dt
    speed = 0.2e-3 + np.clip((np.arange(n) - 30) * dt, 0.0, 10 * dt) * 10e-3
    legs = np.cumsum(np.tile((10 * speed * dt)[:, None], (1, 6)), axis=0)
    legs[:, 3] = np.concatenate([[0.0], np.cumsum(speed[1:] * dt)])
    z = np.zeros((n, 6))
    tr = faults.Truth(t_s * 1e9, t_s, z, z, legs, z, z, z, [])
    v0, a0 = faults.leg_rest_motion(tr, 55, node=4)
    assert abs(v0 - speed.max()) < 1e-12 and abs(a0 - 10e-3) < 1e-9


def test_a_sample_is_on_the_cycle_of_the_sync_it_answered_last_not_on_its_index():
    # A plant that publishes one sample for SYNCs 65 and 66 when it reads them together: that
    # sample answers 66, and every
    # sample after it is a cycle further than its index says.
    cyc, sync_ns, arrival_ns, _ = lockstep_series(120, 0)
    keep = cyc != 65
    tc = faults.truth_cycles(arrival_ns[keep], sync_ns, cyc)
    assert list(tc[64:67]) == [64, 66, 67]
    assert faults.missing_truth(tc, cyc) == 1
    assert faults.missing_truth(faults.truth_cycles(arrival_ns, sync_ns, cyc), cyc) == 0


def test_cycles_to_safe_count_from_the_latching_sync_on_the_syncs_answered():
    cyc, sync_ns, arrival_ns, _ = lockstep_series(120, 0)
    latched = 63
    held = cyc >= 68  # every drive held from the answer to SYNC 68 on
    k0 = faults.reaction_start(arrival_ns, sync_ns, cyc, latched)
    tc = faults.truth_cycles(arrival_ns, sync_ns, cyc)
    assert faults.cycles_to_safe(tc, held, k0, latched) == 5
    # Sample indices from the start's sample (the answer to SYNC 62) would count 6 on every
    # sample, and 5 once SYNCs 66 and 67 share one.
    assert int(np.nonzero(held)[0][0]) - k0 == 6
    keep = cyc != 66
    k0 = faults.reaction_start(arrival_ns[keep], sync_ns, cyc, latched)
    assert int(np.nonzero(held[keep])[0][0]) - k0 == 5
    # On the SYNCs answered it stays 5.
    tc = faults.truth_cycles(arrival_ns[keep], sync_ns, cyc)
    assert faults.cycles_to_safe(tc, held[keep], k0, latched) == 5
    # Never held: nothing to count.
    assert faults.cycles_to_safe(tc, np.zeros(len(tc), dtype=bool), k0, latched) is None


def test_a_sync_late_through_the_bridge_is_still_its_own_cycle():
    # As in catalog case 2: a lockstep SYNC reaches the plant 5.9 ms after its send, past
    # the middle to the next send (the wall period there is about 10 ms). Its sample is still its
    # cycle's, and the excursion still starts at the answer to SYNC L-1. So is one whose arrival
    # the plant computed up to faults.ARRIVAL_EARLY_NS before the send (up to 2.63 ms seen).
    cyc, sync_ns, _, _ = lockstep_series(120, 0)
    arrival_ns = sync_ns + 5_900_000
    assert list(faults.truth_cycles(arrival_ns, sync_ns, cyc)) == list(cyc)
    assert faults.reaction_start(arrival_ns, sync_ns, cyc, 63) == 62
    early_ns = sync_ns - 2_630_000
    assert list(faults.truth_cycles(early_ns, sync_ns, cyc)) == list(cyc)
    assert faults.reaction_start(early_ns, sync_ns, cyc, 63) == 62


def drift_series(truth_moves: bool, seen_moves: bool) -> tuple[np.ndarray, ...]:
    """200 cycles at rest with the law's wobble (+-10 um, a deterministic pattern), where the
    drifting leg's true length ends DRIFT_STEP_M * DRIFT_SYNCS lower (`truth_moves`) and its
    measured length that much higher (`seen_moves`) from the drift's ramp on."""
    cyc = np.arange(200)
    wobble = 10e-6 * np.sin(0.7 * cyc)[:, None] * np.ones((1, 6))
    total = faults.DRIFT_STEP_M * faults.DRIFT_SYNCS
    ramp = np.clip(cyc - faults.AT_SYNC + 1, 0, faults.DRIFT_SYNCS) / faults.DRIFT_SYNCS * total
    legs = 0.5 + wobble.copy()
    seen = 0.5 + wobble.copy()
    i = faults.DRIFT_NODE - 1
    if truth_moves:
        legs[:, i] -= ramp
    if seen_moves:
        seen[:, i] += ramp
    pose = np.zeros((200, 6))
    pose[:, 2] = (legs[:, i] - 0.5) * 0.5  # the origin follows the leg (a stand-in kinematics)
    return cyc, legs, pose, seen


def model_shift() -> np.ndarray:
    """The stand-in kinematics' answer to the drift: z down by half of it."""
    return np.array([0.0, 0.0, -0.5 * faults.DRIFT_STEP_M * faults.DRIFT_SYNCS, 0.0, 0.0, 0.0])


def test_a_drift_the_law_follows_moves_the_true_leg_and_not_the_measured_one():
    cyc, legs, pose, seen = drift_series(truth_moves=True, seen_moves=False)
    d = faults.drift_effect(faults.DRIFT_NODE, legs, pose, cyc, seen, cyc, model_shift())
    total = faults.DRIFT_STEP_M * faults.DRIFT_SYNCS
    assert d is not None
    # The wobble's mean over a 25-cycle window is at most 10 um / (25 sin(0.35)) = 1.2 um, so
    # the windows' means differ from the drift by at most 2.4 um; each range is under 20 um.
    assert abs(d["truth_m"] + total) < 2.4e-6 < d["truth_tol_m"] <= 40e-6
    assert abs(d["seen_m"]) < 2.4e-6 and abs(d["others_m"]) < 2.4e-6
    assert abs(d["origin_m"] - total * 0.5) < 1.2e-6
    assert abs(d["pose_off"]) <= d["pose_tol"]
    r = faults.Result(faults.case("16"))
    r.drift = d
    faults._check(r)
    assert [p for p in r.problems if "summary" not in p] == []  # no processes ran here


def test_the_drift_check_fails_where_the_law_did_not_follow_or_saw_the_drift():
    # A rig that caught the drift and held the true leg (or a measurement that shows the drift:
    # a controller reading another field) must not pass case 16, and a platform that did not
    # go where the kinematics put the drifted lengths fails it too.
    for truth_moves, seen_moves in ((False, False), (False, True)):
        cyc, legs, pose, seen = drift_series(truth_moves, seen_moves)
        r = faults.Result(faults.case("16"))
        r.drift = faults.drift_effect(faults.DRIFT_NODE, legs, pose, cyc, seen, cyc, model_shift())
        faults._check(r)
        assert any("true length changed" in p for p in r.problems), r.problems
        assert any("measured length" in p for p in r.problems) == seen_moves, r.problems
        assert any("forward kinematics" in p for p in r.problems), r.problems
    # Too short a run measures nothing, and says so.
    cyc, legs, pose, seen = drift_series(True, False)
    r = faults.Result(faults.case("16"))
    r.drift = faults.drift_effect(
        faults.DRIFT_NODE, legs[:120], pose[:120], cyc[:120], seen, cyc, model_shift()
    )
    faults._check(r)
    assert any("too few cycles" in p for p in r.problems)
