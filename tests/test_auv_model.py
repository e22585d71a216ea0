"""AUV rigid-body model, kinematics helpers and parameter sets (cpf_vehicle.auv_model/_params)."""
from __future__ import annotations

import math

import numpy as np
import pytest
from numpy.testing import assert_allclose
from scipy.integrate import quad

from cpf_coordination.config import ConfigError
from cpf_vehicle.agent import rk4_step
from cpf_vehicle.auv_model import (
    auv_rhs,
    energy,
    initial_state,
    normalize_quaternion,
    quat_derivative,
    quat_multiply,
    quat_to_rot,
    quat_to_rpy,
    rot_to_quat,
    rotvec_to_rot,
    rpy_to_quat,
    skew,
)
from cpf_vehicle.auv_params import (
    PARAMS_DIR,
    builtin_vehicles,
    ellipsoid_added_mass,
    lamb_integrals,
    lamb_prolate,
    load_vehicle,
)

RNG = np.random.default_rng(7)


def simulate(x0, params, dt, t_final, tau=(0.0, 0.0, 0.0), current=None):
    x, out = np.array(x0, float), [np.array(x0, float)]
    for k in range(int(round(t_final / dt))):
        x = normalize_quaternion(rk4_step(lambda t, s: auv_rhs(t, s, tau, params, current),
                                          k * dt, x, dt))
        out.append(x)
    return np.array(out)


# -- kinematics -------------------------------------------------------------------------------
def test_quaternion_rotation_roundtrip_and_composition():
    for _ in range(20):
        q = RNG.normal(size=4)
        q /= np.linalg.norm(q)
        R = quat_to_rot(q)
        assert_allclose(R.T @ R, np.eye(3), atol=1e-14)
        assert_allclose(np.linalg.det(R), 1.0, atol=1e-14)
        q2 = rot_to_quat(R)
        assert_allclose(q2, q * np.sign(q[0]), atol=1e-12)
        p = RNG.normal(size=4)
        p /= np.linalg.norm(p)
        assert_allclose(quat_to_rot(quat_multiply(q, p)), R @ quat_to_rot(p), atol=1e-13)


def test_rpy_convention_is_zyx():
    roll, pitch, yaw = 0.3, -0.4, 1.2
    c, s = math.cos, math.sin
    Rx = np.array([[1, 0, 0], [0, c(roll), -s(roll)], [0, s(roll), c(roll)]])
    Ry = np.array([[c(pitch), 0, s(pitch)], [0, 1, 0], [-s(pitch), 0, c(pitch)]])
    Rz = np.array([[c(yaw), -s(yaw), 0], [s(yaw), c(yaw), 0], [0, 0, 1]])
    assert_allclose(quat_to_rot(rpy_to_quat(roll, pitch, yaw)), Rz @ Ry @ Rx, atol=1e-14)
    assert_allclose(quat_to_rpy(rpy_to_quat(roll, pitch, yaw)), [roll, pitch, yaw], atol=1e-13)


def test_quaternion_derivative_gives_R_dot_equal_R_S_omega():
    q = rpy_to_quat(0.2, 0.5, -1.0)
    w = np.array([0.3, -0.7, 0.4])
    h = 1e-6
    qd = quat_derivative(q, w)
    R_dot = (quat_to_rot(q + h * qd) - quat_to_rot(q - h * qd)) / (2 * h)
    assert_allclose(R_dot, quat_to_rot(q) @ skew(w), atol=1e-8)
    assert_allclose(skew(w) @ np.array([1.0, 2.0, 3.0]), np.cross(w, [1.0, 2.0, 3.0]))
    th = np.linalg.norm(w)
    q_w = np.r_[math.cos(th / 2), math.sin(th / 2) * w / th]
    assert_allclose(rotvec_to_rot(w), quat_to_rot(q_w), atol=1e-14)


# -- the equations of motion --------------------------------------------------------------------
def reference_rhs(x, tau, P, current=(0.0, 0.0, 0.0)):
    """(22)-(23) with numpy matrices, written independently of the float implementation."""
    q, v, w = x[3:7] / np.linalg.norm(x[3:7]), x[7:10], x[10:13]   # position enters no force
    R = quat_to_rot(q)
    current = np.asarray(current, dtype=float)
    vr = v - R.T @ current
    M, J = np.diag(P.M), np.diag(P.J)
    nu = np.r_[vr, w]
    damp = -(P.lin_damp + P.quad_damp * np.abs(nu)) * nu
    gb = R.T @ np.array([0.0, 0.0, 1.0])
    rB = np.array([0.0, 0.0, P.cb_height])
    fv = damp[:3] + (P.buoyancy - P.weight) * gb
    fw = damp[3:] + np.cross(rB, P.buoyancy * gb)
    vr_dot = np.linalg.solve(M, -skew(w) @ M @ vr + fv + np.array([tau[0], 0, 0]))
    w_dot = np.linalg.solve(J, -skew(vr) @ M @ vr - skew(w) @ J @ w + fw
                            + np.array([0, tau[1], tau[2]]))
    v_dot = vr_dot - skew(w) @ R.T @ current
    return np.r_[R @ v, quat_derivative(q, w), v_dot, w_dot]


@pytest.mark.parametrize("name", ["sirene", "remus100"])
def test_rhs_matches_matrix_form_of_eq_23(name):
    P = load_vehicle(name)
    for _ in range(5):
        x = initial_state(RNG.normal(size=3), RNG.normal(size=3), RNG.normal(size=3),
                          RNG.normal(size=3))
        tau = RNG.normal(size=3) * P.tau_max
        cur = RNG.normal(size=3) * 0.5
        assert_allclose(auv_rhs(0.0, x, tau, P), reference_rhs(x, tau, P), rtol=1e-12, atol=1e-12)
        assert_allclose(auv_rhs(0.0, x, tau, P, cur), reference_rhs(x, tau, P, cur),
                        rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("name", ["sirene", "remus100"])
def test_energy_conserved_without_damping_restoring_and_input(name):
    P = load_vehicle(name).conservative()
    x0 = initial_state((1.0, 2.0, 3.0), (0.1, -0.2, 0.3), (1.0, 0.3, -0.2), (0.2, -0.1, 0.3))
    E0 = energy(x0, P)
    assert_allclose(E0, 0.5 * x0[7:10] @ (P.M * x0[7:10]) + 0.5 * x0[10:13] @ (P.J * x0[10:13]))
    xs = simulate(x0, P, dt=0.01, t_final=100.0)
    E = np.array([energy(x, P) for x in xs])
    assert_allclose(E, E0, rtol=1e-6)
    # the motion is not trivial: the rates change (Munk moment, gyroscopic coupling)
    assert np.abs(xs[:, 10:13] - x0[10:13]).max() > 0.05
    for x in xs[::1000]:
        R = quat_to_rot(x[3:7])
        assert_allclose(R.T @ R, np.eye(3), atol=1e-9)
        assert_allclose(np.linalg.norm(x[3:7]), 1.0, atol=1e-12)


def test_damping_dissipates_energy():
    P = load_vehicle("sirene").replace(weight=0.0, buoyancy=0.0)
    xs = simulate(initial_state((0, 0, 0), (0, 0, 0), (1.0, 0.3, -0.2), (0.2, -0.1, 0.3)),
                  P, dt=0.05, t_final=20.0)
    E = np.array([energy(x, P) for x in xs])
    assert np.all(np.diff(E) < 0)


def test_neutral_vehicle_released_with_roll_and_pitch_returns_to_level():
    P = load_vehicle("sirene")
    assert P.weight == pytest.approx(P.buoyancy)
    xs = simulate(initial_state((0, 0, 0), (0.4, -0.3, 0.5)), P, dt=0.05, t_final=300.0)
    rpy = np.array([quat_to_rpy(x[3:7]) for x in xs])
    assert np.abs(rpy[0, :2]).min() > 0.25
    assert_allclose(rpy[-1, :2], 0.0, atol=5e-3)           # level again
    assert_allclose(xs[-1, 10:13], 0.0, atol=1e-3)          # at rest
    assert_allclose(xs[:, 0:3], 0.0, atol=1e-9)            # no net force: it stays in place
    # restoring moment has the right sign: the first roll/pitch acceleration opposes the tilt
    d = auv_rhs(0.0, xs[0], (0, 0, 0), P)
    assert d[10] < 0 < d[11]


def test_buoyant_vehicle_rises_and_levels():
    P = load_vehicle("remus100")
    assert P.buoyancy > P.weight
    xs = simulate(initial_state((0, 0, 0), (0.3, 0.2, 0.0)), P, dt=0.02, t_final=60.0)
    rpy = np.array([quat_to_rpy(x[3:7]) for x in xs])
    assert_allclose(rpy[-1, :2], 0.0, atol=5e-3)
    assert xs[-1, 2] > 5.0                                  # z up: it floats up
    # terminal heave speed: (B - W) = (Z_w + Z_ww |w|) w
    w = xs[-1, 9]
    assert_allclose((P.lin_damp[2] + P.quad_damp[2] * abs(w)) * w, P.buoyancy - P.weight,
                    rtol=1e-3)


def test_vehicle_at_rest_in_the_water_drifts_with_the_current():
    P = load_vehicle("sirene")
    cur = np.array([0.3, -0.2, 0.05])
    q0 = rpy_to_quat(0.0, 0.0, 0.7)
    x0 = np.r_[0.0, 0.0, 0.0, q0, quat_to_rot(q0).T @ cur, 0.0, 0.0, 0.0]
    xs = simulate(x0, P, dt=0.05, t_final=50.0, current=cur)
    assert_allclose(xs[-1, 0:3], 50.0 * cur, rtol=1e-9)
    assert_allclose(xs[-1, 3:7], q0, atol=1e-12)


# -- Lamb's added mass ----------------------------------------------------------------------
@pytest.mark.parametrize("ratio", [1.05, 1.5, 2.0, 3.1528, 5.0, 10.0])
def test_lamb_prolate_closed_form_equals_triaxial_elliprd(ratio):
    a, b, rho = 2.1, 2.1 / ratio, 1025.0
    k1, k2, kp = lamb_prolate(a, b)
    al, be, ga = lamb_integrals(a, b, b)
    assert_allclose(al + be + ga, 2.0, rtol=1e-13)
    assert_allclose(be, ga, rtol=1e-13)
    assert_allclose([k1, k2], [al / (2 - al), be / (2 - be)], rtol=1e-10)
    trans, rot = ellipsoid_added_mass(a, b, b, rho)
    mf = rho * 4 / 3 * math.pi * a * b * b
    If = mf * (a * a + b * b) / 5
    assert_allclose(trans, [k1 * mf, k2 * mf, k2 * mf], rtol=1e-9)
    assert_allclose(rot, [0.0, kp * If, kp * If], rtol=1e-8, atol=1e-9 * If)


def test_lamb_sphere_limit():
    al, be, ga = lamb_integrals(1.0, 1.0, 1.0)
    assert_allclose([al, be, ga], [2 / 3] * 3, rtol=1e-14)
    trans, rot = ellipsoid_added_mass(1.0, 1.0, 1.0, 1000.0)
    assert_allclose(trans / (1000.0 * 4 / 3 * math.pi), 0.5, rtol=1e-13)
    assert_allclose(rot, 0.0, atol=1e-12)
    k1, k2, kp = lamb_prolate(1.0, 1.0 - 1e-5)
    assert_allclose([k1, k2, kp], [0.5, 0.5, 0.0], atol=1e-4)


def test_lamb_table_values():
    # Lamb, Hydrodynamics (6th ed.), §373 table of k1, k2, k' for prolate spheroids
    for ratio, expected in ((2.0, (0.210, 0.704, 0.240)), (2.99, (0.122, 0.803, 0.465)),
                            (4.99, (0.059, 0.895, 0.701)), (9.97, (0.021, 0.960, 0.883))):
        assert_allclose(lamb_prolate(ratio, 1.0), expected, atol=2.5e-3)


def test_triaxial_integrals_against_quadrature():
    a, b, c = 2.0, 0.9, 0.5

    def integral(s2):
        def f(lam):
            return 1.0 / ((s2 + lam) * math.sqrt((a * a + lam) * (b * b + lam) * (c * c + lam)))
        return a * b * c * quad(f, 0.0, np.inf, limit=200)[0]

    assert_allclose(lamb_integrals(a, b, c), [integral(a * a), integral(b * b), integral(c * c)],
                    rtol=1e-8)
    trans, rot = ellipsoid_added_mass(a, b, c, 1.0)
    assert np.all(trans > 0) and np.all(rot > 0)
    # the flat direction (c) has the largest translational added mass
    assert trans[2] > trans[1] > trans[0]


def test_crossflow_integrals_used_for_the_spheroid_damping():
    a, b = 2.1, 0.666

    def R(x):
        return b * math.sqrt(max(0.0, 1 - x * x / (a * a)))

    assert_allclose(quad(lambda x: 2 * R(x), -a, a)[0], math.pi * a * b, rtol=1e-7)
    assert_allclose(quad(lambda x: 2 * R(x) * abs(x) ** 3, -a, a)[0], 8 * a ** 4 * b / 15,
                    rtol=1e-7)
    assert_allclose(quad(lambda x: R(x) ** 4, -a, a)[0], 16 * a * b ** 4 / 15, rtol=1e-9)


# -- parameter sets ---------------------------------------------------------------------------
def test_builtin_vehicles_load():
    assert set(builtin_vehicles()) >= {"sirene", "remus100"}
    s = load_vehicle("sirene")
    assert s.mass == 4000.0
    assert_allclose(s.buoyancy, s.weight, rtol=1e-12)            # neutral
    D = 2 * math.sqrt(3 * (4000 / 1025) / (4 * math.pi * 2.1))
    assert_allclose(D, 1.332, atol=1e-3)
    b = D / 2
    assert_allclose(s.inertia, [0.4 * 4000 * b ** 2] + [0.2 * 4000 * (2.1 ** 2 + b ** 2)] * 2)
    k1, k2, kp = lamb_prolate(2.1, D / 2)
    assert_allclose(s.added_mass, np.array([k1, k2, k2]) * 4000.0, rtol=1e-9)
    assert s.cb_height == 0.1 and s.added_inertia[0] == 0.0
    assert np.all(s.lin_damp > 0) and np.all(s.quad_damp > 0)
    r = load_vehicle("remus100")
    assert_allclose([r.mass, r.weight, r.buoyancy, r.cb_height], [30.48, 299.0, 306.0, 0.0196])
    assert_allclose(r.added_mass, [0.93, 35.5, 35.5])
    assert_allclose(r.added_inertia, [0.0704, 4.88, 4.88])
    assert_allclose(r.quad_damp, [1.62, 131.0, 131.0, 0.13, 188.0, 94.0])
    assert_allclose(r.M, r.mass + r.added_mass)
    assert_allclose(r.J, r.inertia + r.added_inertia)
    assert r.M.flags.writeable is False


def test_vehicle_file_errors_name_file_and_key(tmp_path):
    text = (PARAMS_DIR / "remus100.yaml").read_text()
    bad = tmp_path / "bad.yaml"
    bad.write_text(text.replace("X_uu: -1.62", "X_uu: 1.62"))
    with pytest.raises(ConfigError) as exc:
        load_vehicle(str(bad))
    assert exc.value.key == "quadratic_damping.X_uu" and str(bad) in str(exc.value)
    bad.write_text(text.replace("  N_rdot: -4.88", "  N_rdot: -4.88\n  Y_rdot: 1.93"))
    with pytest.raises(ConfigError) as exc:
        load_vehicle(str(bad))
    assert exc.value.key == "added_mass.Y_rdot"
    stext = (PARAMS_DIR / "sirene.yaml").read_text()
    bad.write_text(stext.replace("cd_axial: 0.05", "cd_axial: -0.05"))
    with pytest.raises(ConfigError) as exc:
        load_vehicle(str(bad))
    assert exc.value.key == "drag.cd_axial"
    with pytest.raises(ConfigError) as exc:
        load_vehicle("no_such_vehicle")
    assert exc.value.key == "vehicle"
    # a file path relative to a base folder
    (tmp_path / "mine.yaml").write_text(stext)
    assert load_vehicle("mine.yaml", base_dir=tmp_path).name == "sirene"
