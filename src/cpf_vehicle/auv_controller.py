"""Path-following controller of the AUV (SPEC D7; structure of Aguiar & Hespanha, IEEE TAC 2007).

Pure functions. Frames and signs as in `auv_model` (inertial z up, body FLU).

Error and its dynamics (delta = (delta1, 0, 0), delta1 < 0: the vehicle chases the path point
|delta1| ahead of it; at e = 0, p = p_d + R delta, so |p - p_d| = |delta1|)::

    e  = R^T (p - p_d(gamma)) - delta
    e' = -S(omega) e + Delta xi + (0, v, w) - h gammadot,
    xi = (u, q, r),  h = R^T p_d^gamma,  Delta = [[1, 0, 0], [0, 0, -delta1], [0, delta1, 0]]

Step one (virtual control, smooth saturation sigma(e) = e / sqrt(1 + |e|^2 / e_max^2))::

    alpha = Delta^-1 (-k1 sigma(e) + h gammadot - (0, v, w)),   z = xi - alpha
    V1 = |e|^2 / 2,   V1' = -k1 e^T sigma(e) + e^T Delta z

Step two (xi' = a(x) + B tau, B = diag(1/m11, 1/J22, 1/J33), a the model without input)::

    tau = B^-1 (-a(x) + alpha' - Delta^T e - k2 z)
    V2 = V1 + |z|^2 / 2,   V2' = -k1 e^T sigma(e) - k2 |z|^2 <= 0

(without current, noise and actuator saturation). alpha' is analytic along the motion:

    alpha' = Delta^-1 (-k1 Dsigma(e) e' + h' gammadot + h gammaddot - (0, v', w'))
    Dsigma(e) = I / s - e e^T / (e_max^2 s^3),  s = sqrt(1 + |e|^2 / e_max^2)
    h' = -S(omega) h + R^T p_d^gammagamma gammadot

e' uses the state only; (v', w') are the sway/heave accelerations of the model, which do not
depend on tau (M diagonal, tau enters surge, pitch and yaw only): no circularity.

Path variable (relative degree two, update law of D7 with v_r constant)::

    gammaddot = -k_gamma (gammadot - v_r) + mu e^T h + v_tilde

mu = 0: tracking; mu > 0: gradient, mu e^T h = -mu dV1/dgamma (dV1/dgamma = -e^T h). Sign (D1):
a vehicle lagging its target has (p - p_d) . p_d^gamma < 0, hence e^T h < 0 near e ~ R^T(p - p_d),
and gamma slows down. Default k_gamma = 0: the coordination law (25) already contains
-k2 (gammadot - v_r). Under a rate override gamma' = rate and gammadot' = 0 (the controller
uses gammadot = rate and gammaddot = 0).

The controller's model is the nominal one (no current; it is an unknown disturbance), and it
sees the measured (possibly noisy) state. Actuator limits: tau clipped to +-tau_max;
`ControlOutput.saturated` reports clipping.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from .auv_model import rigid_body_accelerations

UPDATE_LAWS = ("tracking", "gradient")


@dataclass(frozen=True)
class AuvGains:
    delta1: float = -1.0       # m, < 0
    k1: float = 0.3            # 1/s, step one
    e_max: float = 1.5         # m, saturation level of sigma
    k2: float = 1.0            # 1/s, step two
    update_law: str = "tracking"
    mu: float = 0.5            # gradient gain (used only by the gradient law)
    k_gamma: float = 0.0       # 1/s, gammadot -> v_r (0: left to the coordination law (25))

    def __post_init__(self):
        if not self.delta1 < 0:
            raise ValueError(f"delta1 must be < 0 (got {self.delta1})")
        if not (self.k1 > 0 and self.e_max > 0 and self.k2 > 0 and self.k_gamma >= 0
                and self.mu >= 0):
            raise ValueError(f"gains must be positive (got {self})")
        if self.update_law not in UPDATE_LAWS:
            raise ValueError(f"unknown update law {self.update_law!r}")

    @property
    def mu_effective(self) -> float:
        return self.mu if self.update_law == "gradient" else 0.0


@dataclass(frozen=True)
class ControlOutput:
    tau: tuple[float, float, float]           # applied (clipped) surge force, pitch, yaw torque
    tau_raw: tuple[float, float, float]       # before clipping
    saturated: bool
    gamma_ddot: float
    e: tuple[float, float, float]
    z: tuple[float, float, float]
    alpha: tuple[float, float, float]
    alpha_dot: tuple[float, float, float]
    lyapunov: float                           # V2 = |e|^2/2 + |z|^2/2
    drift: tuple[float, ...]                  # model (u', v', w', p', q', r') at tau = 0


def control_law(c, tau_max, g: AuvGains, mu: float, R, px, py, pz, u, v, w, p, q, r, gd,
                pd, pd1, pd2, v_r: float, v_tilde: float, override: bool, drift=None,
                full: bool = False):
    """The control law on Python floats (the closed loop's fast path).

    c: `AuvParams.coeffs`; tau_max: 3 floats; mu: the effective gradient gain (0: tracking);
    R: rotation row-major (9 floats); (px, py, pz), (u, v, w), (p, q, r): the measured
    position and body velocities; gd: the rate gamma moves with (the override rate under an
    override); pd, pd1, pd2: p_d and its first two gamma-derivatives (3 floats each); drift:
    `rigid_body_accelerations` at the measured state if already computed.
    Returns (tau_u, tau_q, tau_r, saturated, gamma_ddot, drift), or a `ControlOutput` if full.
    """
    R11, R12, R13, R21, R22, R23, R31, R32, R33 = R
    d1 = g.delta1
    # e = R^T (p - p_d) - delta
    dx, dy, dz = px - pd[0], py - pd[1], pz - pd[2]
    e1 = R11 * dx + R21 * dy + R31 * dz - d1
    e2 = R12 * dx + R22 * dy + R32 * dz
    e3 = R13 * dx + R23 * dy + R33 * dz
    # h = R^T p_d^gamma, h2 = R^T p_d^gammagamma
    a1, a2, a3 = pd1[0], pd1[1], pd1[2]
    h1 = R11 * a1 + R21 * a2 + R31 * a3
    h2 = R12 * a1 + R22 * a2 + R32 * a3
    h3 = R13 * a1 + R23 * a2 + R33 * a3
    b1, b2, b3 = pd2[0], pd2[1], pd2[2]
    k1_ = R11 * b1 + R21 * b2 + R31 * b3
    k2_ = R12 * b1 + R22 * b2 + R32 * b3
    k3_ = R13 * b1 + R23 * b2 + R33 * b3
    # sigma(e)
    em2 = 1.0 / (g.e_max * g.e_max)
    ee = e1 * e1 + e2 * e2 + e3 * e3
    s = math.sqrt(1.0 + ee * em2)
    inv_s = 1.0 / s
    k1 = g.k1
    # beta = -k1 sigma + h gd - (0, v, w);  alpha = Delta^-1 beta = (beta1, beta3/d1, -beta2/d1)
    be1 = -k1 * e1 * inv_s + h1 * gd
    be2 = -k1 * e2 * inv_s + h2 * gd - v
    be3 = -k1 * e3 * inv_s + h3 * gd - w
    al1, al2, al3 = be1, be3 / d1, -be2 / d1
    z1, z2, z3 = u - al1, q - al2, r - al3
    # gamma dynamics
    if override:
        gdd = 0.0
    else:
        gdd = -g.k_gamma * (gd - v_r) + mu * (e1 * h1 + e2 * h2 + e3 * h3) + v_tilde
    # e' = -omega x e + Delta xi + (0, v, w) - h gd
    ed1 = -(q * e3 - r * e2) + u - h1 * gd
    ed2 = -(r * e1 - p * e3) - d1 * r + v - h2 * gd
    ed3 = -(p * e2 - q * e1) + d1 * q + w - h3 * gd
    # Dsigma e'
    ede = (e1 * ed1 + e2 * ed2 + e3 * ed3) * em2 * inv_s * inv_s * inv_s
    sd1 = ed1 * inv_s - e1 * ede
    sd2 = ed2 * inv_s - e2 * ede
    sd3 = ed3 * inv_s - e3 * ede
    # h' = -omega x h + h2 gd
    hd1 = -(q * h3 - r * h2) + k1_ * gd
    hd2 = -(r * h1 - p * h3) + k2_ * gd
    hd3 = -(p * h2 - q * h1) + k3_ * gd
    if drift is None:
        drift = rigid_body_accelerations(c, u, v, w, p, q, r, R31, R32, R33)
    du0, dv0, dw0, _dp0, dq0, dr0 = drift
    bd1 = -k1 * sd1 + hd1 * gd + h1 * gdd
    bd2 = -k1 * sd2 + hd2 * gd + h2 * gdd - dv0
    bd3 = -k1 * sd3 + hd3 * gd + h3 * gdd - dw0
    ad1, ad2, ad3 = bd1, bd3 / d1, -bd2 / d1
    k2 = g.k2
    # tau = B^-1 (-a + alpha' - Delta^T e - k2 z),  Delta^T e = (e1, d1 e3, -d1 e2)
    tu = c[0] * (-du0 + ad1 - e1 - k2 * z1)
    tq = c[4] * (-dq0 + ad2 - d1 * e3 - k2 * z2)
    tr = c[5] * (-dr0 + ad3 + d1 * e2 - k2 * z3)
    lu, lq, lr = tau_max
    cu = lu if tu > lu else (-lu if tu < -lu else tu)
    cq = lq if tq > lq else (-lq if tq < -lq else tq)
    cr = lr if tr > lr else (-lr if tr < -lr else tr)
    sat = cu != tu or cq != tq or cr != tr
    if not full:
        return cu, cq, cr, sat, gdd, drift
    return ControlOutput(tau=(cu, cq, cr), tau_raw=(tu, tq, tr), saturated=sat, gamma_ddot=gdd,
                         e=(e1, e2, e3), z=(z1, z2, z3), alpha=(al1, al2, al3),
                         alpha_dot=(ad1, ad2, ad3),
                         lyapunov=0.5 * (ee + z1 * z1 + z2 * z2 + z3 * z3), drift=tuple(drift))


def pf_control(params, gains: AuvGains, R, p, v, omega, gamma_dot, path_derivatives,
               v_r: float, v_tilde: float = 0.0, override: bool = False) -> ControlOutput:
    """The D7 control law, structured output (e, z, alpha, alpha', V2, tau, gammaddot).

    R: 3x3 (or 9 floats, row-major); p, v, omega: 3-vectors (what the controller measures);
    path_derivatives: [p_d, p_d^gamma, p_d^gammagamma] at the current gamma; gamma_dot: the
    rate gamma moves with (the override rate under an override).
    """
    Rf = tuple(float(x) for x in (R.ravel() if hasattr(R, "ravel") else R))
    pd, pd1, pd2 = path_derivatives[:3]
    return control_law(params.coeffs, tuple(float(t) for t in params.tau_max), gains,
                gains.mu_effective, Rf, float(p[0]), float(p[1]), float(p[2]),
                float(v[0]), float(v[1]), float(v[2]),
                float(omega[0]), float(omega[1]), float(omega[2]), float(gamma_dot),
                [float(x) for x in pd], [float(x) for x in pd1], [float(x) for x in pd2],
                float(v_r), float(v_tilde), override, None, full=True)
