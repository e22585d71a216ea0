"""What the runtime needs of an agent (a vehicle model closed by its path-following controller).

An agent is a pure description: its continuous state x is a numpy vector owned by the caller.
The path-following controller owns the gamma dynamics (docs/design.md D1), so gamma (and, for
relative degree two, gamma_dot) are components of x; the PF law is evaluated inside the integrator
stages (`rk4_step`). Derivations: docs/maths.md §(14)–(17) and §D7.
"""
from __future__ import annotations

import abc
from dataclasses import dataclass

import numpy as np

from cpf_coordination.packets import CoordinationState

from .paths import DesiredPath

__all__ = ["Agent", "AgentOutputs", "CoordinationState", "StepInput", "rk4_step"]


# AgentOutputs and StepInput are made once or twice per vehicle and step and consumed within
# it: slotted and not frozen, since a frozen dataclass sets each field through
# object.__setattr__ (docs/design.md D34)
@dataclass(slots=True)
class AgentOutputs:
    """What the runner records of an agent at one instant."""

    position: np.ndarray          # z (3,), planar agents pad with 0
    desired: np.ndarray           # z_d(gamma) (3,)
    pf_error: float               # |z - z_d(gamma)|  (metres)
    tracking_error: float         # |e| of the controller (for the AUV e = R^T(p - p_d) - delta)
    lyapunov: float               # the PF controller's Lyapunov function
    orientation: np.ndarray       # unit quaternion (w, x, y, z) for Odometry; identity if planar
    linear_velocity: np.ndarray   # (3,), body frame for the AUV and the unicycle, inertial for
                                  # the strict-feedback agents
    angular_velocity: np.ndarray  # (3,)
    saturated: bool               # True when an actuator limit clipped the control


@dataclass(slots=True)
class StepInput:
    """Inputs held constant over one integration step.

    v_tilde: the coordination correction (the output of the discrete communication and
    coordination layer). rate_override: the scheduled disturbance "this agent can only progress
    with gamma_dot = rate" (when not None the gamma dynamics are replaced by gamma_dot = rate;
    for relative degree two the gamma_dot state is held, see `Agent.hold_gamma_rate`). noise: a
    measurement-noise sample of length `Agent.noise_size`, drawn by the runtime from its seeded
    generator once per step (None when the agent has no noise).
    """

    v_tilde: float = 0.0
    rate_override: float | None = None
    noise: np.ndarray | None = None


class Agent(abc.ABC):
    """A vehicle model closed by its path-following controller, as the runtime drives it."""

    relative_degree: int  # 1 (strict-feedback agents, law (18)) or 2 (AUV, law (25))
    v_r: float            # formation speed (constant speed profile)
    path: DesiredPath     # the desired path z_d
    noise_size: int = 0   # length of the per-step measurement-noise sample (0: no noise)
    noise_std: np.ndarray | None = None  # its standard deviations, shape (noise_size,)

    @abc.abstractmethod
    def initial_state(self) -> np.ndarray: ...

    @abc.abstractmethod
    def dynamics(self, t: float, x: np.ndarray, u: StepInput) -> np.ndarray:
        """Closed-loop right-hand side dx/dt (PF controller and update law inside)."""

    @abc.abstractmethod
    def coordination_state(self, t: float, x: np.ndarray, u: StepInput) -> CoordinationState: ...

    @abc.abstractmethod
    def outputs(self, t: float, x: np.ndarray, u: StepInput) -> AgentOutputs: ...

    def plant_model(self):
        """The body as an external plant (`plant.UnicyclePlant`, `plant.AuvPlant`), or None
        when the agent has none (it cannot run with `plant: external`)."""
        return None

    def actuation(self, t: float, x: np.ndarray, u: StepInput) -> tuple[tuple[float, ...], bool]:
        """The command the controller applies at (t, x) (after its limits), and whether a
        limit clipped it; only agents with a `plant_model` have one."""
        raise NotImplementedError(f"{type(self).__name__} has no external plant")

    def hold_gamma_rate(self, x: np.ndarray, rate: float) -> np.ndarray:
        """State reset at the start of a rate override (relative degree two sets gamma_dot)."""
        return x

    def project(self, x: np.ndarray) -> np.ndarray:
        """Map the state back onto its manifold after an integration step (e.g. |q| = 1)."""
        return x

    def advance(self, t: float, x: np.ndarray, u: StepInput, dt: float) -> np.ndarray:
        """The state at t + dt: one `rk4_step` of `dynamics` with u held, then `project`. An
        agent may compute the same step in one compiled call (the AUV does)."""
        return self.project(rk4_step(lambda s, y: self.dynamics(s, y, u), t, x, dt))

    def outputs_and_advance(self, t: float, x: np.ndarray, u: StepInput, dt: float
                            ) -> tuple[AgentOutputs, np.ndarray]:
        """`outputs` at (t, x) and `advance` to t + dt, both with u: what a step needs of its
        agent once the law has given u. An agent may compute both in one compiled call (the
        AUV does)."""
        return self.outputs(t, x, u), self.advance(t, x, u, dt)


def rk4_step(f, t: float, x: np.ndarray, dt: float) -> np.ndarray:
    """One classical Runge-Kutta step of dx/dt = f(t, x)."""
    k1 = f(t, x)
    k2 = f(t + 0.5 * dt, x + 0.5 * dt * k1)
    k3 = f(t + 0.5 * dt, x + 0.5 * dt * k2)
    k4 = f(t + dt, x + dt * k3)
    return x + (dt / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
