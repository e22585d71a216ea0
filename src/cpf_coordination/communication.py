"""The logic-based communication system of one agent, as a transport-agnostic state machine.

Two protocols: `broadcast` (no delay: one internal estimator, reset when the agent transmits)
and `delayed` (unicast per link, delay echo, both sides switch at the agreed instant). Per
step the caller does `receive` for each delivered packet, `advance` (due switches and echo
timeouts), then the coordination law, then `transmit` and `report`. Protocols, the order of
a step and the bounds reported: docs/coordination.md; derivations: docs/maths.md (19)-(21).
"""
from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass, field

from .bounds import EQ21_HOLDS, Eq21Window, HeldCopyBound
from .clocks import SYNCHRONIZED, ClockSync, OffsetEstimate
from .delay_protocol import TIME_TOL, DelayProtocol, switch_time
from .estimators import Estimate, Extrapolation
from .packets import BROADCAST, CoordinationState, Kind, Packet
from .triggers import TriggerInput, TriggerPolicy

__all__ = ["CommunicationLogic", "EstimateReport"]


@dataclass
class _Outstanding:
    packet: Packet
    estimate: Estimate
    switch_at: float | None = None  # known once the echo is in


@dataclass
class _Link:
    """Agent i's side of link (i, l): its internal estimator for l and the packet in flight."""

    internal: Estimate
    internal_sequence: int = 0            # the packet `internal` comes from (0: the prior)
    outstanding: _Outstanding | None = None
    window: Eq21Window | None = None      # delayed links: the eq. (21) bound
    last_send: float = 0.0                # the prior counts as sent at t = 0
    # set by an echo timeout: transmit afresh at this step whatever S_i (docs/design.md D5)
    resend: bool = False
    switched: bool = False                # this step's `advance` switched the estimator
    timed_out: bool = False               # ... or timed the echo out
    previous: Estimate | None = None      # the estimator before the last switch, and when:
    switched_at: float = -1.0             # a neighbour's copy may switch off by the offset error
    # this step's trigger decision when it sent nothing: (t, gamma, gamma_dot, disagreement,
    # the estimator it compared, its TriggerInput, S), which `report` then reads again
    decided: tuple | None = None


@dataclass
class _Copy:
    """Agent i's synchronized estimator of neighbour j, and switches scheduled for it."""

    estimate: Estimate
    sequence: int = 0                     # the packet `estimate` comes from
    last_received: int = 0
    scheduled: list[tuple[float, Estimate, int]] = field(default_factory=list)


# made every step and read within it: slotted, not frozen (cheaper to make)
@dataclass(slots=True)
class EstimateReport:
    """After the trigger decision: the internal estimator closest to its bound (with the
    assumption code of its link), the policy's threshold eps(t_k), and per neighbour, in
    `neighbours` order, what it holds of this agent if nothing was lost: the packet its copy
    comes from, the bound the copy's error |gamma_hat - gamma_i| must respect there, and
    whether eq. (21)'s assumptions hold (`bounds.EQ21_*`)."""

    trigger_index: float
    error: float
    bound: float
    assumption: int
    threshold: float
    link_sequences: tuple[int, ...]
    link_bounds: tuple[float, ...]
    link_assumptions: tuple[int, ...]


class CommunicationLogic:
    """Agent i's estimator bank (internal and synchronized estimators) and trigger logic."""

    # the agent, its neighbours, and what its estimators are made of: each set by the scenario
    def __init__(self, me: int, neighbours: tuple[int, ...], *, extrapolation: Extrapolation,  # noqa: PLR0913
                 trigger: TriggerPolicy, priors: dict[int, Packet],
                 delay: DelayProtocol | None = None, sync: ClockSync = SYNCHRONIZED):
        """`priors[j]`: the agreed initial data of agent j (its initial state from the shared
        scenario), so that every estimator starts synchronized; must include `me`. `sync`:
        this agent's clock and how it estimates its neighbours' (docs/coordination.md)."""
        if not neighbours:
            raise ValueError(f"agent {me} has no neighbours")
        self.me, self.neighbours = me, tuple(neighbours)
        self.extrapolation, self.trigger, self.delay = extrapolation, trigger, delay
        self.sync = sync
        own = self._prior(priors[me])
        link_ids = self.neighbours if delay else (BROADCAST,)
        # estimating offsets with delays: every link's first DATA, at the first step, is the
        # handshake that measures its offset (docs/coordination.md, "Clocks that disagree")
        self.links = {l: _Link(own, window=Eq21Window(delay.window_steps) if delay else None,
                               resend=sync.estimating and delay is not None)
                      for l in link_ids}
        self.copies = {j: _Copy(self._prior(priors[j])) for j in self.neighbours}
        self._copies = tuple(self.copies.values())      # in `neighbours` order
        self.offsets = {j: OffsetEstimate() for j in self.neighbours}
        self.sequence = 0
        self.tx = self.echoes = self.rx = self.timeouts = 0
        self.rejected: Counter[str] = Counter()
        self.rx_rejected = 0                            # the sum of `rejected`
        # no delay: the neighbours hold the estimator as it stood after step k-1 (delivery
        # takes one step): its sequence, and its error at t_k before this step's decision
        self._held = HeldCopyBound()
        self._sent_before = 0
        self._held_error = self._held_rate = 0.0

    def _prior(self, packet: Packet) -> Estimate:
        """The agreed initial data, propagated from the run's start on this agent's own clock
        when it estimates offsets (every clock reads its own `start` at the same instant)."""
        e = self.extrapolation.estimate(packet)
        return Estimate(self.sync.start, e.gamma0, e.rate) if self.sync.estimating else e

    def _own_stamp(self, t: float, p: Packet) -> tuple[float, float]:
        """(the sender's stamp on this agent's clock, how far it may be off): the offset
        estimate of the link added, or the raw stamp when this agent does not estimate."""
        offset = self.offsets[p.sender]
        if not self.sync.estimating:
            return p.stamp, 0.0
        if not offset.known:            # the first exchange: any stamp may be right
            return p.stamp, math.inf
        return p.stamp + offset.value, offset.bound(self.sync, t)

    # -- receiving ---------------------------------------------------------------------------
    def reject(self, reason: str) -> list[Packet]:
        """Count a packet refused before or during `receive` (never applied)."""
        self.rejected[reason] += 1
        self.rx_rejected += 1
        return []

    def receive(self, t: float, p: Packet) -> list[Packet]:
        """Apply one delivered packet; returns the echoes to send (delayed protocol)."""
        if not isinstance(p, Packet) or p.kind not in (Kind.DATA, Kind.ECHO):
            return self.reject("malformed")
        # a delay corrected by an offset estimate may come out below 0 (by the estimate's error)
        if not p.is_finite() or (p.echoed_delay < 0 and not p.clocked):
            return self.reject("non_finite")
        if p.sender not in self.copies:
            return self.reject("not_neighbour")
        if self.sync.modem and not (p.stamped and math.isfinite(p.modem_at)):
            return self.reject("unstamped")     # its exchange's instants are not all known
        if p.receiver not in (self.me, BROADCAST) or (self.delay and p.receiver != self.me):
            return self.reject("wrong_receiver")
        stamp, slack = self._own_stamp(t, p)
        if stamp > t + slack + TIME_TOL:
            return self.reject("future_stamp")
        if p.kind is Kind.ECHO:
            return self._receive_echo(t, p)
        return self._receive_data(t, p, stamp)

    def _receive_data(self, t: float, p: Packet, stamp: float) -> list[Packet]:
        """`stamp`: the packet's send time on this agent's clock (as far as it knows)."""
        copy = self.copies[p.sender]
        if p.sequence <= copy.last_received:
            return self.reject("stale_sequence")
        copy.last_received = p.sequence
        self.rx += 1
        estimate = self.extrapolation.estimate(p)
        if self.delay is None:
            if self.sync.estimating:        # no echo: stamped on receipt, one step after sending
                estimate = Estimate(t - self.sync.latency, estimate.gamma0, estimate.rate)
            copy.estimate, copy.sequence = estimate, p.sequence
            return []
        self.echoes += 1
        handshake = self.sync.estimating and not self.offsets[p.sender].known
        tau = t - stamp
        if not handshake:
            if stamp != p.stamp:
                estimate = Estimate(stamp, estimate.gamma0, estimate.rate)
            copy.scheduled.append((switch_time(stamp, tau, self.delay.tau_bar), estimate,
                                   p.sequence))
            copy.scheduled.sort(key=lambda s: s[0])
        modem = self.sync.modem     # the modems' stamps of the DATA, not this step's time
        return [Packet(stamp=t, sender=self.me, receiver=p.sender, sequence=p.sequence,
                       kind=Kind.ECHO, echoed_delay=tau, data_stamp=p.stamp,
                       clocked=self.sync.clocked, received_at=p.modem_at if modem else t,
                       handshake=handshake, stamped=modem,
                       data_sent_at=p.sent_at if modem else 0.0)]

    def _receive_echo(self, t: float, p: Packet) -> list[Packet]:
        link = self.links.get(p.sender) if self.delay else None
        out = link.outstanding if link else None
        if out is None or out.packet.sequence != p.sequence or out.packet.stamp != p.data_stamp \
                or out.switch_at is not None:
            return self.reject("unexpected_echo")
        self.rx += 1
        if self.sync.modem:             # the frames' transmissions and receptions
            self.offsets[p.sender].update(self.sync, p.data_sent_at, p.received_at,
                                          p.sent_at, p.modem_at)
        elif self.sync.estimating:      # the control steps of the send and the receipts
            self.offsets[p.sender].update(self.sync, out.packet.stamp, p.received_at,
                                          p.stamp, t)
        if p.handshake:                 # nothing installed on either side: send afresh now
            link.outstanding, link.resend = None, True
            return []
        out.switch_at = switch_time(p.data_stamp, p.echoed_delay, self.delay.tau_bar)
        return []

    # -- stepping ----------------------------------------------------------------------------
    def advance(self, t: float) -> None:
        """Apply the estimator switches due at t and the echo timeouts, before the law at t."""
        if self.delay is None:          # no delay: no switch is ever scheduled, no echo awaited
            return
        for copy in self._copies:
            while copy.scheduled and copy.scheduled[0][0] <= t + TIME_TOL:
                _, copy.estimate, copy.sequence = copy.scheduled.pop(0)
        for link in self.links.values():
            out = link.outstanding
            if out is None:
                continue
            if out.switch_at is not None and out.switch_at <= t + TIME_TOL:
                link.previous, link.switched_at = link.internal, t
                link.internal, link.outstanding = out.estimate, None
                link.internal_sequence = out.packet.sequence
                link.switched = True
            elif (out.switch_at is None
                  and t >= out.packet.stamp + self.delay.echo_timeout - TIME_TOL):
                # echo lost (or data lost): transmit afresh at this step (docs/design.md D5). If
                # only the
                # echo was lost the receiver has already switched to the unacknowledged packet
                # while this internal estimator has not: waiting for S_i >= 1 would leave the
                # link desynchronized; the fresh packet resynchronizes it at its agreed switch.
                link.outstanding = None
                link.resend = link.timed_out = True
                self.timeouts += 1

    def _trigger_input(self, t: float, link: _Link, gamma: float, gamma_dot: float,
                       disagreement: float) -> TriggerInput:
        return TriggerInput(t, link.internal.at(t) - gamma, link.internal.rate - gamma_dot,
                            disagreement, t - link.last_send)

    def transmit(self, t: float, state: CoordinationState,
                 disagreement: float = 0.0) -> list[Packet]:
        """The trigger decision at t (after `advance` and the law); returns the DATA packets.

        They carry the state at t and the commanded components used over [t, t + dt] (D2).
        """
        gamma, gamma_dot = state.gamma, state.gamma_dot
        self._sent_before = self.sequence
        sent = []
        for l, link in self.links.items():
            if self.delay is None:
                self._held_error = link.internal.at(t) - gamma
                self._held_rate = link.internal.rate
            link.decided = None
            if link.outstanding is not None:
                continue
            x = self._trigger_input(t, link, gamma, gamma_dot, disagreement)
            index = self.trigger.index(x)
            if not (link.resend or index >= 1.0):
                link.decided = (t, gamma, gamma_dot, disagreement, link.internal, x, index)
            else:
                link.resend = False
                link.last_send = t
                self.sequence += 1
                self.tx += 1
                p = Packet(stamp=t, sender=self.me, receiver=l, sequence=self.sequence,
                           kind=Kind.DATA, gamma=gamma, gamma_dot=gamma_dot, v_r=state.v_r,
                           v_tilde=state.v_tilde, omega_bar=state.omega_bar,
                           clocked=self.sync.clocked, stamped=self.sync.modem)
                estimate = self.extrapolation.estimate(p)
                if self.delay is None:
                    link.internal, link.internal_sequence = estimate, p.sequence  # reset now
                else:
                    link.outstanding = _Outstanding(p, estimate)
                sent.append(p)
        return sent

    # -- what the coordination controller and the monitors read ------------------------------
    def neighbour_estimates(self, t: float) -> tuple[list[float], list[float]]:
        """(gamma_hat_j(t), gamma_hat_dot_j) for j in `neighbours` order."""
        copies = [c.estimate for c in self._copies]
        return [c.at(t) for c in copies], [c.rate for c in copies]

    def _evaluated(self, t: float, link: _Link, gamma: float, gamma_dot: float,
                   disagreement: float) -> tuple[TriggerInput, float]:
        """The link's trigger input and index S at t after the decision: those `transmit`
        computed if it sent nothing on the link from the same state, else afresh."""
        d = link.decided
        if d is not None and d[4] is link.internal and d[:4] == (t, gamma, gamma_dot,
                                                                  disagreement):
            return d[5], d[6]
        x = self._trigger_input(t, link, gamma, gamma_dot, disagreement)
        return x, self.trigger.index(x)

    def report(self, t: float, gamma: float, gamma_dot: float,
               disagreement: float = 0.0) -> EstimateReport:
        """After the trigger decision; call once per step (docs/coordination.md).

        Own estimators: |gamma_tilde| < eps(t) (10) with no delay, the discrete eq. (21) with
        delays (`Eq21Window`). Neighbours' copies: no delay, `HeldCopyBound`; delayed, the
        copy equals the link's internal estimator and the same eq. (21) bound applies.
        """
        eps = self.trigger.threshold(t, disagreement)
        if self.delay is None:
            return self._broadcast_report(t, gamma, gamma_dot, disagreement, eps)
        worst, links = None, {}
        for l, link in self.links.items():
            x, index = self._evaluated(t, link, gamma, gamma_dot, disagreement)
            e = x.gamma_tilde
            bound = link.window.observe(e, eps) + self._clock_widening(t, link)
            assumption = link.window.classify(index=index, idle=link.outstanding is None,
                                              switched=link.switched, timed_out=link.timed_out)
            link.switched = link.timed_out = False
            links[l] = (link.internal_sequence, bound, assumption)
            candidate = (index, abs(e), bound, assumption)
            if worst is None or candidate[1] - candidate[2] > worst[1] - worst[2]:
                worst = candidate
        sequences, bounds, assumptions = zip(*[links[l] for l in self.neighbours],
                                                 strict=True)
        return EstimateReport(*worst, eps, sequences, bounds, assumptions)

    def _broadcast_report(self, t: float, gamma: float, gamma_dot: float, disagreement: float,
                          eps: float) -> EstimateReport:
        """`report` with no delay: the one broadcast link, whose copy every neighbour holds."""
        x, index = self._evaluated(t, self.links[BROADCAST], gamma, gamma_dot, disagreement)
        e = x.gamma_tilde
        widening = abs(self._held_rate) * self._copy_offset_error(t) \
            if self.sync.estimating else 0.0
        bound = self._held.bound(self._held_error, eps) + widening
        self._held.after_decision(e, eps)
        n = len(self.neighbours)
        return EstimateReport(index, abs(e), eps, EQ21_HOLDS, eps, (self._sent_before,) * n,
                              (bound,) * n, (EQ21_HOLDS,) * n)

    def _copy_offset_error(self, t: float) -> float:
        """How far, in time, a neighbour's copy may be off this agent's estimator: the offset
        estimate's bound at the largest age (the run so far), or with no delay the drift since
        the run's start plus that over the step of delivery (stamped on receipt)."""
        s = self.sync
        return s.error_bound(t - s.start) + (s.drift_max * s.latency if not self.delay else 0)

    def _clock_widening(self, t: float, link: _Link) -> float:
        """What eq. (21)'s neighbour-held bound gains when clocks disagree: |rate| times the
        offset error, and, while the neighbour may switch apart from this agent (a busy link,
        or the error plus a step after its switch), the gap between the two estimators."""
        if not self.sync.estimating:
            return 0.0
        err = self._copy_offset_error(t)
        other = link.outstanding.estimate if link.outstanding is not None else None
        if other is None and t <= link.switched_at + err + self.delay.dt + TIME_TOL:
            other = link.previous
        if other is None:
            return abs(link.internal.rate) * err
        return max(abs(link.internal.rate), abs(other.rate)) * err \
            + abs(other.at(t) - link.internal.at(t))

    def offset_report(self, t: float) -> tuple[tuple[float, ...], tuple[float, ...]]:
        """Per neighbour: this agent's estimate of (own clock - its clock) and the bound on
        that estimate's error at t (NaN before the first exchange); () when not estimating."""
        if self.delay is None or not self.sync.estimating:
            return (), ()
        est = [self.offsets[j] for j in self.neighbours]
        return (tuple([o.value if o.known else math.nan for o in est]),
                tuple([o.bound(self.sync, t) if o.known else math.nan for o in est]))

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
        """The sequence number of the packet of neighbour j the held estimate comes from."""
        return self.copies[j].sequence

    def held_sequences(self) -> tuple[int, ...]:
        """`held_sequence` of every neighbour, in `neighbours` order."""
        return tuple([c.sequence for c in self._copies])

    def last_received(self, j: int) -> int:
        """The sequence number of the last packet of neighbour j accepted (applied or, with
        delays, waiting for its switch)."""
        return self.copies[j].last_received
