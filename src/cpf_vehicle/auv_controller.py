"""Path-following controller of the AUV (SPEC D7; structure of Aguiar & Hespanha, IEEE TAC 2007).

Backstepping on e = R^T (p - p_d(gamma)) - delta: step one's virtual control alpha for
xi = (u, q, r), step two's torques tau = (tau_u, tau_q, tau_r), and the gamma'' update law.
Two entry points share the arithmetic: `pf_torques` (floats, for the integrator) and `pf_control`
(a `ControlOutput` with e, z, alpha, alpha', V2). The controller's model is the nominal one (no
current) and it sees the measured state. Derivation: docs/maths.md §D7.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple, Sequence

from .auv_model import _accelerations
from .auv_params import AuvParams, HydroCoeffs
from .paths import PathSample

__all__ = ["UPDATE_LAWS", "AuvGains", "ControlLaw", "ControlOutput", "Measurement",
           "pf_control", "pf_torques"]

UPDATE_LAWS = ("tracking", "gradient")
Triple = tuple[float, float, float]


@dataclass(frozen=True)
class AuvGains:
    """Gains of the D7 controller and its gamma update law (validated)."""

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


class ControlLaw(NamedTuple):
    """The constants of one vehicle's law as floats, built once (`ControlLaw.of`)."""

    coeffs: HydroCoeffs        # the controller's (nominal) model
    tau_max: Triple            # actuator limits (surge N, pitch N m, yaw N m)
    delta1: float
    k1: float
    inv_e_max2: float          # 1 / e_max^2
    k2: float
    k_gamma: float
    mu: float                  # the gradient gain; 0 for the tracking law
    v_r: float

    @classmethod
    def of(cls, params: AuvParams, gains: AuvGains, v_r: float) -> ControlLaw:
        lu, lq, lr = (float(t) for t in params.tau_max)
        return cls(params.coeffs, (lu, lq, lr), gains.delta1, gains.k1,
                   1.0 / (gains.e_max * gains.e_max), gains.k2, gains.k_gamma,
                   gains.mu_effective, float(v_r))


class Measurement(NamedTuple):
    """What the controller sees: R row-major (9 floats), p (inertial), v and omega (body)."""

    R: Sequence[float]
    p: Sequence[float]
    v: Sequence[float]
    omega: Sequence[float]


class ControlOutput(NamedTuple):
    """Everything the D7 law computes at one instant (the diagnostic entry point's result)."""

    tau: Triple                   # applied (clipped) surge force, pitch, yaw torque
    tau_raw: Triple               # before clipping
    saturated: bool
    gamma_ddot: float
    e: Triple
    z: Triple
    alpha: Triple
    alpha_dot: Triple
    lyapunov: float               # V2 = |e|^2/2 + |z|^2/2
    drift: tuple[float, ...]      # model (u', v', w', p', q', r') at tau = 0


def _step_one(law: ControlLaw, m: Measurement, path: PathSample, gd: float, v_tilde: float,
              override: bool):
    """e, h = R^T p_d^gamma, h_gamma = R^T p_d^gammagamma, |e|^2, 1/s, alpha, z, gamma''."""
    _, _, d1, k1, inv_e_max2, _, k_gamma, mu, v_r = law
    (R11, R12, R13, R21, R22, R23, R31, R32, R33), (px, py, pz), (u, v, w), (_, q, r) = m
    (xd, yd, zd), (a1, a2, a3), (b1, b2, b3) = path
    dx, dy, dz = px - xd, py - yd, pz - zd
    e1 = R11 * dx + R21 * dy + R31 * dz - d1
    e2 = R12 * dx + R22 * dy + R32 * dz
    e3 = R13 * dx + R23 * dy + R33 * dz
    h1 = R11 * a1 + R21 * a2 + R31 * a3
    h2 = R12 * a1 + R22 * a2 + R32 * a3
    h3 = R13 * a1 + R23 * a2 + R33 * a3
    hg = (R11 * b1 + R21 * b2 + R31 * b3,
          R12 * b1 + R22 * b2 + R32 * b3,
          R13 * b1 + R23 * b2 + R33 * b3)
    ee = e1 * e1 + e2 * e2 + e3 * e3
    inv_s = 1.0 / math.sqrt(1.0 + ee * inv_e_max2)           # sigma(e) = e / s
    # beta = -k1 sigma + h gd - (0, v, w);  alpha = Delta^-1 beta = (beta1, beta3/d1, -beta2/d1)
    be1 = -k1 * e1 * inv_s + h1 * gd
    be2 = -k1 * e2 * inv_s + h2 * gd - v
    be3 = -k1 * e3 * inv_s + h3 * gd - w
    al1, al2, al3 = be1, be3 / d1, -be2 / d1
    if override:
        gdd = 0.0
    else:
        gdd = -k_gamma * (gd - v_r) + mu * (e1 * h1 + e2 * h2 + e3 * h3) + v_tilde
    return ((e1, e2, e3), (h1, h2, h3), hg, ee, inv_s, (al1, al2, al3),
            (u - al1, q - al2, r - al3), gdd)


def _step_two(law: ControlLaw, m: Measurement, e: Triple, h: Triple, hg: Triple, inv_s: float,
              z: Triple, gd: float, gdd: float):
    """(tau before clipping, alpha', a): tau = B^-1 (-a + alpha' - Delta^T e - k2 z).

    a = (u', v', w', p', q', r') of the nominal model at tau = 0 and the measured state.
    """
    c, _, d1, k1, inv_e_max2, k2, _, _, _ = law
    R, _, (u, v, w), (p, q, r) = m
    (e1, e2, e3), (h1, h2, h3), (hg1, hg2, hg3), (z1, z2, z3) = e, h, hg, z
    drift = _accelerations(c, u, v, w, p, q, r, R[6], R[7], R[8])
    # e' = -omega x e + Delta xi + (0, v, w) - h gd
    ed1 = -(q * e3 - r * e2) + u - h1 * gd
    ed2 = -(r * e1 - p * e3) - d1 * r + v - h2 * gd
    ed3 = -(p * e2 - q * e1) + d1 * q + w - h3 * gd
    # sigma' = Dsigma(e) e'
    ede = (e1 * ed1 + e2 * ed2 + e3 * ed3) * inv_e_max2 * inv_s * inv_s * inv_s
    sd1 = ed1 * inv_s - e1 * ede
    sd2 = ed2 * inv_s - e2 * ede
    sd3 = ed3 * inv_s - e3 * ede
    # h' = -omega x h + h_gamma gd
    hd1 = -(q * h3 - r * h2) + hg1 * gd
    hd2 = -(r * h1 - p * h3) + hg2 * gd
    hd3 = -(p * h2 - q * h1) + hg3 * gd
    du0, dv0, dw0, _dp0, dq0, dr0 = drift
    # alpha' = Delta^-1 beta',  beta' = -k1 sigma' + h' gd + h gdd - (0, v', w')
    bd1 = -k1 * sd1 + hd1 * gd + h1 * gdd
    bd2 = -k1 * sd2 + hd2 * gd + h2 * gdd - dv0
    bd3 = -k1 * sd3 + hd3 * gd + h3 * gdd - dw0
    ad1, ad2, ad3 = bd1, bd3 / d1, -bd2 / d1
    # Delta^T e = (e1, d1 e3, -d1 e2)
    return ((c.m11 * (-du0 + ad1 - e1 - k2 * z1),
             c.j22 * (-dq0 + ad2 - d1 * e3 - k2 * z2),
             c.j33 * (-dr0 + ad3 + d1 * e2 - k2 * z3)),
            (ad1, ad2, ad3), drift)


def _saturate(tau: Triple, tau_max: Triple) -> Triple:
    """tau clipped to [-tau_max, tau_max] component-wise."""
    (tu, tq, tr), (lu, lq, lr) = tau, tau_max
    return (lu if tu > lu else (-lu if tu < -lu else tu),
            lq if tq > lq else (-lq if tq < -lq else tq),
            lr if tr > lr else (-lr if tr < -lr else tr))


def pf_torques(law: ControlLaw, m: Measurement, path: PathSample, gamma_dot: float,
               v_tilde: float, override: bool) -> tuple[float, ...]:
    """The law for the integrator: (tau_u, tau_q, tau_r, gamma_ddot, drift), tau clipped.

    gamma_dot: the rate gamma moves with (the override rate under a rate override, where
    gamma_ddot = 0); drift: the nominal model's accelerations at tau = 0 and the measured
    state (the plant reuses them when the controller sees the true state).
    """
    e, h, hg, _, inv_s, _, z, gdd = _step_one(law, m, path, gamma_dot, v_tilde, override)
    tau, _, drift = _step_two(law, m, e, h, hg, inv_s, z, gamma_dot, gdd)
    tu, tq, tr = _saturate(tau, law.tau_max)
    return tu, tq, tr, gdd, drift


def pf_control(law: ControlLaw, m: Measurement, path: PathSample, gamma_dot: float,
               v_tilde: float = 0.0, override: bool = False) -> ControlOutput:
    """The law with every intermediate (e, z, alpha, alpha', V2, tau before/after clipping)."""
    e, h, hg, ee, inv_s, alpha, z, gdd = _step_one(law, m, path, gamma_dot, v_tilde, override)
    tau_raw, alpha_dot, drift = _step_two(law, m, e, h, hg, inv_s, z, gamma_dot, gdd)
    tau = _saturate(tau_raw, law.tau_max)
    z1, z2, z3 = z
    return ControlOutput(tau=tau, tau_raw=tau_raw,
                         saturated=tau[0] != tau_raw[0] or tau[1] != tau_raw[1]
                         or tau[2] != tau_raw[2],
                         gamma_ddot=gdd, e=e, z=z, alpha=alpha, alpha_dot=alpha_dot,
                         lyapunov=0.5 * (ee + z1 * z1 + z2 * z2 + z3 * z3), drift=tuple(drift))
