"""Rigid-body AUV model of the paper, eqs. (22)-(23), as pure functions (python-control style).

Conventions (one place, used by every AUV module)
-------------------------------------------------
* Inertial frame {I}: x, y horizontal, **z up** (ENU-like, as ROS REP-103/105 expects of
  nav_msgs/Odometry). Gravity acts along -z. The paper's paths climb with z = d gamma.
* Body frame {B}: origin at the centre of gravity (CG, = centre of mass, as in the paper),
  x forward, y to port (left), **z up** (FLU, REP-103). Roll p about x, pitch q about y
  (positive q pitches the nose *down* in FLU), yaw r about z (positive r turns to port).
* Centre of buoyancy (CB) at r_B = (0, 0, +z_B) in {B}: z_B > 0 is "CB above CG" (the brief's
  (0, 0, -z_B) is the same point written in a z-down body frame).
* Attitude: unit quaternion q = (w, x, y, z), body -> inertial (R(q) maps body vectors to
  inertial ones). Roll-pitch-yaw helpers use the ZYX convention R = Rz(yaw) Ry(pitch) Rx(roll).

State (13) ``x = [p (3, inertial), q (4), v (3, body linear, over ground), omega (3, body)]``.
Input ``u = (tau_u, tau_q, tau_r)``: surge force (N) along x_B, pitch and yaw torques (N m).

Equations (constant, irrotational inertial current v_c; v_r = v - R^T v_c the velocity through
the water)::

    p'     = R v                       (= R v_r + v_c)
    q'     = 1/2 q (x) (0, omega)      (R' = R S(omega))
    M v_r' = -S(omega) M v_r + f_v(v_r, R) + e1 tau_u
    J w'   = -S(v_r) M v_r - S(omega) J omega + f_w(v_r, omega, R) + [e2 e3] (tau_q, tau_r)
    v'     = v_r' - S(omega) R^T v_c   (since d/dt R^T v_c = -S(omega) R^T v_c)

This is (23) written in relative velocity (Fossen, Handbook of Marine Craft Hydrodynamics and
Motion Control, 2011, Property 8.1 with the linear-velocity-independent rigid-body Coriolis
parametrisation): with the CG at the body origin, m (v' + omega x v) = m (v_r' + omega x v_r)
for a constant irrotational current, so the whole of (23) holds in v_r. Without current,
v_r = v and this is exactly (23). M = diag(m - X_udot, m - Y_vdot, m - Z_wdot) and
J = diag(I_xx - K_pdot, I_yy - M_qdot, I_zz - N_rdot) are diagonal (the structure of (23): the
off-diagonal added-mass couplings of a real hull are not represented). -S(v_r) M v_r is the
Munk moment (it vanishes for M = m I).

Remaining forces: diagonal linear plus quadratic damping on (v_r, omega),
    f_i = -(d_lin_i + d_quad_i |nu_i|) nu_i,
and the restoring forces: weight W at the CG along -z_I, buoyancy B at the CB along +z_I. With
g_b = R^T e3 (the inertial "up" in body axes),
    f_v += (B - W) g_b,      f_w += r_B x (B g_b) = B z_B (-g_b,y, g_b,x, 0),
so roll and pitch are passively stable for z_B > 0 and the net buoyancy B - W (if any) pushes
the vehicle up. Roll is unactuated.

The right-hand side is written on Python floats (not numpy small-array operations): one
closed-loop evaluation must cost well under 0.5 ms (see benchmarks/bench_auv.py).
"""
from __future__ import annotations

import math
from typing import Sequence

import numpy as np

# State layout of the rigid body (the agent appends gamma, gamma_dot).
P, Q, V, W = slice(0, 3), slice(3, 7), slice(7, 10), slice(10, 13)
N_STATE = 13
N_INPUT = 3


# -- kinematics helpers (independent of the vehicle) ------------------------------------------
def skew(w: Sequence[float]) -> np.ndarray:
    """S(w), the skew-symmetric matrix with S(w) y = w x y."""
    return np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])


def quat_multiply(a: Sequence[float], b: Sequence[float]) -> np.ndarray:
    """Hamilton product a (x) b of quaternions (w, x, y, z)."""
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return np.array([aw * bw - ax * bx - ay * by - az * bz,
                     aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx,
                     aw * bz + ax * by - ay * bx + az * bw])


def quat_derivative(q: Sequence[float], omega: Sequence[float]) -> np.ndarray:
    """q' = 1/2 q (x) (0, omega) for a body angular velocity omega (so that R' = R S(omega))."""
    return 0.5 * quat_multiply(q, (0.0, omega[0], omega[1], omega[2]))


def _rot_floats(qw: float, qx: float, qy: float, qz: float) -> tuple[float, ...]:
    """R(q / |q|) row-major as 9 floats (exactly orthogonal for any non-zero q)."""
    s = 2.0 / (qw * qw + qx * qx + qy * qy + qz * qz)
    xx, yy, zz = s * qx * qx, s * qy * qy, s * qz * qz
    xy, xz, yz = s * qx * qy, s * qx * qz, s * qy * qz
    wx, wy, wz = s * qw * qx, s * qw * qy, s * qw * qz
    return (1.0 - yy - zz, xy - wz, xz + wy,
            xy + wz, 1.0 - xx - zz, yz - wx,
            xz - wy, yz + wx, 1.0 - xx - yy)


def quat_to_rot(q: Sequence[float]) -> np.ndarray:
    """Rotation matrix (body -> inertial) of the quaternion q = (w, x, y, z) (normalised first)."""
    return np.array(_rot_floats(*(float(c) for c in q))).reshape(3, 3)


def rot_to_quat(R: np.ndarray) -> np.ndarray:
    """Unit quaternion (w >= 0) of a rotation matrix (Shepperd's method, numerically robust)."""
    R = np.asarray(R, dtype=float)
    tr = R[0, 0] + R[1, 1] + R[2, 2]
    cands = (tr, R[0, 0], R[1, 1], R[2, 2])
    i = int(np.argmax(cands))
    if i == 0:
        w = 0.5 * math.sqrt(1.0 + tr)
        f = 0.25 / w
        q = (w, (R[2, 1] - R[1, 2]) * f, (R[0, 2] - R[2, 0]) * f, (R[1, 0] - R[0, 1]) * f)
    elif i == 1:
        x = 0.5 * math.sqrt(1.0 + 2.0 * R[0, 0] - tr)
        f = 0.25 / x
        q = ((R[2, 1] - R[1, 2]) * f, x, (R[0, 1] + R[1, 0]) * f, (R[0, 2] + R[2, 0]) * f)
    elif i == 2:
        y = 0.5 * math.sqrt(1.0 + 2.0 * R[1, 1] - tr)
        f = 0.25 / y
        q = ((R[0, 2] - R[2, 0]) * f, (R[0, 1] + R[1, 0]) * f, y, (R[1, 2] + R[2, 1]) * f)
    else:
        z = 0.5 * math.sqrt(1.0 + 2.0 * R[2, 2] - tr)
        f = 0.25 / z
        q = ((R[1, 0] - R[0, 1]) * f, (R[0, 2] + R[2, 0]) * f, (R[1, 2] + R[2, 1]) * f, z)
    q = np.array(q)
    return -q if q[0] < 0 else q


def rpy_to_quat(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """Quaternion of R = Rz(yaw) Ry(pitch) Rx(roll) (ZYX Euler angles, radians)."""
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return np.array([cr * cp * cy + sr * sp * sy,
                     sr * cp * cy - cr * sp * sy,
                     cr * sp * cy + sr * cp * sy,
                     cr * cp * sy - sr * sp * cy])


def quat_to_rpy(q: Sequence[float]) -> np.ndarray:
    """ZYX Euler angles (roll, pitch, yaw) of a quaternion."""
    R = quat_to_rot(q)
    pitch = -math.asin(max(-1.0, min(1.0, R[2, 0])))
    return np.array([math.atan2(R[2, 1], R[2, 2]), pitch, math.atan2(R[1, 0], R[0, 0])])


def rotvec_to_rot(phi: Sequence[float]) -> np.ndarray:
    """exp(S(phi)) (Rodrigues' formula), the rotation by |phi| about phi / |phi|."""
    phi = np.asarray(phi, dtype=float)
    th = float(np.linalg.norm(phi))
    S = skew(phi)
    if th < 1e-8:
        return np.eye(3) + S + 0.5 * S @ S
    return np.eye(3) + (math.sin(th) / th) * S + ((1.0 - math.cos(th)) / th ** 2) * S @ S


def normalize_quaternion(x: np.ndarray) -> np.ndarray:
    """Copy of a state vector with its quaternion block x[3:7] scaled to unit length."""
    y = np.array(x, dtype=float)
    y[Q] /= np.linalg.norm(y[Q])
    return y


# -- the vehicle --------------------------------------------------------------------------------
def rigid_body_accelerations(c, ur: float, vr: float, wr: float, p: float, q: float, r: float,
                             g1: float, g2: float, g3: float) -> tuple[float, ...]:
    """(v_r', omega') without input, from the velocity through the water v_r and omega.

    `c` is `AuvParams.coeffs` (floats, see there); (g1, g2, g3) = R^T e3. Returns six floats
    (u_r', v_r', w_r', p', q', r'). The input enters as u_r' += tau_u / M1,
    q' += tau_q / J2, r' += tau_r / J3 (B = diag(1/m11, 1/J22, 1/J33) of the controller).
    """
    (M1, M2, M3, J1, J2, J3, dl1, dl2, dl3, dl4, dl5, dl6,
     dq1, dq2, dq3, dq4, dq5, dq6, net_up, bzb) = c
    mu, mv, mw = M1 * ur, M2 * vr, M3 * wr
    jp, jq, jr = J1 * p, J2 * q, J3 * r
    # M v_r' = -omega x (M v_r) - D v_r + (B - W) g_b
    du = (-(q * mw - r * mv) - (dl1 + dq1 * abs(ur)) * ur + net_up * g1) / M1
    dv = (-(r * mu - p * mw) - (dl2 + dq2 * abs(vr)) * vr + net_up * g2) / M2
    dw = (-(p * mv - q * mu) - (dl3 + dq3 * abs(wr)) * wr + net_up * g3) / M3
    # J omega' = -v_r x (M v_r) - omega x (J omega) - D omega + B z_B (-g2, g1, 0)
    dp = (-(vr * mw - wr * mv) - (q * jr - r * jq) - (dl4 + dq4 * abs(p)) * p - bzb * g2) / J1
    dq = (-(wr * mu - ur * mw) - (r * jp - p * jr) - (dl5 + dq5 * abs(q)) * q + bzb * g1) / J2
    dr = (-(ur * mv - vr * mu) - (p * jq - q * jp) - (dl6 + dq6 * abs(r)) * r) / J3
    return du, dv, dw, dp, dq, dr


def auv_rhs(t: float, x: Sequence[float], u: Sequence[float], params,
            current: Sequence[float] | None = None) -> np.ndarray:
    """dx/dt of the open-loop vehicle (13 states) for the input u = (tau_u, tau_q, tau_r).

    `params` is an `AuvParams`; `current` an optional constant inertial current (m/s). The
    input is applied as given (clipping to the actuator limits is the controller's business).
    """
    (px, py, pz, qw, qx, qy, qz, u_, v_, w_, p, q, r) = (float(s) for s in x)
    R = _rot_floats(qw, qx, qy, qz)
    return np.array(open_loop_floats(params.coeffs, R, qw, qx, qy, qz, u_, v_, w_, p, q, r,
                                     float(u[0]), float(u[1]), float(u[2]), current))


def open_loop_floats(c, R, qw, qx, qy, qz, u_, v_, w_, p, q, r, tau_u, tau_q, tau_r,
                     current=None, drift=None) -> list[float]:
    """The 13 derivatives as a list of floats (shared by `auv_rhs` and the closed loop).

    `drift`, when given, is the output of `rigid_body_accelerations` already computed for this
    state (the closed loop reuses the controller's one when the controller sees the true state).
    """
    if current is not None:
        cx, cy, cz = current
        # body-frame current R^T v_c
        cbx = R[0] * cx + R[3] * cy + R[6] * cz
        cby = R[1] * cx + R[4] * cy + R[7] * cz
        cbz = R[2] * cx + R[5] * cy + R[8] * cz
        ur, vr, wr = u_ - cbx, v_ - cby, w_ - cbz
        drift = None
    else:
        ur, vr, wr = u_, v_, w_
    if drift is None:
        drift = rigid_body_accelerations(c, ur, vr, wr, p, q, r, R[6], R[7], R[8])
    du, dv, dw, dp, dq, dr = drift
    du += tau_u / c[0]
    dq += tau_q / c[4]
    dr += tau_r / c[5]
    if current is not None:
        # v' = v_r' - omega x (R^T v_c)
        du -= q * cbz - r * cby
        dv -= r * cbx - p * cbz
        dw -= p * cby - q * cbx
    return [R[0] * u_ + R[1] * v_ + R[2] * w_,
            R[3] * u_ + R[4] * v_ + R[5] * w_,
            R[6] * u_ + R[7] * v_ + R[8] * w_,
            0.5 * (-qx * p - qy * q - qz * r),
            0.5 * (qw * p + qy * r - qz * q),
            0.5 * (qw * q + qz * p - qx * r),
            0.5 * (qw * r + qx * q - qy * p),
            du, dv, dw, dp, dq, dr]


def energy(x: Sequence[float], params) -> float:
    """Kinetic energy 1/2 v^T M v + 1/2 omega^T J omega (added mass included)."""
    x = np.asarray(x, dtype=float)
    v, w = x[V], x[W]
    return 0.5 * float(v @ (params.M * v)) + 0.5 * float(w @ (params.J * w))


def initial_state(position=(0.0, 0.0, 0.0), rpy=(0.0, 0.0, 0.0), velocity=(0.0, 0.0, 0.0),
                  angular_velocity=(0.0, 0.0, 0.0)) -> np.ndarray:
    """A 13-state vector from position, ZYX roll-pitch-yaw (rad) and body velocities."""
    return np.concatenate([np.asarray(position, float), rpy_to_quat(*rpy),
                           np.asarray(velocity, float), np.asarray(angular_velocity, float)])
