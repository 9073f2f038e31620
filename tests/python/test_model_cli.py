"""The stewart-model command, checked against independent numpy computations of the geometry
and against the parameter file read with tomllib (not through the C++ loader)."""

from __future__ import annotations

import json
import tomllib

import numpy as np
import pytest
from stewart_hil import model

HOME = [0.0, 0.0, 0.395, 0.0, 0.0, 0.0]
POSES = [
    HOME,
    [0.03, -0.02, 0.41, 0.05, -0.04, 0.08],
    [-0.035, 0.025, 0.37, -0.08, 0.06, -0.05],
    [0.01, 0.03, 0.43, 0.09, 0.02, 0.1],
]


def rot(theta) -> np.ndarray:
    a, b, g = theta
    rx = np.array([[1, 0, 0], [0, np.cos(a), -np.sin(a)], [0, np.sin(a), np.cos(a)]])
    ry = np.array([[np.cos(b), 0, np.sin(b)], [0, 1, 0], [-np.sin(b), 0, np.cos(b)]])
    rz = np.array([[np.cos(g), -np.sin(g), 0], [np.sin(g), np.cos(g), 0], [0, 0, 1]])
    return rx @ ry @ rz


def legs(p: dict, pose) -> tuple[np.ndarray, np.ndarray]:
    """Independent IK: leg lengths and H from a_i, b_i."""
    R = rot(pose[3:])
    ra = (R @ p["a"].T).T
    lv = np.asarray(pose[:3]) + ra - p["b"]
    L = np.linalg.norm(lv, axis=1)
    s = lv / L[:, None]
    H = np.vstack([s.T, np.cross(ra, s).T])
    return L, H


def potential(p: dict, pos: np.ndarray, R: np.ndarray) -> float:
    """Gravitational potential of the 13 bodies from their COG heights [J]."""
    V = p["m_p"] * p["g"] * (pos + R @ p["r_p"])[2]
    for a, b in zip(p["a"], p["b"], strict=True):
        A = pos + R @ a
        s = (A - b) / np.linalg.norm(A - b)
        V += p["g"] * (p["m_d"] * (b + p["r_d"] * s)[2] + p["m_u"] * (A - p["r_u"] * s)[2])
    return float(V)


def test_params_match_the_parameter_file(paper_toml):
    p = model.params()
    t = tomllib.loads(paper_toml.read_text())
    assert p["a"].shape == (6, 3) and p["b"].shape == (6, 3)
    np.testing.assert_array_equal(p["a"], t["geometry"]["a_m"])
    np.testing.assert_array_equal(p["b"], t["geometry"]["b_m"])
    assert p["m_p"] == t["platform"]["mass_kg"] == 40.0
    np.testing.assert_array_equal(p["r_p"], t["platform"]["cog_m"])
    np.testing.assert_array_equal(p["I_p"], t["platform"]["inertia_kg_m2"])
    assert p["m_d"] == t["leg"]["lower_mass_kg"] and p["m_u"] == t["leg"]["upper_mass_kg"]
    assert p["r_d"] == t["leg"]["lower_cog_from_base_m"]
    assert p["r_u"] == t["leg"]["upper_cog_from_top_m"]
    assert p["I_d"] == t["leg"]["lower_inertia_kg_m2"]
    assert p["I_u"] == t["leg"]["upper_inertia_kg_m2"]
    assert p["c_p"] == t["friction"]["prismatic_N_s_per_m"]
    assert p["c_s"] == t["friction"]["joint_N_m_s_per_rad"]
    assert p["g"] == t["environment"]["gravity_m_s2"]
    assert all(np.linalg.eigvalsh(p["I_p"]) > 0)


@pytest.mark.parametrize("pose", POSES)
def test_ik_matches_an_independent_computation(pose):
    p = model.params()
    out = model.ik(pose)
    L, H = legs(p, pose)
    np.testing.assert_allclose(out["L"], L, rtol=0, atol=1e-14)
    np.testing.assert_allclose(out["H"], H, rtol=0, atol=1e-14)


def test_home_leg_lengths_are_the_designs():
    L = model.ik(HOME)["L"]
    np.testing.assert_allclose(L, [0.6124, 0.4659, 0.4207, 0.7662, 0.5371, 0.4940], atol=0.5e-4)


@pytest.mark.parametrize("pose", POSES)
def test_fk_round_trip_through_the_command(pose):
    L = model.ik(pose)["L"]
    out = model.query(["fk", "--lengths", *map(repr, L.tolist())])
    assert out["converged"] is True
    assert out["residual"] <= 1e-12
    assert 0 <= out["iterations"] <= 10
    np.testing.assert_allclose(out["pose"], pose, rtol=0, atol=1e-10)


def test_fk_refuses_unreachable_lengths_without_a_pose(run_model):
    r = run_model("fk", "--lengths", *["0.05"] * 6)
    assert r.returncode == 1
    out = json.loads(r.stdout)
    assert out["converged"] is False
    assert "pose" not in out
    assert "forward kinematics failed" in r.stderr


@pytest.mark.parametrize("pose", POSES[1:])
def test_dynamics_is_consistent(pose):
    twist = [0.05, -0.03, 0.04, 0.2, -0.1, 0.15]
    d = model.query(["dynamics", "--pose", *map(repr, pose), "--twist", *map(repr, twist)])
    J, H, A = d["J"], d["H"], d["A"]
    np.testing.assert_allclose(J, J.T, atol=1e-12 * np.abs(J).max())
    assert np.all(np.linalg.eigvalsh(J) > 0)
    Hinv = np.linalg.inv(H)
    np.testing.assert_allclose(A, Hinv @ J @ Hinv.T, rtol=1e-9, atol=1e-9 * np.abs(A).max())
    np.testing.assert_allclose(d["Ldot"], H.T @ twist, atol=1e-14)
    np.testing.assert_allclose(d["kinetic"], 0.5 * np.dot(twist, J @ twist), rtol=1e-12)


@pytest.mark.parametrize("pose", POSES)
def test_statics_matches_virtual_work(pose):
    p = model.params()
    f = model.statics(pose)["f"]
    _, H = legs(p, pose)
    pos, R = np.asarray(pose[:3]), rot(pose[3:])
    h = 1e-6
    grad = np.zeros(6)
    for j in range(6):
        if j < 3:
            e = np.zeros(3)
            e[j] = h
            grad[j] = (potential(p, pos + e, R) - potential(p, pos - e, R)) / (2 * h)
        else:
            k = np.zeros(3)
            k[j - 3] = 1.0
            K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
            # exp(+-h K) by Rodrigues' formula
            Rp = (np.eye(3) + np.sin(h) * K + (1 - np.cos(h)) * K @ K) @ R
            Rm = (np.eye(3) - np.sin(h) * K + (1 - np.cos(h)) * K @ K) @ R
            grad[j] = (potential(p, pos, Rp) - potential(p, pos, Rm)) / (2 * h)
    # Rounding of the central difference: eps |V| / h ~ 2e-16 * 250 J / 1e-6 m ~ 5e-8 N.
    np.testing.assert_allclose(H @ f, grad, rtol=0, atol=1e-6)


def test_simulate_csv_layout_and_spring_energy():
    dt, T = 1e-4, 0.2
    out = model.simulate(
        HOME,
        [0.01, -0.005, 0.008, 0.02, -0.01, 0.015],
        [0.0] * 6,
        T,
        dt,
        stiffness_n_per_m=2e4,
        gravity_m_s2=0.0,
        frictionless=True,
    )
    names = ["t", "x", "y", "z", "alpha", "beta", "gamma", "vx", "vy", "vz", "wx", "wy", "wz"]
    names += [f"L{i}" for i in range(1, 7)] + [f"Ldot{i}" for i in range(1, 7)]
    assert list(out) == [*names, "kinetic", "potential"]
    assert len(out["t"]) == round(T / dt) + 1
    np.testing.assert_allclose(np.diff(out["t"]), dt, rtol=1e-6)
    L = np.column_stack([out[f"L{i}"] for i in range(1, 7)])
    E = out["kinetic"] + 0.5 * 2e4 * ((L - L[0]) ** 2).sum(axis=1)
    assert np.all(out["potential"] == 0.0)  # gravity overridden to 0
    assert np.max(np.abs(E - E[0])) / E[0] < 1e-8
    assert np.max(np.abs(L - L[0])) > 1e-5  # the springs really moved


def test_simulate_with_holding_forces_and_friction_loses_energy():
    f = model.statics(HOME)["f"]
    out = model.simulate(HOME, [0.0, 0.0, 0.0, 0.3, 0.0, 0.0], f, 0.05, 1e-4)
    L = np.column_stack([out[f"L{i}"] for i in range(1, 7)])
    E = out["kinetic"] + out["potential"] - L @ f
    assert E[-1] < E[0]  # friction dissipates, constant forces are conservative


@pytest.mark.parametrize(
    "args, message",
    [
        (["ik", "--pose", "1", "2"], "--pose: At least 6 required but received 2"),
        (["ik", "--pose", "0", "0", "x", "0", "0", "0"], "expects a finite number, got 'x'"),
        (["ik"], "--pose is required"),
        (["jump"], "not expected: jump"),
        (["statics", "--pose", *["0"] * 6, "--bogus"], "not expected: --bogus"),
        (
            ["simulate", "--pose", *["0"] * 6, "--twist", *["0"] * 6, "--forces", *["0"] * 6],
            "--duration",
        ),
        ([], "missing COMMAND"),
    ],
)
def test_bad_arguments_get_one_line_and_exit_2(run_model, args, message):
    r = run_model(*args)
    assert r.returncode == 2
    assert r.stdout == ""
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1, r.stderr
    assert message in lines[0]
    assert lines[0].startswith("stewart-model: error:")


def test_broken_parameter_file_is_refused_with_key_value_reason(run_model, tmp_path, paper_toml):
    bad = tmp_path / "bad.toml"
    bad.write_text(paper_toml.read_text().replace("mass_kg = 40.0", "mass_kg = -40.0"))
    r = run_model("--params", str(bad), "params")
    assert r.returncode == 2
    line = r.stderr.strip()
    assert str(bad) in line and "platform.mass_kg = -40" in line and "must be" in line
    r = run_model("--params", str(tmp_path / "absent.toml"), "params")
    assert r.returncode == 2
    assert "absent.toml" in r.stderr and "no such file" in r.stderr


def test_rig_prints_the_parsed_schema(run_model):
    r = run_model("rig")
    assert r.returncode == 0, r.stderr
    rig = json.loads(r.stdout)
    assert rig["control"]["rate_hz"] == 500.0
    assert rig["drive"]["max_force_N"] == 1500.0
    assert rig["bus"]["kind"] == "classic"
    assert len(rig["legs"]["zero_length_m"]) == 6


def test_a_repeated_question_is_answered_without_running_the_model_again(
    tmp_path, paper_toml, monkeypatch
):
    import subprocess as sp

    calls: list[list[str]] = []
    real = sp.run

    def counting(cmd, *a, **k):
        calls.append(list(cmd))
        return real(cmd, *a, **k)

    monkeypatch.setattr(model.subprocess, "run", counting)
    params_file = tmp_path / "p.toml"
    params_file.write_text(paper_toml.read_text())
    first = model.params(params_file)
    again = model.params(params_file)
    assert len(calls) == 1
    np.testing.assert_array_equal(first["a"], again["a"])
    # Other contents under the same name are a new question.
    params_file.write_text(paper_toml.read_text().replace("mass_kg = 40.0", "mass_kg = 41.0"))
    assert model.params(params_file)["m_p"] == 41.0 and len(calls) == 2
    # A refusal is never remembered: the next call asks (and is refused) again.
    params_file.write_text(paper_toml.read_text().replace("mass_kg = 40.0", "mass_kg = -1.0"))
    for n in (3, 4):
        with pytest.raises(model.ModelCommandError, match="platform.mass_kg"):
            model.params(params_file)
        assert len(calls) == n
