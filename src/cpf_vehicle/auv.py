"""The AUV agent of Section IV: the model of `auv_model` closed by the D7 controller.

State (15): ``[p (3), q (4: w, x, y, z, body -> inertial), v (3, body), omega (3, body),
gamma, gamma_dot]`` (frames: `auv_model`). Relative degree two: the coordination correction
v_tilde enters gammaddot (eq. (24)).

Scenario section of one agent (defaults in brackets)::

    path: {...}                        # cpf_vehicle.paths.path_from_config
    vehicle: sirene                    # built-in name (sirene, remus100) or a file relative
                                       # to the scenario's folder
    initial: {position: [x, y, z], attitude_rpy: [0, 0, 0] (rad, ZYX), velocity: [0, 0, 0],
              angular_velocity: [0, 0, 0], gamma: 0.0 | "closest", gamma_dot: 0.0}
    controller: {delta1: -1.0, k1: 0.3, e_max: 1.5, k2: 1.0, update_law: tracking|gradient,
                 mu: 0.5 (gradient only), k_gamma: 0.0}
    current: [0, 0, 0]                 # constant inertial current (m/s), unknown to the controller
    noise: {position: 0, attitude: 0, velocity: 0, angular_velocity: 0}   # std (m, rad, m/s, rad/s)

Noise: when any std is > 0 the agent asks for a 12-sample per step (`noise_size` = 12,
order: position 3, attitude rotation vector 3 (body frame, R_meas = R exp(S(n))), velocity 3,
angular velocity 3). The controller sees the corrupted state; the plant integrates the true one.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from cpf_coordination.config import Section

from .agent import Agent, AgentOutputs, CoordinationState, StepInput
from .auv_controller import UPDATE_LAWS, AuvGains, control_law
from .auv_model import _rot_floats, open_loop_floats, rotvec_to_rot, rpy_to_quat
from .auv_params import AuvParams, builtin_vehicles, load_vehicle, resolve_vehicle
from .paths import DesiredPath, initial_gamma, path_from_config

N_STATE = 15
GAMMA, GAMMA_DOT = 13, 14
NOISE_SIZE = 12


class AuvAgent(Agent):
    relative_degree = 2

    def __init__(self, params: AuvParams, path: DesiredPath, gains: AuvGains, v_r: float,
                 x0: np.ndarray, current=(0.0, 0.0, 0.0), noise_std=(0.0, 0.0, 0.0, 0.0)):
        """noise_std: (position, attitude, velocity, angular velocity) standard deviations."""
        self.params, self.path, self.gains, self.v_r = params, path, gains, float(v_r)
        x0 = np.array(x0, dtype=float)
        if x0.shape != (N_STATE,):
            raise ValueError(f"the AUV state has {N_STATE} components (got {x0.shape})")
        self._x0 = x0
        cur = tuple(float(c) for c in current)
        self.current = cur if any(cur) else None
        std = np.repeat(np.asarray(noise_std, dtype=float), 3)
        if np.any(std > 0):
            self.noise_size, self.noise_std = NOISE_SIZE, std
        else:
            self.noise_size, self.noise_std = 0, None
        self._coeffs = params.coeffs
        self._tau_max = tuple(float(t) for t in params.tau_max)
        self._mu = gains.mu_effective

    # -- Agent interface -------------------------------------------------------------------
    def initial_state(self) -> np.ndarray:
        return self._x0.copy()

    def _measured(self, s, R, noise):
        """The controller's view (p, R, v, omega) as floats, corrupted by a noise sample."""
        (px, py, pz, _qw, _qx, _qy, _qz, u, v, w, p, q, r) = s[:13]
        if noise is None:
            return R, px, py, pz, u, v, w, p, q, r
        n = [float(c) for c in noise]
        Rm = (np.array(R).reshape(3, 3) @ rotvec_to_rot(n[3:6])).ravel().tolist()
        return (Rm, px + n[0], py + n[1], pz + n[2], u + n[6], v + n[7], w + n[8],
                p + n[9], q + n[10], r + n[11])

    def _gamma_rate(self, s, u: StepInput):
        if u.rate_override is not None:
            return float(u.rate_override), True
        return s[GAMMA_DOT], False

    def dynamics(self, t: float, x: np.ndarray, u: StepInput) -> np.ndarray:
        s = x.tolist()
        R = _rot_floats(s[3], s[4], s[5], s[6])
        gd, override = self._gamma_rate(s, u)
        pd, pd1, pd2 = self.path.sample(s[GAMMA])
        Rm, px, py, pz, um, vm, wm, pm, qm, rm = self._measured(s, R, u.noise)
        tu, tq, tr, _sat, gdd, drift = control_law(
            self._coeffs, self._tau_max, self.gains, self._mu, Rm, px, py, pz, um, vm, wm,
            pm, qm, rm, gd, pd, pd1, pd2, self.v_r, u.v_tilde, override)
        # the controller's drift is the plant's when it sees the true state and no current
        plant_drift = drift if (u.noise is None and self.current is None) else None
        out = open_loop_floats(self._coeffs, R, s[3], s[4], s[5], s[6], s[7], s[8], s[9],
                               s[10], s[11], s[12], tu, tq, tr, self.current, plant_drift)
        out.append(gd)
        out.append(0.0 if override else gdd)
        return np.array(out)

    def control(self, t: float, x: np.ndarray, u: StepInput, *, measured: bool = True):
        """The structured `ControlOutput` at (t, x) (measured: with u.noise applied)."""
        s = np.asarray(x, dtype=float).tolist()
        R = _rot_floats(s[3], s[4], s[5], s[6])
        gd, override = self._gamma_rate(s, u)
        pd, pd1, pd2 = self.path.sample(s[GAMMA])
        Rm, px, py, pz, um, vm, wm, pm, qm, rm = self._measured(s, R, u.noise if measured else None)
        return control_law(self._coeffs, self._tau_max, self.gains, self._mu, Rm, px, py, pz,
                           um, vm, wm, pm, qm, rm, gd, pd, pd1, pd2, self.v_r, u.v_tilde,
                           override, None, full=True)

    def coordination_state(self, t: float, x: np.ndarray, u: StepInput) -> CoordinationState:
        gd = float(u.rate_override) if u.rate_override is not None else float(x[GAMMA_DOT])
        return CoordinationState(gamma=float(x[GAMMA]), gamma_dot=gd, v_r=self.v_r,
                                 v_tilde=float(u.v_tilde), omega_bar=0.0)

    def outputs(self, t: float, x: np.ndarray, u: StepInput) -> AgentOutputs:
        x = np.asarray(x, dtype=float)
        true = self.control(t, x, u, measured=False)
        sat = self.control(t, x, u).saturated if u.noise is not None else true.saturated
        pd = self.path.derivatives(float(x[GAMMA]), 0)[0]
        qn = x[3:7] / np.linalg.norm(x[3:7])
        return AgentOutputs(position=x[0:3].copy(), desired=pd,
                            pf_error=float(np.linalg.norm(x[0:3] - pd)),
                            tracking_error=math.sqrt(sum(c * c for c in true.e)),
                            lyapunov=true.lyapunov, orientation=qn,
                            linear_velocity=x[7:10].copy(), angular_velocity=x[10:13].copy(),
                            saturated=bool(sat))

    def hold_gamma_rate(self, x: np.ndarray, rate: float) -> np.ndarray:
        y = np.array(x, dtype=float)
        y[GAMMA_DOT] = rate
        return y

    def project(self, x: np.ndarray) -> np.ndarray:
        y = np.array(x, dtype=float)
        y[3:7] /= math.sqrt(float(y[3:7] @ y[3:7]))
        return y


# -- configuration ----------------------------------------------------------------------------
def from_config(section: Section, *, v_r: float, base_dir: str | Path | None = None
                ) -> AuvAgent:
    """Build an AUV agent from its scenario section (keys in the module docstring).

    v_r: the formation speed, validated by the scenario loader. The keys ``name``, ``model``
    and ``coordination`` belong to other readers and are tolerated.
    """
    path = path_from_config(section.section("path"))

    vname = section.string("vehicle", "sirene")
    if resolve_vehicle(vname, base_dir) is None:
        raise section.error("vehicle", vname, "a built-in vehicle (" + ", ".join(builtin_vehicles())
                            + ") or the path of an existing parameter file (relative to "
                            + f"{base_dir or 'the current folder'})")
    params = load_vehicle(vname, base_dir)

    cs = section.section("controller", {})
    delta1 = cs.number("delta1", -1.0)
    if not delta1 < 0:
        raise cs.error("delta1", delta1, "a number < 0 (the vehicle chases a point ahead of it)")
    k1 = cs.number("k1", 0.3, positive=True)
    e_max = cs.number("e_max", 1.5, positive=True)
    k2 = cs.number("k2", 1.0, positive=True)
    law = cs.choice("update_law", UPDATE_LAWS, "tracking")
    mu = cs.number("mu", 0.5, positive=True)   # validated always, used by the gradient law
    k_gamma = cs.number("k_gamma", 0.0, nonnegative=True)
    cs.finish()
    gains = AuvGains(delta1=delta1, k1=k1, e_max=e_max, k2=k2, update_law=law, mu=mu,
                     k_gamma=k_gamma)

    ins = section.section("initial")
    position = ins.vector("position", 3)
    rpy = ins.vector("attitude_rpy", 3, [0.0, 0.0, 0.0])
    vel = ins.vector("velocity", 3, [0.0, 0.0, 0.0])
    omega = ins.vector("angular_velocity", 3, [0.0, 0.0, 0.0])
    gamma0 = initial_gamma(ins, path, position, planar=False)
    gamma_dot0 = ins.number("gamma_dot", 0.0)
    ins.finish()

    current = section.vector("current", 3, [0.0, 0.0, 0.0])
    ns = section.section("noise", {})
    noise = tuple(ns.number(k, 0.0, nonnegative=True)
                  for k in ("position", "attitude", "velocity", "angular_velocity"))
    ns.finish()
    section.finish(also_allowed=("name", "model", "coordination"))

    x0 = np.concatenate([position, rpy_to_quat(*rpy), vel, omega, [gamma0, gamma_dot0]])
    return AuvAgent(params, path, gains, v_r, x0, current=current, noise_std=noise)
