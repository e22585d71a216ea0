"""One vehicle's step: communication logic, coordination law, PF controller and integration.

Both the in-process runner and the vehicle node call `VehicleRuntime.step`, so they compute the
same numbers. The order of one step, and why: docs/coordination.md, "The order of one step".
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cpf_coordination.clocks import TRUE_TIME, Clock
from cpf_coordination.communication import CommunicationLogic
from cpf_coordination.laws import Gains, neighbour_rule, second_order_rule
from cpf_coordination.packets import Packet

from .agent import Agent, StepInput
from .external import ExternalControl
from .status import VehicleStatus


@dataclass(frozen=True)
class RateOverride:
    """Scheduled disturbance: gamma_dot forced to `rate` for t0 <= t < t1 (neighbours not told)."""

    t0: float
    t1: float
    rate: float

    def active(self, t: float) -> bool:
        return self.t0 - 1e-9 <= t < self.t1 - 1e-9


class VehicleRuntime:
    """One vehicle: its state and logic, advanced by `step` in the order documented above.
    With an external plant (`external`, set by the scenario) the body part of the state is
    the latest odometry's, and the step ends with the held command instead of the closed
    loop's integration (`cpf_vehicle.external`)."""

    external: ExternalControl | None = None

    # who it is, its agent, logic and law, the formation, the step, and the scenario's events
    # and noise seed: each a different thing the scenario builds (Scenario.runtimes)
    def __init__(self, index: int, agent: Agent, logic: CommunicationLogic, gains: Gains,  # noqa: PLR0913
                 offsets: np.ndarray, dt: float, overrides: tuple[RateOverride, ...] = (),
                 noise_seed: tuple[int, ...] = (0,), clock: Clock = TRUE_TIME):
        self.index, self.agent, self.logic, self.gains = index, agent, logic, gains
        self.clock = clock              # the logic runs on it; the physics on true time
        self._true_time = clock.is_true_time
        self.offset = float(offsets[index])
        self.neighbour_offsets = [float(offsets[j]) for j in logic.neighbours]
        self.dt, self.overrides = dt, overrides
        self.x = agent.initial_state()
        self.rng = np.random.default_rng(list(noise_seed))

    def _override(self, t: float) -> float | None:
        for o in self.overrides:
            if o.active(t):
                return o.rate
        return None

    def _shifted(self, gamma: float, held: list[float]) -> tuple[float, list[float]]:
        """gamma_i and the neighbours' estimates `held` with the formation offsets removed."""
        hat = [g - off for g, off in zip(held, self.neighbour_offsets, strict=True)]
        return gamma - self.offset, hat

    def _coordination(self, gamma: float, gamma_dot: float, hat, hat_dot) -> float:
        if self.agent.relative_degree == 1:
            return neighbour_rule(self.gains.k, gamma, hat)
        return second_order_rule(self.gains, self.agent.v_r, gamma, gamma_dot, hat, hat_dot)

    def step(self, k: int, inbox: list[Packet]) -> tuple[list[Packet], VehicleStatus]:
        t = k * self.dt
        # this vehicle's time: every call to its logic uses it
        own = t if self._true_time else self.clock.local(t)
        logic, agent = self.logic, self.agent
        sent: list[Packet] = []
        if inbox:
            for p in sorted(inbox, key=Packet.order_key):
                sent += logic.receive(own, p)
        logic.advance(own)

        rate = self._override(t) if self.overrides else None
        if rate is not None and self._override(t - self.dt) is None:
            self.x = agent.hold_gamma_rate(self.x, rate)
        if self.external is not None:
            self.x, rate = self.external.measured(k, self.x, rate)
        noise = (self.rng.standard_normal(agent.noise_size) * agent.noise_std
                 if agent.noise_size else None)

        probe = agent.coordination_state(t, self.x, StepInput(0.0, rate, noise))
        held, hat_dot = logic.neighbour_estimates(own)  # unchanged by this step's transmit
        gamma, hat = self._shifted(probe.gamma, held)
        v_tilde = self._coordination(gamma, probe.gamma_dot, hat, hat_dot)
        local = sum([gamma - g for g in hat])           # the disagreement of law (18)
        u = StepInput(v_tilde, rate, noise)
        cs = agent.coordination_state(t, self.x, u)
        sent += logic.transmit(own, cs, local)
        report = logic.report(own, cs.gamma, cs.gamma_dot, local)
        if self.external is None:       # the status's outputs at x(t) and x(t + dt) at once
            out, self.x = agent.outputs_and_advance(t, self.x, u, self.dt)
        else:
            out = agent.outputs(t, self.x, u)
            self.x = self.external.advance(t, self.x, u, self.dt)
        return sent, self._status(k, own, cs, v_tilde, out, report, held)

    def _status(self, k, own, cs, v_tilde, out, report, held) -> VehicleStatus:  # noqa: PLR0913
        # the step's own values, assembled once into its status: a hot path, so by position
        # (36 keywords cost as much again as the record itself), in VehicleStatus's field order
        logic, external = self.logic, self.external
        offsets, offset_bounds = logic.offset_report(own)
        return VehicleStatus(
            k, k * self.dt, self.index, cs.gamma, cs.gamma_dot, v_tilde, cs.omega_bar,
            out.position, out.desired, out.orientation, out.linear_velocity,
            out.angular_velocity, out.pf_error, out.tracking_error, out.lyapunov,
            report.trigger_index, report.error, report.bound, report.threshold,
            report.assumption, logic.neighbours, tuple(held), logic.held_sequences(),
            report.link_bounds, report.link_sequences, report.link_assumptions,
            logic.tx, logic.echoes, logic.rx, logic.rx_rejected, out.saturated, offsets,
            offset_bounds, external.stale_steps if external is not None else 0)
