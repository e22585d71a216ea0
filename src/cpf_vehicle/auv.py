"""The AUV agent of Section IV: the model of `auv_model` closed by the D7 controller.

State (15): the rigid body of `auv_model` (p, q, v, omega), then gamma and gamma_dot.
Relative degree two: the coordination correction v_tilde enters gamma'' (eq. (24)).
Derivation: docs/maths.md §(22)–(23), §(24)–(25) and §D7.
"""
from __future__ import annotations

import math
from enum import IntEnum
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
    control,
    torques,
)
from .auv_model import (
    BODY_STATE_SIZE,
    body_rhs,
    normalized,
    rotation_floats,
    rotvec_rotation,
    rpy_to_quat,
)
from .auv_params import AuvParams, builtin_vehicles, load_vehicle, resolve_vehicle
from .compiled import kernel
from .paths import DesiredPath, initial_gamma, path_from_config, path_sample
from .plant import AuvPlant

__all__ = ["AGENT_STATE_SIZE", "GAMMA", "GAMMA_DOT", "NOISE_SIZE", "Output", "AuvAgent",
           "advance", "closed_loop", "compile_kernels", "from_config", "measure", "outputs",
           "outputs_and_advance"]

# the agent's state: the rigid body of `auv_model`, then gamma and gamma_dot
GAMMA, GAMMA_DOT = BODY_STATE_SIZE, BODY_STATE_SIZE + 1
AGENT_STATE_SIZE = BODY_STATE_SIZE + 2
NOISE_SIZE = 12
NO_NOISE = np.zeros(NOISE_SIZE)   # writable, as the runtime's samples: one compiled signature

# what `outputs` computes, by name: position, desired, orientation and velocities are slices
Output = IntEnum("Output", [(n, i) for i, n in enumerate(
    ("px", "py", "pz", "pdx", "pdy", "pdz", "qw", "qx", "qy", "qz", "u", "v", "w", "p", "q", "r",
     "pf_error", "tracking_error", "lyapunov", "saturated"))])
POSITION, DESIRED = slice(Output.px, Output.pz + 1), slice(Output.pdx, Output.pdz + 1)
ORIENTATION, LINEAR, ANGULAR = (slice(Output.qw, Output.qz + 1), slice(Output.u, Output.w + 1),
                                slice(Output.p, Output.r + 1))
OUTPUT_SIZE = len(Output)
# the scalar outputs' indices as plain ints: an IntEnum member costs a class look-up per use
PF_ERROR, TRACKING_ERROR, LYAPUNOV, SATURATED = (int(Output.pf_error), int(Output.tracking_error),
                                                 int(Output.lyapunov), int(Output.saturated))


# -- the closed loop, compiled (`compiled.kernel`) --------------------------------------------
# c: `ControlLaw.constants` (the plant's coefficients are the controller's nominal ones);
# path: `DesiredPath.constants`; noise: a `NOISE_SIZE` sample, applied if noisy; current: the
# inertial current ((0, 0, 0): none); under a rate override (override) gamma_dot = rate.
@kernel
def measure(s: np.ndarray, R: tuple[float, ...], noise: np.ndarray, noisy: bool
            ) -> Measurement:
    """The controller's view of the state s, corrupted by the noise sample if noisy."""
    if not noisy:
        return Measurement(R, (s[0], s[1], s[2]), (s[7], s[8], s[9]), (s[10], s[11], s[12]))
    E = rotvec_rotation(noise[3], noise[4], noise[5])          # R_meas = R exp(S(n))
    Rm = (R[0] * E[0] + R[1] * E[3] + R[2] * E[6], R[0] * E[1] + R[1] * E[4] + R[2] * E[7],
          R[0] * E[2] + R[1] * E[5] + R[2] * E[8], R[3] * E[0] + R[4] * E[3] + R[5] * E[6],
          R[3] * E[1] + R[4] * E[4] + R[5] * E[7], R[3] * E[2] + R[4] * E[5] + R[5] * E[8],
          R[6] * E[0] + R[7] * E[3] + R[8] * E[6], R[6] * E[1] + R[7] * E[4] + R[8] * E[7],
          R[6] * E[2] + R[7] * E[5] + R[8] * E[8])
    return Measurement(Rm, (s[0] + noise[0], s[1] + noise[1], s[2] + noise[2]),
                       (s[7] + noise[6], s[8] + noise[7], s[9] + noise[8]),
                       (s[10] + noise[9], s[11] + noise[10], s[12] + noise[11]))


@kernel
def closed_loop(c, path, s, noise, noisy, current, rate, override,  # noqa: PLR0913 -- a numba kernel takes arrays and floats, not objects
                v_tilde) -> np.ndarray:
    """dx/dt of the closed loop (the agent's 15 states)."""
    R = rotation_floats(s[3], s[4], s[5], s[6])
    gd = rate if override else s[GAMMA_DOT]
    tu, tq, tr, gdd, drift = torques(c, measure(s, R, noise, noisy), path_sample(path, s[GAMMA]),
                                     gd, v_tilde, override)
    out = np.empty(AGENT_STATE_SIZE)
    # the controller's drift is the plant's when it sees the true state (and no current)
    body_rhs(c, s, R, tu, tq, tr, current, drift, not noisy, out)
    out[GAMMA], out[GAMMA_DOT] = gd, gdd
    return out


@kernel
def advance(c, path, x, dt, noise, noisy, current, rate,  # noqa: PLR0913 -- a numba kernel takes arrays and floats, not objects
            override, v_tilde) -> np.ndarray:
    """One classical Runge-Kutta step of `closed_loop` (as `agent.rk4_step`), |q| = 1 after."""
    k1 = closed_loop(c, path, x, noise, noisy, current, rate, override, v_tilde)
    k2 = closed_loop(c, path, x + 0.5 * dt * k1, noise, noisy, current, rate, override, v_tilde)
    k3 = closed_loop(c, path, x + 0.5 * dt * k2, noise, noisy, current, rate, override, v_tilde)
    k4 = closed_loop(c, path, x + dt * k3, noise, noisy, current, rate, override, v_tilde)
    return normalized(x + (dt / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4))


@kernel
def outputs(c, path, x, noise, noisy, rate, override,  # noqa: PLR0913 -- a numba kernel takes arrays and floats, not objects
            v_tilde) -> np.ndarray:
    """The status record's numbers at x, by `Output`: the errors and V2 of the law at the true
    state; saturated: of the law the vehicle applies (at the measured state)."""
    R = rotation_floats(x[3], x[4], x[5], x[6])
    gd = rate if override else x[GAMMA_DOT]
    sample = path_sample(path, x[GAMMA])
    true = control(c, measure(x, R, noise, False), sample, gd, v_tilde, override)
    saturated = true.saturated
    if noisy:
        saturated = control(c, measure(x, R, noise, True), sample, gd, v_tilde, override).saturated
    o = np.empty(OUTPUT_SIZE)
    unit = normalized(x)
    for i in range(3):
        o[Output.px + i], o[Output.pdx + i] = x[i], sample.pd[i]
        o[Output.u + i], o[Output.p + i] = x[7 + i], x[10 + i]
    for i in range(4):
        o[Output.qw + i] = unit[3 + i]
    dx, dy, dz = x[0] - sample.pd[0], x[1] - sample.pd[1], x[2] - sample.pd[2]
    e1, e2, e3 = true.e
    o[Output.pf_error] = math.sqrt(dx * dx + dy * dy + dz * dz)
    o[Output.tracking_error] = math.sqrt(e1 * e1 + e2 * e2 + e3 * e3)
    o[Output.lyapunov] = true.lyapunov
    o[Output.saturated] = 1.0 if saturated else 0.0
    return o


@kernel
def outputs_and_advance(c, path, x, dt, noise, noisy, current, rate,  # noqa: PLR0913 -- a numba kernel takes arrays and floats, not objects
                        override, v_tilde) -> tuple[np.ndarray, np.ndarray]:
    """`outputs` at x and `advance` from it, in one call (a step's two kernels: one dispatch)."""
    return (outputs(c, path, x, noise, noisy, rate, override, v_tilde),
            advance(c, path, x, dt, noise, noisy, current, rate, override, v_tilde))


class AuvAgent(Agent):
    """An AUV (22)-(23) closed by the D7 path-following controller (relative degree two).

    Noise: when any std is > 0 the agent asks for a 12-sample per step (`noise_size`; order:
    position 3, attitude rotation vector 3 (body frame, R_meas = R exp(S(n))), velocity 3,
    angular velocity 3). The controller sees the corrupted state; the plant integrates the
    true one. The current is a disturbance unknown to the controller.
    """

    relative_degree = 2

    # the model, its path, its law, the formation speed and the start; the water's current
    # and the sensors' noise (defaults: none): one agent's whole definition, given by keyword
    def __init__(self, params: AuvParams, path: DesiredPath, gains: AuvGains, v_r: float,  # noqa: PLR0913
                 x0: np.ndarray, current=(0.0, 0.0, 0.0), noise_std=(0.0, 0.0, 0.0, 0.0)):
        """noise_std: (position, attitude, velocity, angular velocity) standard deviations."""
        self.params, self.path, self.gains, self.v_r = params, path, gains, float(v_r)
        x0 = np.array(x0, dtype=float)
        if x0.shape != (AGENT_STATE_SIZE,):
            raise ValueError(f"the AUV state has {AGENT_STATE_SIZE} components (got {x0.shape})")
        self._x0 = x0
        cx, cy, cz = (float(c) for c in current)
        self.current = (cx, cy, cz) if (cx, cy, cz) != (0.0, 0.0, 0.0) else None
        self._current = (cx, cy, cz)
        std = np.repeat(np.asarray(noise_std, dtype=float), 3)
        if np.any(std > 0):
            self.noise_size, self.noise_std = NOISE_SIZE, std
        else:
            self.noise_size, self.noise_std = 0, None
        self._law = ControlLaw.of(params, gains, self.v_r)
        self._c = self._law.constants()
        self._path = path.constants

    @staticmethod
    def _inputs(u: StepInput) -> tuple:
        """(noise, noisy, rate, override, v_tilde) of the kernels."""
        rate = u.rate_override
        if u.noise is None:
            if rate is None:
                return NO_NOISE, False, 0.0, False, float(u.v_tilde)
            return NO_NOISE, False, float(rate), True, float(u.v_tilde)
        return (np.asarray(u.noise, dtype=float), True, 0.0 if rate is None else float(rate),
                rate is not None, float(u.v_tilde))

    # -- Agent interface -------------------------------------------------------------------
    def initial_state(self) -> np.ndarray:
        return self._x0.copy()

    def dynamics(self, t: float, x: np.ndarray, u: StepInput) -> np.ndarray:
        noise, noisy, rate, override, v_tilde = self._inputs(u)
        return closed_loop(self._c, self._path, np.asarray(x, dtype=float), noise,
                           noisy, self._current, rate, override, v_tilde)

    def advance(self, t: float, x: np.ndarray, u: StepInput, dt: float) -> np.ndarray:
        noise, noisy, rate, override, v_tilde = self._inputs(u)
        return advance(self._c, self._path, x, dt, noise, noisy, self._current, rate,
                       override, v_tilde)

    def control(self, t: float, x: np.ndarray, u: StepInput, *,
                measured: bool = True) -> ControlOutput:
        """The structured `ControlOutput` at (t, x) (measured: with u.noise applied)."""
        s = np.asarray(x, dtype=float)
        noise, noisy, rate, override, v_tilde = self._inputs(u)
        gd = rate if override else float(s[GAMMA_DOT])
        m = measure(s, rotation_floats(s[3], s[4], s[5], s[6]), noise, noisy and measured)
        return control(self._c, m, path_sample(self.path.constants, float(s[GAMMA])), gd,
                       v_tilde, override)

    def plant_model(self) -> AuvPlant:
        return AuvPlant(self.params, self._current)

    def actuation(self, t: float, x: np.ndarray, u: StepInput) -> tuple[tuple[float, ...], bool]:
        out = self.control(t, x, u)
        return tuple(float(c) for c in out.tau), bool(out.saturated)

    def coordination_state(self, t: float, x: np.ndarray, u: StepInput) -> CoordinationState:
        rate = u.rate_override
        gd = float(x[GAMMA_DOT]) if rate is None else float(rate)
        return CoordinationState(float(x[GAMMA]), gd, self.v_r, float(u.v_tilde), 0.0)

    def outputs(self, t: float, x: np.ndarray, u: StepInput) -> AgentOutputs:
        noise, noisy, rate, override, v_tilde = self._inputs(u)
        return _agent_outputs(outputs(self._c, self._path, np.asarray(x, dtype=float), noise,
                                      noisy, rate, override, v_tilde))

    def outputs_and_advance(self, t: float, x: np.ndarray, u: StepInput, dt: float
                            ) -> tuple[AgentOutputs, np.ndarray]:
        noise, noisy, rate, override, v_tilde = self._inputs(u)
        o, after = outputs_and_advance(self._c, self._path, x, dt, noise, noisy, self._current,
                                       rate, override, v_tilde)
        return _agent_outputs(o), after

    def hold_gamma_rate(self, x: np.ndarray, rate: float) -> np.ndarray:
        y = np.array(x, dtype=float)
        y[GAMMA_DOT] = rate
        return y

    def project(self, x: np.ndarray) -> np.ndarray:
        return normalized(np.asarray(x, dtype=float))


def _agent_outputs(o: np.ndarray) -> AgentOutputs:
    """The record of the `outputs` kernel's array (its vectors are views of it)."""
    f = o.tolist()
    return AgentOutputs(o[POSITION], o[DESIRED], f[PF_ERROR], f[TRACKING_ERROR], f[LYAPUNOV],
                        o[ORIENTATION], o[LINEAR], o[ANGULAR], f[SATURATED] != 0.0)


def compile_kernels() -> None:
    """Compile (or load from the cache) every kernel of the closed loop, with and without noise
    and current, and the paths' (scripts/setup.sh calls this once, so that runs start from the
    cache)."""
    from .auv_model import auv_rhs

    path = {"type": "helix", "radius": 20.0, "period": 400.0, "climb": 0.05}
    for extra in ({}, {"current": [0.1, 0.0, 0.0], "noise": {"position": 0.1}}):
        a = from_config(Section({"path": path, "initial": {"position": [1.0, 2.0, 3.0]},
                                 **extra}), v_r=1.0)
        x, u = a.initial_state(), StepInput(0.1, None, np.zeros(a.noise_size) if extra else None)
        a.advance(0.0, a.dynamics(0.0, x, u) + x, u, 0.05)
        a.outputs(0.0, x, u)
        a.outputs_and_advance(0.0, x, u, 0.05)
        a.control(0.0, x, u)
        a.path.derivatives(0.0, 3)
        a.path.sample(0.0)                       # the planar agents' entry point
        auv_rhs(0.0, x[:BODY_STATE_SIZE], (1.0, 0.0, 0.0), a.params, a.current)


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
