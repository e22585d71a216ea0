"""The logic-based communication system of one agent, as a transport-agnostic state machine.

Two protocols, `broadcast` (no delay) and `delayed` (unicast, delay echo, agreed switch). Per
step the caller does `receive(t, p)` for each delivered packet, then `step(t, state)`, which
applies due switches and timeouts, evaluates the trigger and returns the DATA packets.
Protocols: docs/coordination.md; equations: docs/maths.md (19)-(21).
"""
from __future__ import annotations

import math
from collections import Counter, deque
from dataclasses import dataclass, field

from .estimators import Estimate, EstimatorModel, Trigger, estimate_from
from .packets import BROADCAST, Kind, Packet

TIME_TOL = 1e-9  # comparisons of sim times computed by different agents from the same floats


def switch_time(data_stamp: float, delay: float, tau_bar: float) -> float:
    """Agreed switch instant t_k + 2 tau_k + tau_bar; sender and receiver evaluate this same
    expression on the same floats, so they switch at the same step."""
    return data_stamp + 2.0 * delay + tau_bar


@dataclass(frozen=True)
class DelayProtocol:
    """Parameters of the delayed-link protocol.

    tau_bar  a-priori bound on |tau^{li} - tau^{il}| (the paper's assumption)
    tau_max  largest one-way delay the link model can produce
    dt       step of the discrete-time implementation: a delay is realized as a whole number of
             steps (>= 1), so realized delays exceed the model's by less than dt.
    """

    tau_bar: float
    tau_max: float
    dt: float

    @property
    def echo_timeout(self) -> float:
        """Send-to-timeout interval: the latest switch (2 realized delays + tau_bar) plus a step."""
        return 2.0 * (self.tau_max + self.dt) + self.tau_bar + self.dt

    @property
    def window_steps(self) -> int:
        """Steps over which the eq. (21) bound integrates |d gamma_tilde| (busy period + 1)."""
        return math.ceil((self.echo_timeout + self.dt) / self.dt - TIME_TOL) + 1


@dataclass
class _Outstanding:
    packet: Packet
    estimate: Estimate
    switch_at: float | None = None  # known once the echo is in


@dataclass
class _Link:
    """Agent i's side of link (i, l): its internal estimator for l and the packet in flight."""

    internal: Estimate
    outstanding: _Outstanding | None = None
    # |delta gamma_tilde| over the last window_steps steps, for the eq. (21) bound
    variation: deque = field(default_factory=deque)
    last_error: float = 0.0
    # set by an echo timeout: transmit afresh at this step whatever S_i (SPEC D5)
    resend: bool = False


@dataclass
class _Copy:
    """Agent i's synchronized estimator of neighbour j, and switches scheduled for it."""

    estimate: Estimate
    last_sequence: int = 0
    scheduled: list[tuple[float, Estimate]] = field(default_factory=list)


@dataclass(frozen=True)
class EstimateReport:
    """Worst internal estimator after the trigger decision (the one closest to its bound)."""

    trigger_index: float
    error: float
    bound: float


class CommunicationLogic:
    """Agent i's estimator bank (internal and synchronized estimators) and trigger logic."""

    def __init__(self, me: int, neighbours: tuple[int, ...], *, model: EstimatorModel,
                 relative_degree: int, trigger: Trigger, priors: dict[int, Packet],
                 delay: DelayProtocol | None = None):
        """`priors[j]`: the agreed initial data of agent j (its initial state from the shared
        scenario), so that every estimator starts synchronized; must include `me`."""
        if not neighbours:
            raise ValueError(f"agent {me} has no neighbours")
        self.me, self.neighbours = me, tuple(neighbours)
        self.model, self.relative_degree, self.trigger = model, relative_degree, trigger
        self.delay = delay
        own = estimate_from(model, relative_degree, priors[me])
        link_ids = self.neighbours if delay else (BROADCAST,)
        self.links = {l: _Link(own) for l in link_ids}
        self.copies = {j: _Copy(estimate_from(model, relative_degree, priors[j]))
                       for j in self.neighbours}
        self.sequence = 0
        self.tx = self.echoes = self.rx = self.timeouts = 0
        self.rejected: Counter[str] = Counter()

    # -- receiving ---------------------------------------------------------------------------
    @property
    def rx_rejected(self) -> int:
        return sum(self.rejected.values())

    def reject(self, reason: str) -> list[Packet]:
        """Count a packet refused before or during `receive` (never applied)."""
        self.rejected[reason] += 1
        return []

    def receive(self, t: float, p: Packet) -> list[Packet]:
        """Apply one delivered packet; returns the echoes to send (delayed protocol)."""
        if not isinstance(p, Packet) or p.kind not in (Kind.DATA, Kind.ECHO):
            return self.reject("malformed")
        if not p.is_finite() or p.echoed_delay < 0:
            return self.reject("non_finite")
        if p.sender not in self.copies:
            return self.reject("not_neighbour")
        if p.receiver not in (self.me, BROADCAST) or (self.delay and p.receiver != self.me):
            return self.reject("wrong_receiver")
        if p.stamp > t + TIME_TOL:
            return self.reject("future_stamp")
        if p.kind is Kind.ECHO:
            return self._receive_echo(p)
        copy = self.copies[p.sender]
        if p.sequence <= copy.last_sequence:
            return self.reject("stale_sequence")
        copy.last_sequence = p.sequence
        self.rx += 1
        estimate = estimate_from(self.model, self.relative_degree, p)
        if self.delay is None:
            copy.estimate = estimate
            return []
        tau = t - p.stamp
        copy.scheduled.append((switch_time(p.stamp, tau, self.delay.tau_bar), estimate))
        copy.scheduled.sort(key=lambda s: s[0])
        self.echoes += 1
        return [Packet(stamp=t, sender=self.me, receiver=p.sender, sequence=p.sequence,
                       kind=Kind.ECHO, echoed_delay=tau, data_stamp=p.stamp)]

    def _receive_echo(self, p: Packet) -> list[Packet]:
        link = self.links.get(p.sender) if self.delay else None
        out = link.outstanding if link else None
        if out is None or out.packet.sequence != p.sequence or out.packet.stamp != p.data_stamp \
                or out.switch_at is not None:
            return self.reject("unexpected_echo")
        self.rx += 1
        out.switch_at = switch_time(p.data_stamp, p.echoed_delay, self.delay.tau_bar)
        return []

    # -- stepping ----------------------------------------------------------------------------
    def _apply_due(self, t: float) -> None:
        for copy in self.copies.values():
            while copy.scheduled and copy.scheduled[0][0] <= t + TIME_TOL:
                copy.estimate = copy.scheduled.pop(0)[1]
        if self.delay is None:
            return
        for link in self.links.values():
            out = link.outstanding
            if out is None:
                continue
            if out.switch_at is not None and out.switch_at <= t + TIME_TOL:
                link.internal, link.outstanding = out.estimate, None
            elif (out.switch_at is None
                  and t >= out.packet.stamp + self.delay.echo_timeout - TIME_TOL):
                # echo lost (or data lost): transmit afresh at this step (SPEC D5). If only the
                # echo was lost the receiver has already switched to the unacknowledged packet
                # while this internal estimator has not: waiting for S_i >= 1 would leave the
                # link desynchronized; the fresh packet resynchronizes it at its agreed switch.
                link.outstanding = None
                link.resend = True
                self.timeouts += 1

    def _data(self, t: float, gamma: float, gamma_dot: float, v_r: float, v_tilde: float,
              omega_bar: float, receiver: int) -> Packet:
        self.sequence += 1
        self.tx += 1
        return Packet(stamp=t, sender=self.me, receiver=receiver, sequence=self.sequence,
                      kind=Kind.DATA, gamma=gamma, gamma_dot=gamma_dot, v_r=v_r,
                      v_tilde=v_tilde, omega_bar=omega_bar)

    def step(self, t: float, gamma: float, gamma_dot: float, v_r: float, v_tilde: float,
             omega_bar: float) -> list[Packet]:
        """Apply due switches and timeouts, then run the trigger; returns DATA packets to send."""
        self._apply_due(t)
        sent = []
        for l, link in self.links.items():
            if link.outstanding is not None:
                continue
            e = link.internal.at(t) - gamma
            if link.resend or self.trigger.index(e, link.internal.rate - gamma_dot) >= 1.0:
                link.resend = False
                p = self._data(t, gamma, gamma_dot, v_r, v_tilde, omega_bar, l)
                estimate = estimate_from(self.model, self.relative_degree, p)
                if self.delay is None:
                    link.internal = estimate          # no delay: reset at once
                else:
                    link.outstanding = _Outstanding(p, estimate)
                sent.append(p)
        return sent

    # -- what the coordination controller and the monitors read ------------------------------
    def neighbour_estimates(self, t: float) -> tuple[list[float], list[float]]:
        """(gamma_hat_j(t), gamma_hat_dot_j) for j in `neighbours` order."""
        copies = [self.copies[j].estimate for j in self.neighbours]
        return [c.at(t) for c in copies], [c.rate for c in copies]

    @property
    def link_ids(self) -> tuple[int, ...]:
        """The links this agent keeps an internal estimator for: each neighbour with delays,
        else the one broadcast link (BROADCAST)."""
        return tuple(self.links)

    def internal_estimate(self, link: int = BROADCAST) -> Estimate:
        """The internal estimator gamma_hat_i for `link`: what that neighbour holds of this
        agent once the link is idle."""
        return self.links[link].internal

    def in_flight(self, link: int = BROADCAST) -> Packet | None:
        """The DATA packet sent on `link` whose switch is still to come (delayed protocol)."""
        out = self.links[link].outstanding
        return out.packet if out is not None else None

    def held_estimate(self, j: int) -> Estimate:
        """This agent's copy of neighbour j's estimate (what its coordination law uses)."""
        return self.copies[j].estimate

    def held_sequence(self, j: int) -> int:
        """The sequence number of the last packet of neighbour j this agent applied."""
        return self.copies[j].last_sequence

    def report(self, t: float, gamma: float, gamma_dot: float) -> EstimateReport:
        """After the trigger decision: the internal estimator closest to violating its bound.

        No delay: |gamma_tilde| <= 1/sqrt(c) (10). Delayed: eq. (21), in discrete form
        |gamma_tilde(t)| <= 1/sqrt(c) + sum of |gamma_tilde(t_m) - gamma_tilde(t_(m-1))| over the
        last `window_steps` steps: it holds when every link's busy period (send to switch) is
        shorter than the window, i.e. when the protocol does switch in time. Call once per step.
        """
        eps = self.trigger.bound
        worst = None
        for link in self.links.values():
            e = link.internal.at(t) - gamma
            bound = eps
            if self.delay is not None:
                link.variation.append(abs(e - link.last_error))
                link.last_error = e
                if len(link.variation) > self.delay.window_steps:
                    link.variation.popleft()
                bound += sum(link.variation)
            candidate = EstimateReport(self.trigger.index(e, link.internal.rate - gamma_dot),
                                       abs(e), bound)
            if worst is None or candidate.error - candidate.bound > worst.error - worst.bound:
                worst = candidate
        return worst
