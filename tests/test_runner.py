"""The in-process runner end to end: coordination rates, the invariant (10), estimator
synchronization (with and without delay), loss, rejected packets, determinism, and the figures
the strict-feedback scenarios promise.

Every check reads either the recorded series or the live state machines (through the runner's
observer), never wall-clock time.
"""
from __future__ import annotations

import math
from collections import Counter

import numpy as np
import pytest
from numpy.testing import assert_allclose

from cpf_coordination.communication import CommunicationLogic
from cpf_coordination.delay_protocol import DelayProtocol
from cpf_coordination.estimators import EstimatorModel, Extrapolation, estimate_from
from cpf_coordination.links import Relay, delivery_step
from cpf_coordination.packets import BROADCAST, CoordinationState, Kind, Packet
from cpf_coordination.triggers import FixedThreshold
from cpf_sim.inprocess import run_inprocess
from cpf_sim.modes import RunMode
from cpf_sim.results.invariants import bound_violations
from cpf_sim.results.summary import coordination_error, summarize
from cpf_sim.scenario.definition import SCENARIO_DIR, load_scenario
from link_checks import check_idle_links

RING = SCENARIO_DIR / "strict_feedback_ring.yaml"
DELAY = SCENARIO_DIR / "strict_feedback_delay.yaml"
TIME_TOL = 1e-9


def summary_of(scenario, series, wall=1.0):
    return summarize(series, scenario, mode=RunMode.INPROCESS, wall_s=wall)


def data_packets(series):
    return series.packets[series.packets["kind"] == int(Kind.DATA)]


@pytest.fixture(scope="module")
def ring_run():
    sc = load_scenario(RING)
    series, wall = run_inprocess(sc)
    return sc, series, summary_of(sc, series, wall)


# -- coordination rate with transmission at (almost) every step --------------------------------
# Transmission at every step. A huge c alone is not enough: the `reference` prediction is often
# exact to the last bit (gamma_tilde == 0.0, S = 0), and then the step after is one step stale.
# A huge c_dot (docs/design.md D3, S = c gamma_tilde^2 + c_dot gamma_tilde_dot^2) also fires
# whenever the commanded rate changed since the last packet, i.e. at every step of the transient.
FULL_INFO = ["communication.c=1.0e+300", "communication.c_dot=1.0e+300",
             "events=[]", "windows={}"]


@pytest.mark.parametrize("gains", [None, (0.1, 0.25, 0.15, 0.2)], ids=["uniform_k", "per_agent_k"])
def test_disagreement_decays_at_the_rate_of_the_discrete_map(gains):
    """gamma_{k+1} = gamma_k + dt (v_r 1 - K L gamma_hat_k), gamma_hat_k = gamma_k (sent at k-1,
    exactly predicted by the `reference` model; tracking law: omega_bar = 0, no override).
    The disagreement xi = P gamma (P the projection onto the complement of 1) obeys
    xi_{k+1} = P M xi_k with M = I - dt K L, so |xi| decays as the largest |eigenvalue| of M
    off the consensus mode, 1 - dt mu_2 (mu_2 the smallest non-zero eigenvalue of K L), i.e.
    exp(-mu_2 t) to first order."""
    sets = list(FULL_INFO)
    if gains:
        sets += [f"agents.a{i}.coordination={{k: {k}}}" for i, k in enumerate(gains)]
    sc = load_scenario(RING, sets, t_final=40.0)
    series, _ = run_inprocess(sc)
    dt, v_r, n = sc.dt, sc.v_r, len(sc.specs)
    K = np.diag([s.gains.k for s in sc.specs])
    if gains:
        assert_allclose(np.diag(K), gains)
    else:
        assert_allclose(np.diag(K), 0.15)
    L = sc.graph.laplacian
    M = np.eye(n) - dt * K @ L
    gamma = series.gamma

    # every agent transmits at every step (step 0 too: the priors carry v_tilde = 0)
    sends = data_packets(series)
    assert len(sends) == n * sc.n_steps
    assert np.array_equal(np.bincount(sends["step"]), np.full(sc.n_steps, n))

    # the one-step map from step 1 on (the packets of step 0 reach the neighbours at step 1):
    # gamma_hat_j(t_k) = gamma_j(t_(k-1)) + dt (v_r + v_tilde_j(t_(k-1))) = gamma_j(t_k)
    predicted = gamma[1:-1] @ M.T + dt * v_r
    assert_allclose(gamma[2:], predicted, rtol=0, atol=1e-12)
    assert_allclose(series.v_tilde[1:], -gamma[1:] @ (K @ L).T, rtol=0, atol=1e-12)

    # spectrum: K L is similar to K^1/2 L K^1/2, so real, one zero eigenvalue (eigenvector 1)
    mu = np.sort(np.linalg.eigvals(K @ L).real)
    assert abs(mu[0]) < 1e-12 and mu[1] > 1e-3
    mu2 = mu[1]
    if not gains:
        assert_allclose(mu2, 0.15 * sc.graph.algebraic_connectivity(), rtol=1e-12)
    lam = np.linalg.eigvals(M)
    off_consensus = np.sort(np.abs(lam[np.abs(lam - 1.0) > 1e-12]))
    rho = off_consensus[-1]
    assert_allclose(rho, 1.0 - dt * mu2, rtol=1e-12)

    # the disagreement: exact propagation, then the asymptotic rate
    P = np.eye(n) - np.ones((n, n)) / n
    xi = gamma @ P.T
    xi_model = [xi[1]]
    for _ in range(len(gamma) - 2):
        xi_model.append(P @ M @ xi_model[-1])
    assert_allclose(xi[1:], np.array(xi_model), rtol=0, atol=1e-11)
    norm = np.linalg.norm(xi, axis=1)
    assert norm[1] > 0.5 and norm[-1] > 1e-7          # well above rounding at the end
    k0, k1 = int(30.0 / dt), int(40.0 / dt)          # faster modes died out by t = 30
    measured = -math.log(norm[k1] / norm[k0]) / ((k1 - k0) * dt)
    assert_allclose(measured, -math.log(rho) / dt, rtol=1e-4)
    # exp(-mu_2 t) to first order: the discrete rate differs by ~dt mu_2^2 / 2
    assert abs(measured - mu2) <= dt * mu2 ** 2
    assert abs(measured - mu2) > 0.0                  # ... and it is the discrete map, not exp

    # the consensus mode: the K^-1 weighted mean of gamma advances at exactly v_r
    w = 1.0 / np.diag(K)
    w /= w.sum()
    assert_allclose(gamma[1:] @ w - gamma[1] @ w, v_r * (series.t[1:] - series.t[1]),
                    rtol=0, atol=1e-11)


# -- the invariant (10) ------------------------------------------------------------------------
def test_estimate_error_bounded_by_epsilon_at_every_step(ring_run):
    sc, series, summary = ring_run
    eps = np.array([1.0 / math.sqrt(s.trigger.c) for s in sc.specs])
    assert_allclose(eps, 0.02)
    assert_allclose(series.estimate_bound, np.broadcast_to(eps, series.estimate_bound.shape),
                    rtol=1e-15)
    assert np.all(series.estimate_error <= series.estimate_bound + 1e-9)
    assert np.all(series.trigger_index < 1.0)       # after the trigger decision, S_i < 1
    assert not bound_violations(series).any()
    assert summary["estimate_bound_violations"] == 0
    # not vacuous: the estimates do drift up to the bound before a transmission resets them
    assert series.estimate_error.max() > 0.9 * eps.max()
    assert summary["tx_total"] > 100


# -- estimator synchronization ------------------------------------------------------------------
def test_no_delay_copies_equal_internal_estimator_at_every_step():
    """Broadcast protocol: a packet sent at step k is applied by every neighbour at step k + 1,
    before it uses the estimate. So at every step k, for every agent i and neighbour j, j's copy
    of i equals i's internal estimator as it stood after step k - 1 (before step 0: the agreed
    prior); for an agent that does not transmit at k, also after step k. The coordination law
    used exactly these estimates, and, independently of `report`, the internal estimators
    satisfy (10) at every step."""
    sc = load_scenario(RING, t_final=60.0)           # transient and most of the slow-down
    n_steps, n = sc.n_steps, len(sc.specs)
    previous = {i: (estimate_from(sc.estimator, 1, p), 0) for i, p in sc.priors().items()}
    internal_at = np.full((n_steps, n), np.nan)
    hat_used = {}                                    # (k, i) -> estimates of i's neighbours
    checked, senders_seen = [0, 0], set()

    def observer(k, runtimes, sent):
        t = k * sc.dt
        senders = {p.sender for p in sent if p.kind is Kind.DATA}
        assert all(p.receiver == BROADCAST for p in sent)
        senders_seen.update((k, i) for i in senders)
        for rt in runtimes:
            i = rt.index
            internal = rt.logic.internal_estimate()
            internal_at[k, i] = internal.at(t)
            hat_used[(k, i)] = [previous[j][0].at(t) for j in rt.logic.neighbours]
            for j in rt.logic.neighbours:
                copy = runtimes[j].logic.held_estimate(i)
                assert copy == previous[i][0], (k, i, j)
                assert runtimes[j].logic.held_sequence(i) == previous[i][1], (k, i, j)
                checked[0] += 1
                if i not in senders:
                    assert copy == internal, (k, i, j)
                    checked[1] += 1
        previous.update({rt.index: (rt.logic.internal_estimate(), rt.logic.sequence)
                         for rt in runtimes})

    series, _ = run_inprocess(sc, observer=observer)
    n_pairs = 2 * len(sc.graph.edges)
    assert checked[0] == n_pairs * n_steps
    assert checked[1] > 0.9 * n_pairs * n_steps
    assert len(senders_seen) == len(data_packets(series)) > 100
    # v_tilde_i(t_k) = -k sum_j (gamma_i - gamma_hat_j(t_k)), gamma_hat_j the senders' estimates
    k_gain = sc.specs[0].gains.k
    for (k, i), hat in hat_used.items():
        expected = -k_gain * sum(series.gamma[k, i] - h for h in hat)
        assert series.v_tilde[k, i] == pytest.approx(expected, rel=0, abs=1e-15), (k, i)
    # invariant (10) from the state machines themselves, not from `report`
    eps = 1.0 / math.sqrt(sc.specs[0].trigger.c)
    err = np.abs(internal_at - series.gamma)
    assert np.all(err <= eps + 1e-9) and err.max() > 0.9 * eps


def test_delayed_links_switch_together_at_the_agreed_instant():
    """Each link's internal estimator equals the receiver's copy at every step; both switch at
    the same step, the first with t >= t_k + 2 tau_k + tau_bar (tau_k: delivery step time - send
    time), to the prediction from the time-tagged data; the scenario meets its figures."""
    sc = load_scenario(DELAY)
    assert sc.delay is not None and sc.links.loss == 0.0
    tau_bar, dt = sc.delay.tau_bar, sc.dt
    sent_data = {}                         # (sender, sequence) -> (step, packet)
    delivered = {}                         # (sender, sequence) -> delivery step
    switches = {}                          # (i, l) -> [(step, estimate)] of i's internal for l
    copy_switches = {}                     # (i, l) -> [(step, estimate)] of l's copy of i
    last, timeouts = {}, [0]

    echoes = {}                            # (data sender, sequence) -> (step, echo packet)

    def observer(k, runtimes, sent):
        timeouts[0] = sum(rt.logic.timeouts for rt in runtimes)
        for p in sent:
            if p.kind is Kind.DATA:
                sent_data[(p.sender, p.sequence)] = (k, p)
            else:
                echoes[(p.receiver, p.sequence)] = (k, p)
        for rt in runtimes:
            i = rt.index
            for l in rt.logic.neighbours:
                internal = rt.logic.internal_estimate(l)
                copy = runtimes[l].logic.held_estimate(i)
                sequence = runtimes[l].logic.last_received(i)
                assert internal == copy, (k, i, l)
                prev = last.get((i, l))
                if prev is not None:
                    if internal is not prev[0]:
                        switches.setdefault((i, l), []).append((k, internal))
                    if copy is not prev[1]:
                        copy_switches.setdefault((i, l), []).append((k, copy))
                    if sequence != prev[2]:
                        delivered[(i, sequence)] = k
                last[(i, l)] = (internal, copy, sequence)

    series, _ = run_inprocess(sc, observer=observer)
    assert switches == copy_switches
    assert len(sent_data) == len(data_packets(series)) > 50
    n_switched = 0
    for (i, seq), (k, p) in sent_data.items():
        if (i, seq) not in delivered:                # still in flight at t_final
            assert k * dt > sc.t_final - 2 * sc.delay.echo_timeout
            continue
        m = delivered[(i, seq)]
        # the medium: the first step m > k with t_m >= t_k + tau(t_k) of that direction
        model = sc.links.delays[(i, p.receiver)]
        tau_model = model.base + model.amplitude * math.sin(2 * math.pi * p.stamp / model.period
                                                            + model.phase)
        assert m == max(k + 1, math.ceil(k + tau_model / dt - TIME_TOL)), (i, seq)
        assert m == delivery_step(k, model.delay(p.stamp, None), dt)
        tau = m * dt - p.stamp
        due = p.stamp + 2 * tau + tau_bar
        expected = math.ceil(due / dt - TIME_TOL)
        if expected > sc.n_steps - 1:
            continue
        # the echo: sent by the receiver at the delivery step with the measured delay, and
        # back (over the other direction) no later than the agreed switch
        e_step, echo = echoes[(i, seq)]
        assert e_step == m and echo.echoed_delay == pytest.approx(tau, abs=1e-12)
        back = delivery_step(m, sc.links.delays[(p.receiver, i)].delay(echo.stamp, None), dt)
        assert back <= expected, (i, seq)
        # the paper's assumption, on the realized (quantized) delays
        assert abs((back - m) * dt - tau) <= tau_bar + TIME_TOL, (i, seq)
        steps = [s for s, est in switches[(i, p.receiver)] if est.t0 == p.stamp]
        assert steps == [expected], (i, seq)
        assert expected * dt >= due - TIME_TOL and (expected - 1) * dt < due - TIME_TOL
        est = [e for s, e in switches[(i, p.receiver)] if s == expected][0]
        assert est == estimate_from(sc.estimator, 1, p)
        n_switched += 1
    assert n_switched > 50
    assert timeouts[0] == 0                                  # no loss: every echo came back
    # the links: non-homogeneous, time-varying, and |tau^ij(t) - tau^ji(t')| <= tau_bar for all
    # send times t, t' (sampled), with one step to spare for quantization
    grid = np.arange(0.0, sc.t_final, dt)
    curves = {d: np.array([model.delay(t, None) for t in grid])
              for d, model in sc.links.delays.items()}
    assert len({tuple(np.round(c, 12)) for c in curves.values()}) == len(curves) == 8
    assert all(np.ptp(c) > 0.05 for c in curves.values())
    worst = {}
    for i, j in sc.graph.edges:
        worst[(i, j)] = max(curves[(i, j)].max() - curves[(j, i)].min(),
                            curves[(j, i)].max() - curves[(i, j)].min())
        assert worst[(i, j)] + dt <= tau_bar + 1e-9, (i, j)
    assert max(worst.values()) > 0.3                 # the assumption is not vacuous
    summary = summary_of(sc, series)
    assert summary["estimate_bound_violations"] == 0         # the eq. (21) bound
    assert summary["echo_total"] >= summary["tx_total"] - 2 * len(sc.specs)
    rec = summary["windows"]["recover"]
    assert rec["coord_error_max"] < 0.05 and rec["pf_error_max"] < 0.05
    assert summary["windows"]["slowdown"]["coord_error_max"] > 20 * rec["coord_error_max"]


# -- loss --------------------------------------------------------------------------------------
def test_lost_broadcast_resynchronizes_at_next_delivered_packet():
    """No delay, Bernoulli loss: a neighbour's copy of i equals i's internal estimator exactly
    when it holds i's latest packet; a copy that missed one is resynchronized by the next packet
    that gets through."""
    sc = load_scenario(RING, ["links.loss=0.25"], seed=5, t_final=60.0)
    desync, resync = [0], [0]
    state = {}

    def observer(k, runtimes, sent):
        senders = {p.sender for p in sent if p.kind is Kind.DATA}
        for rt in runtimes:
            i = rt.index
            for j in rt.logic.neighbours:
                if i in senders:                 # i reset its estimator; j hears it next step
                    continue
                synced = runtimes[j].logic.held_estimate(i) == rt.logic.internal_estimate()
                assert synced == (runtimes[j].logic.held_sequence(i) == rt.logic.sequence), \
                    (k, i, j)
                if not synced:
                    desync[0] += 1
                elif state.get((i, j)) is False:
                    resync[0] += 1
                state[(i, j)] = synced

    series, _ = run_inprocess(sc, observer=observer)
    assert series.lost > 0 and desync[0] > 0 and resync[0] > 0
    # every DATA packet reaches each neighbour or is counted lost
    n_rx = int(series.rx[-1].sum())
    sends = data_packets(series)
    last_step = sends["step"] == sc.n_steps - 1      # sent at the last step: never delivered
    assert 2 * (len(sends) - np.count_nonzero(last_step)) <= n_rx + series.lost <= 2 * len(sends)


def _delayed_loss_run(observer):
    sc = load_scenario(DELAY, ["links.loss=0.3"], seed=3, t_final=60.0)
    return sc, run_inprocess(sc, observer=observer)[0]


def test_delayed_loss_switches_stay_paired():
    """With loss on delayed links a switch happens only for a packet whose echo came back, and
    then the sender's internal estimator and the receiver's copy switch together."""
    paired, last = [0], {}

    def observer(k, runtimes, sent):
        for rt in runtimes:
            for l in rt.logic.link_ids:
                internal = rt.logic.internal_estimate(l)
                if last.get((rt.index, l)) is not None and internal is not last[(rt.index, l)]:
                    assert internal == runtimes[l].logic.held_estimate(rt.index), k
                    paired[0] += 1
                last[(rt.index, l)] = internal

    sc, series = _delayed_loss_run(observer)
    assert series.lost > 10 and paired[0] > 20


def test_delayed_link_is_synchronized_whenever_idle():
    """docs/design.md D5: an unacknowledged packet times out and the sender transmits afresh at
    once, so
    an idle link (no packet outstanding) always has internal estimator == receiver's copy, also
    when the echo (not the data) was lost and the receiver had already switched."""
    idle, echo_lost, timed_out = [0], [0], {}

    def observer(k, runtimes, sent):
        idle[0] += check_idle_links(k, runtimes)
        for rt in runtimes:
            if rt.logic.timeouts > timed_out.get(rt.index, 0):
                # a timeout at this step: the fresh packet went out at this very step
                fresh = [p for p in sent if p.sender == rt.index and p.kind is Kind.DATA]
                assert len(fresh) >= rt.logic.timeouts - timed_out.get(rt.index, 0), k
                for p in fresh:
                    copy = runtimes[p.receiver].logic.held_estimate(rt.index)
                    if copy != rt.logic.internal_estimate(p.receiver):
                        echo_lost[0] += 1        # the receiver had switched, the sender not
                timed_out[rt.index] = rt.logic.timeouts

    _delayed_loss_run(observer)
    assert sum(timed_out.values()) > 10 and echo_lost[0] > 3 and idle[0] > 10000


def test_lost_echo_is_resent_at_the_timeout_and_resynchronizes():
    """One link, constant delay 2 steps each way, the first echo dropped. Agent 0 transmits once
    on a blip of its gamma (+0.5, then back on its old prediction), so after the timeout S_0 = 0
    for its own (old) internal estimator while agent 1 has switched to the blip: only the fresh
    packet of docs/design.md D5 resynchronizes the link, and then agent 1's estimate is exact
    again."""
    dt, tau, tau_bar = 0.05, 0.1, 0.1
    proto = DelayProtocol(tau_bar=tau_bar, tau_max=tau, dt=dt)
    trigger = FixedThreshold(c=100.0)                # epsilon 0.1
    priors = {i: Packet(stamp=0.0, sender=i, receiver=BROADCAST, sequence=0, kind=Kind.DATA,
                        gamma=0.0, gamma_dot=1.0, v_r=1.0) for i in (0, 1)}
    extrapolation = Extrapolation(EstimatorModel.REFERENCE, 1)
    a, b = (CommunicationLogic(i, (1 - i,), extrapolation=extrapolation, trigger=trigger,
                               priors=priors, delay=proto) for i in (0, 1))
    lag = round(tau / dt)
    queue, dropped, rec = [], [], []
    for k in range(60):
        t = k * dt
        gamma0 = t + (0.5 if k == 10 else 0.0)
        out = []
        for me in (a, b):
            for _due, p in [q for q in queue if q[0] == k and q[1].receiver == me.me]:
                out += me.receive(t, p)
        for me, gamma in ((a, gamma0), (b, t)):
            me.advance(t)
            out += me.transmit(t, CoordinationState(gamma, 1.0, 1.0, 0.0, 0.0))
        for p in out:
            if p.kind is Kind.ECHO and not dropped:
                dropped.append(k)
                continue
            queue.append((k + lag, p))
        rec.append((k, [p for p in out if p.kind is Kind.DATA and p.sender == 0],
                    a.internal_estimate(1), b.held_estimate(0)))

    def step_at(x):
        return math.ceil(x / dt - TIME_TOL)

    send1 = 10
    switch1 = step_at(send1 * dt + 2 * tau + tau_bar)        # b switches to the blip
    resend = step_at(send1 * dt + proto.echo_timeout)        # a's echo timeout
    switch2 = step_at(resend * dt + 2 * tau + tau_bar)       # both switch to the fresh packet
    assert dropped == [send1 + lag] and a.timeouts == 1 and a.tx == 2 and b.tx == 0
    assert [k for k, sent, _, _ in rec if sent] == [send1, resend]
    fresh = rec[resend][1][0]
    assert fresh.gamma == pytest.approx(resend * dt) and fresh.sequence == 2
    for k, _, internal, copy in rec:
        assert (internal == copy) == (not switch1 <= k < switch2), k
        if k >= switch2:
            assert internal == estimate_from(EstimatorModel.REFERENCE, 1, fresh)
            assert copy.at(k * dt) == pytest.approx(k * dt, abs=1e-12)   # exact again
        elif k >= switch1:
            assert copy.at(k * dt) == pytest.approx(k * dt + 0.5, abs=1e-12)
    assert send1 < switch1 < resend < switch2 < 60


# -- rejected packets --------------------------------------------------------------------------
def _pair(path, k_steps=5):
    """Two identical sets of runtimes, stepped k_steps without traffic."""
    sc = load_scenario(path)
    a, b = sc.runtimes(), sc.runtimes()
    for k in range(k_steps):
        for rt in a + b:
            rt.step(k, [])
    return sc, a, b


def _same_state(x, y):
    assert np.array_equal(x.x, y.x)
    def held(logic):
        return [(logic.held_estimate(j), logic.held_sequence(j), logic.last_received(j))
                for j in logic.neighbours]

    def internal(logic):
        return [(logic.internal_estimate(l), logic.in_flight(l)) for l in logic.link_ids]

    assert held(x.logic) == held(y.logic)
    assert internal(x.logic) == internal(y.logic)
    assert (x.logic.tx, x.logic.rx, x.logic.sequence) == (y.logic.tx, y.logic.rx, y.logic.sequence)


def test_rejected_packets_are_counted_and_change_nothing():
    sc, a, b = _pair(RING)
    k, dt = 5, sc.dt
    t = k * dt
    good = dict(stamp=t - dt, receiver=BROADCAST, kind=Kind.DATA, gamma=0.3, gamma_dot=0.1,
                v_r=0.1)
    bad = [
        Packet(sender=2, sequence=1, **good),                         # a2: not a0's neighbour
        Packet(sender=7, sequence=1, **good),                              # no such agent
        Packet(sender=1, sequence=1, **{**good, "gamma": math.nan}),       # NaN
        Packet(sender=1, sequence=2, **{**good, "v_r": math.inf}),         # inf
        Packet(sender=1, sequence=3, **{**good, "receiver": 3}),           # addressed to a3
        Packet(sender=1, sequence=4, **{**good, "stamp": t + dt}),         # from the future
        Packet(sender=1, sequence=0, **good),                         # not newer than the prior
        Packet(sender=3, sequence=1, **{**good, "kind": Kind.ECHO}),       # echo without delay
        Packet(sender=3, sequence=1, **{**good, "kind": 7}),               # unknown kind
    ]
    sent_a, status_a = a[0].step(k, bad)
    sent_b, status_b = b[0].step(k, [])
    assert a[0].logic.rejected == Counter(not_neighbour=2, non_finite=2, wrong_receiver=1,
                                          future_stamp=1, stale_sequence=1,
                                          unexpected_echo=1, malformed=1)
    assert status_a.rx_rejected == a[0].logic.rx_rejected == len(bad)
    assert status_b.rx_rejected == 0 and status_a.rx == status_b.rx == 0
    assert sent_a == sent_b
    _same_state(a[0], b[0])
    for kk in range(k + 1, k + 50):                 # and it stays so
        assert a[0].step(kk, [])[0] == b[0].step(kk, [])[0]
    _same_state(a[0], b[0])
    # a valid packet after the rejected ones is still applied
    ok = Packet(sender=1, sequence=1, **{**good, "stamp": (k + 49) * dt})
    a[0].step(k + 50, [ok])
    assert a[0].logic.rx == 1 and a[0].logic.held_estimate(1).gamma0 == 0.3


def test_rejected_packets_delayed_protocol():
    sc, a, b = _pair(DELAY)
    k, dt = 5, sc.dt
    t = k * dt
    base = dict(stamp=t - dt, kind=Kind.DATA, gamma=0.3, gamma_dot=0.1, v_r=0.1)
    bad = [
        Packet(sender=1, receiver=BROADCAST, sequence=1, **base),     # delayed links: unicast
        Packet(sender=1, receiver=0, sequence=99, **{**base, "kind": Kind.ECHO,
                                                      "echoed_delay": 0.2, "data_stamp": 0.0}),
        Packet(sender=1, receiver=0, sequence=2, **{**base, "kind": Kind.ECHO,
                                                      "echoed_delay": -0.2}),
    ]
    sent_a, status_a = a[0].step(k, bad)
    sent_b, _ = b[0].step(k, [])
    assert a[0].logic.rejected == Counter(wrong_receiver=1, unexpected_echo=1, non_finite=1)
    assert status_a.rx_rejected == 3 and sent_a == sent_b
    _same_state(a[0], b[0])


def test_relay_refuses_packets_to_non_neighbours():
    sc = load_scenario(RING)
    relay = sc.relay()
    p = Packet(stamp=0.0, sender=0, receiver=2, sequence=1, kind=Kind.DATA)   # a0-a2: no link
    q = Packet(stamp=0.0, sender=0, receiver=BROADCAST, sequence=2, kind=Kind.DATA)
    relay.submit(0, [p, q])
    assert relay.counters.rejected == 1 and relay.counters.received == 2
    due = relay.due(1)
    assert sorted(due) == [1, 3] and due[1] == [q] and due[3] == [q]
    assert relay.in_flight == 0 and isinstance(relay, Relay)


# -- determinism -------------------------------------------------------------------------------
def _run(path, sets, seed, t_final=20.0):
    series, _ = run_inprocess(load_scenario(path, sets, seed=seed, t_final=t_final))
    return series


def _assert_identical(s1, s2):
    assert s1.data.keys() == s2.data.keys()
    for key in s1.data:
        assert np.array_equal(s1.data[key], s2.data[key], equal_nan=True), key
    assert np.array_equal(s1.packets, s2.packets) and s1.lost == s2.lost


UNIFORM_LOSSY = ["links.loss=0.2", "links.delay={model: uniform, low: 0.1, high: 0.3}",
                 "links.directed={}"]


@pytest.mark.parametrize("path, sets", [(RING, ["links.loss=0.2"]), (DELAY, UNIFORM_LOSSY)],
                         ids=["no_delay_loss", "uniform_delay_loss"])
def test_same_seed_same_series_other_seed_other_losses(path, sets):
    s1, s2 = _run(path, sets, seed=11), _run(path, sets, seed=11)
    _assert_identical(s1, s2)
    assert s1.lost > 0
    s3 = _run(path, sets, seed=12)
    assert not np.array_equal(s1.rx, s3.rx)            # different packets got through
    assert (s1.lost, len(s1.packets)) != (s3.lost, len(s3.packets)) \
        or not np.array_equal(s1.packets, s3.packets)


def test_uniform_delays_are_drawn_per_packet():
    """With random delays each packet's realized delay is its own draw, within [low, high + dt)."""
    sc = load_scenario(DELAY, UNIFORM_LOSSY[1:], seed=11, t_final=20.0)
    stamps, delays = {}, {}
    last = {}

    def observer(k, runtimes, sent):
        for p in sent:
            if p.kind is Kind.DATA:
                stamps[(p.sender, p.sequence)] = p.stamp
        for rt in runtimes:
            for j in rt.logic.neighbours:
                sequence = rt.logic.last_received(j)
                if last.get((j, rt.index), 0) != sequence:
                    tau = k * sc.dt - stamps[(j, sequence)]
                    delays.setdefault((j, rt.index), []).append(tau)
                last[(j, rt.index)] = sequence

    run_inprocess(sc, observer=observer)
    assert len(delays) == 8                          # every direction carried packets
    for direction, taus in delays.items():
        taus = np.array(taus)
        assert np.all(taus >= 0.1 - TIME_TOL) and np.all(taus < 0.3 + sc.dt + TIME_TOL)
        if len(taus) >= 5:
            assert len(np.unique(np.round(taus / sc.dt))) > 1, direction


# -- the ring scenario's promises --------------------------------------------------------------
def test_ring_scenario_meets_its_figures(ring_run):
    sc, series, summary = ring_run
    n, steps = len(sc.specs), summary["steps"]
    assert n >= 4 and steps == sc.n_steps == 6001
    assert all(s.agent.relative_degree == 1 for s in sc.specs)
    assert sorted(sc.graph.edges) == [(0, 1), (0, 3), (1, 2), (2, 3)] and sc.delay is None
    assert summary["estimate_bound_violations"] == 0
    assert summary["tx_total"] < 0.1 * n * steps
    assert summary["broadcast_fraction"] == summary["tx_total"] / (n * steps)
    w = summary["windows"]
    rec, slow, settle = w["recover"], w["slowdown"], w["settle"]
    # converged in the last window: small ...
    assert rec["coord_error_max"] < 0.05 and rec["pf_error_max"] < 0.05
    # ... and flat
    t = series.t
    m = (t >= rec["t0"] - 1e-9) & (t < rec["t1"] - 1e-9)
    ce = coordination_error(series, sc.graph.edges, sc.offsets)[m]
    pf = series.pf_error.sum(axis=1)[m]
    assert np.ptp(ce) < 0.02 and np.ptp(pf) < 0.01
    assert rec["tx"] <= 2
    # the slow-down: errors grow, a1 talks much more, and everybody reconverges
    assert slow["coord_error_max"] > 30 * rec["coord_error_max"]
    assert slow["tx_rate"] > 20 * max(settle["tx_rate"], 0.1)
    a1 = data_packets(series)
    a1 = a1[a1["sender"] == 1]
    in_slow = (a1["t"] >= 40.0 - 1e-9) & (a1["t"] < 60.0 - 1e-9)
    assert np.count_nonzero(in_slow) > 0.8 * slow["tx"]
    assert np.all(series.gamma_dot[(t >= 40.0 - 1e-9) & (t < 60.0 - 1e-9), 1] == 0.02)


def test_a_run_aborted_before_its_first_step_leaves_a_summary_and_no_figures(tmp_path):
    """A distributed run whose step 0 never completed (a node hung at the start): the run
    folder holds summary.json and series.npz, and no figure of nothing."""
    from cpf_sim.results.run_folder import write_run_folder
    from cpf_sim.results.series import SeriesBuilder
    sc = load_scenario(SCENARIO_DIR / "paper_auv3.yaml", t_final=1.0)
    series = SeriesBuilder(sc.names, sc.n_steps, sc.dt, list(sc.graph.edges)).finish(steps=0)
    summary = write_run_folder(tmp_path, sc, series, 0.0,
                               recording={"complete": False, "end": "ABORTED"})
    assert summary["steps"] == 0 and summary["tx_total"] == 0
    assert (tmp_path / "summary.json").is_file() and (tmp_path / "series.npz").is_file()
    assert not list(tmp_path.glob("*.png"))


def test_the_series_of_statuses_stored_by_block_in_any_order_is_the_runs():
    """SeriesBuilder stores statuses a block at a time: the same series whatever the order
    they come in, and of a vehicle and step given twice the later one (in one block or two)."""
    import dataclasses
    import random

    from cpf_sim.results.series import STATUS_BLOCK, SeriesBuilder
    sc = load_scenario(SCENARIO_DIR / "paper_auv3.yaml", t_final=10.0)
    expected = run_inprocess(sc)[0]
    runtimes, relay, statuses = sc.runtimes(), sc.relay(), []
    for k in range(sc.n_steps):
        inbox, sent = relay.due(k), []
        for rt in runtimes:
            out, status = rt.step(k, inbox.get(rt.index, []))
            sent += out
            statuses.append(status)
        relay.submit(k, sent)
    assert len(statuses) > 2 * STATUS_BLOCK
    random.Random(5).shuffle(statuses)
    forged = [dataclasses.replace(s, gamma=1e9, estimates=(7.0,) * len(s.estimates))
              for s in (statuses[0], statuses[-1])]
    given = [forged[0], *statuses[:-1], forged[1], statuses[-1]]    # the last of a pair wins
    builder = SeriesBuilder(sc.names, sc.n_steps, sc.dt, sc.graph.edges)
    for s in given:
        builder.add_status(s)
    assert builder.complete_steps() == sc.n_steps
    series = builder.finish()
    assert series.data.keys() == expected.data.keys()
    for name, values in expected.data.items():
        assert np.array_equal(series.data[name], values, equal_nan=True), name
