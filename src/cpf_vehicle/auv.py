"""The AUV agent of Section IV: the model of `auv_model` closed by the D7 controller.

State (15): the rigid body of `auv_model` (p, q, v, omega), then gamma and gamma_dot.
Relative degree two: the coordination correction v_tilde enters gamma'' (eq. (24)).
Derivation: docs/maths.md §(22)–(23), §(24)–(25) and §D7.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from cpf_coordination.config import Section

from .agent import Agent, AgentOutputs, CoordinationState, StepInput
from .auv_controller import (
    UPDATE_LAWS,
    AuvGains,
    ControlLaw,
    ControlOutput,
    Measurement,
    pf_control,
    pf_torques,
)
from .auv_model import (
    BODY_STATE_SIZE,
    Q,
    _rhs,
    normalize_quaternion,
    rotation_floats,
    rotvec_to_rot,
    rpy_to_quat,
)
from .auv_params import AuvParams, builtin_vehicles, load_vehicle, resolve_vehicle
from .paths import DesiredPath, initial_gamma, path_from_config

__all__ = ["AGENT_STATE_SIZE", "GAMMA", "GAMMA_DOT", "NOISE_SIZE", "AuvAgent", "from_config"]

# the agent's state: the rigid body of `auv_model`, then gamma and gamma_dot
GAMMA, GAMMA_DOT = BODY_STATE_SIZE, BODY_STATE_SIZE + 1
AGENT_STATE_SIZE = BODY_STATE_SIZE + 2
NOISE_SIZE = 12


class AuvAgent(Agent):
    """An AUV (22)-(23) closed by the D7 path-following controller (relative degree two).

    Noise: when any std is > 0 the agent asks for a 12-sample per step (`noise_size`; order:
    position 3, attitude rotation vector 3 (body frame, R_meas = R exp(S(n))), velocity 3,
    angular velocity 3). The controller sees the corrupted state; the plant integrates the
    true one. The current is a disturbance unknown to the controller.
    """

    relative_degree = 2

    def __init__(self, params: AuvParams, path: DesiredPath, gains: AuvGains, v_r: float,
                 x0: np.ndarray, current=(0.0, 0.0, 0.0), noise_std=(0.0, 0.0, 0.0, 0.0)):
        """noise_std: (position, attitude, velocity, angular velocity) standard deviations."""
        self.params, self.path, self.gains, self.v_r = params, path, gains, float(v_r)
        x0 = np.array(x0, dtype=float)
        if x0.shape != (AGENT_STATE_SIZE,):
            raise ValueError(f"the AUV state has {AGENT_STATE_SIZE} components (got {x0.shape})")
        self._x0 = x0
        cur = tuple(float(c) for c in current)
        self.current = cur if any(cur) else None
        std = np.repeat(np.asarray(noise_std, dtype=float), 3)
        if np.any(std > 0):
            self.noise_size, self.noise_std = NOISE_SIZE, std
        else:
            self.noise_size, self.noise_std = 0, None
        self._law = ControlLaw.of(params, gains, self.v_r)

    # -- Agent interface -------------------------------------------------------------------
    def initial_state(self) -> np.ndarray:
        return self._x0.copy()

    @staticmethod
    def _measure(s: list[float], R: tuple[float, ...], noise) -> Measurement:
        """The controller's view of the state s (floats), corrupted by a noise sample if any."""
        if noise is None:
            return Measurement(R, s[0:3], s[7:10], s[10:13])
        n = [float(c) for c in noise]
        Rm = (np.array(R).reshape(3, 3) @ rotvec_to_rot(n[3:6])).ravel().tolist()
        return Measurement(Rm, [s[0] + n[0], s[1] + n[1], s[2] + n[2]],
                           [s[7] + n[6], s[8] + n[7], s[9] + n[8]],
                           [s[10] + n[9], s[11] + n[10], s[12] + n[11]])

    def dynamics(self, t: float, x: np.ndarray, u: StepInput) -> np.ndarray:
        s = x.tolist()
        R = rotation_floats(s[3], s[4], s[5], s[6])
        override = u.rate_override is not None
        gd = float(u.rate_override) if override else s[GAMMA_DOT]
        tu, tq, tr, gdd, drift = pf_torques(self._law, self._measure(s, R, u.noise),
                                            self.path.sample(s[GAMMA]), gd, u.v_tilde, override)
        # the controller's drift is the plant's when it sees the true state (and no current)
        out = _rhs(self._law.coeffs, s, R, tu, tq, tr, self.current,
                   drift if u.noise is None else None)
        out.append(gd)
        out.append(gdd)
        return np.array(out)

    def control(self, t: float, x: np.ndarray, u: StepInput, *,
                measured: bool = True) -> ControlOutput:
        """The structured `ControlOutput` at (t, x) (measured: with u.noise applied)."""
        s = np.asarray(x, dtype=float).tolist()
        R = rotation_floats(s[3], s[4], s[5], s[6])
        override = u.rate_override is not None
        gd = float(u.rate_override) if override else s[GAMMA_DOT]
        m = self._measure(s, R, u.noise if measured else None)
        return pf_control(self._law, m, self.path.sample(s[GAMMA]), gd, u.v_tilde, override)

    def coordination_state(self, t: float, x: np.ndarray, u: StepInput) -> CoordinationState:
        gd = float(u.rate_override) if u.rate_override is not None else float(x[GAMMA_DOT])
        return CoordinationState(gamma=float(x[GAMMA]), gamma_dot=gd, v_r=self.v_r,
                                 v_tilde=float(u.v_tilde), omega_bar=0.0)

    def outputs(self, t: float, x: np.ndarray, u: StepInput) -> AgentOutputs:
        x = np.asarray(x, dtype=float)
        true = self.control(t, x, u, measured=False)
        sat = self.control(t, x, u).saturated if u.noise is not None else true.saturated
        pd = np.array(self.path.sample(float(x[GAMMA])).pd)
        return AgentOutputs(position=x[0:3].copy(), desired=pd,
                            pf_error=float(np.linalg.norm(x[0:3] - pd)),
                            tracking_error=math.sqrt(sum(c * c for c in true.e)),
                            lyapunov=true.lyapunov, orientation=normalize_quaternion(x)[Q],
                            linear_velocity=x[7:10].copy(), angular_velocity=x[10:13].copy(),
                            saturated=bool(sat))

    def hold_gamma_rate(self, x: np.ndarray, rate: float) -> np.ndarray:
        y = np.array(x, dtype=float)
        y[GAMMA_DOT] = rate
        return y

    def project(self, x: np.ndarray) -> np.ndarray:
        return normalize_quaternion(x)


# -- configuration ----------------------------------------------------------------------------
def from_config(section: Section, *, v_r: float, base_dir: str | Path | None = None
                ) -> AuvAgent:
    """Build an AUV agent from its scenario section (defaults in brackets)::

        path: {...}                    # cpf_vehicle.paths.path_from_config
        vehicle: sirene                # built-in name (sirene, remus100) or a file relative
                                       # to the scenario's folder
        initial: {position: [x, y, z], attitude_rpy: [0, 0, 0] (rad, ZYX), velocity: [0, 0, 0],
                  angular_velocity: [0, 0, 0], gamma: 0.0 | "closest", gamma_dot: 0.0}
        controller: {delta1: -1.0, k1: 0.3, e_max: 1.5, k2: 1.0, update_law: tracking|gradient,
                     mu: 0.5 (gradient only), k_gamma: 0.0}
        current: [0, 0, 0]             # constant inertial current (m/s)
        noise: {position: 0, attitude: 0, velocity: 0, angular_velocity: 0}  # std (m, rad, ...)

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
