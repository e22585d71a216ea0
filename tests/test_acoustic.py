"""The acoustic channel on hand-computed cases: propagation to a moving receiver, airtime,
collisions, half-duplex, range, the SNR model and its frame error rate, the modem queue, TDMA
slot waits, and the Gilbert-Elliott burst channel against its stationary distribution."""
import math

import numpy as np
import pytest

from cpf_coordination.acoustic import (
    AcousticChannel,
    AcousticConfig,
    ModemParams,
    Outcome,
    Tdma,
    arrival_delay,
    bit_error_rate,
    frame_error_rate,
    mackenzie_sound_speed,
    queue_wait_max,
)
from cpf_coordination.acoustic.propagation import (
    band_noise_db,
    noise_spectrum_db,
    thorp_absorption,
    transmission_loss,
)
from cpf_coordination.graph import Graph
from cpf_coordination.links import ConstantDelay, Kinematics, LinkModel, kinematics
from cpf_coordination.loss import BurstChannel, GilbertElliott
from cpf_coordination.packets import Kind, Packet

DT = 0.05
RATE = 1000.0                       # bps: a DATA frame (59 bytes, no header) is 0.472 s
A_DATA, A_ECHO = 59 * 8 / RATE, 35 * 8 / RATE


def config(**kw) -> AcousticConfig:
    modem = ModemParams(kw.pop("bit_rate", RATE), kw.pop("header_bytes", 0), 25.0, 5.0,
                        kw.pop("source_level", 185.0), kw.pop("modulation", "psk"))
    base = dict(sound_speed=1500.0, max_range=10_000.0, max_speed=5.0, modem=modem)
    return AcousticConfig(**{**base, **kw})


def data(k: int, sender: int, receiver: int, seq: int) -> Packet:
    return Packet(stamp=k * DT, sender=sender, receiver=receiver, sequence=seq, kind=Kind.DATA,
                  gamma=0.1 * seq)


def echo(k: int, sender: int, receiver: int, seq: int) -> Packet:
    return Packet(stamp=k * DT, sender=sender, receiver=receiver, sequence=seq, kind=Kind.ECHO,
                  echoed_delay=0.3, data_stamp=0.0)


def still(*positions) -> Kinematics:
    return Kinematics(tuple(tuple(map(float, p)) for p in positions),
                      tuple((0.0, 0.0, 0.0) for _ in positions))


def run(channel: AcousticChannel, sends: dict[int, list[Packet]], steps: int, kin):
    """Submit `sends[k]` at each step k; returns (records, {step: inbox})."""
    records, delivered = [], {}
    for k in range(steps):
        inbox = channel.due(k)
        if inbox:
            delivered[k] = inbox
        channel.submit(k, sends.get(k, []), kin(k) if callable(kin) else kin)
        records += channel.pop_records()
    return records, delivered


def by_outcome(records):
    return {(r.sender, r.receiver, r.sequence): Outcome(r.outcome) for r in records}


# -- propagation -----------------------------------------------------------------------------
def test_mackenzie_reproduces_its_check_value():
    # Mackenzie (1981): T = 25 C, S = 35 ppt, D = 1000 m -> 1550.744 m/s
    assert mackenzie_sound_speed(25.0, 35.0, 1000.0) == pytest.approx(1550.744, abs=5e-4)


def test_arrival_at_a_receiver_moving_along_the_line_of_sight():
    # receiver 1500 m away, receding at v: 1500 + v u = c u -> u = 1500 / (c - v)
    assert arrival_delay((1500.0, 0.0, 0.0), (0.0, 0.0, 0.0), 1500.0) == 1.0
    assert arrival_delay((1500.0, 0.0, 0.0), (3.0, 0.0, 0.0), 1500.0) == pytest.approx(
        1500.0 / 1497.0, rel=1e-15)
    assert arrival_delay((1500.0, 0.0, 0.0), (-3.0, 0.0, 0.0), 1500.0) == pytest.approx(
        1500.0 / 1503.0, rel=1e-15)
    # crossing motion: |(d, v u)| = c u -> u = d / sqrt(c^2 - v^2)
    assert arrival_delay((0.0, 1500.0, 0.0), (4.0, 0.0, 0.0), 1500.0) == pytest.approx(
        1500.0 / math.sqrt(1500.0 ** 2 - 16.0), rel=1e-15)
    assert arrival_delay((0.0, 0.0, 0.0), (1.0, 0.0, 0.0), 1500.0) == 0.0
    assert arrival_delay((1.0, 0.0, 0.0), (1500.0, 0.0, 0.0), 1500.0) == math.inf


def test_two_vehicles_1500_m_apart_delay_is_one_second_plus_airtime():
    channel = AcousticChannel(config(), Graph.from_edges(2, [(0, 1)]), DT, seed=1)
    p = data(0, 0, 1, 1)
    records, delivered = run(channel, {0: [p]}, 40, still((0, 0, 0), (1500, 0, 0)))
    (r,) = records
    assert (r.t_send, r.distance, r.duration) == (0.0, 1500.0, A_DATA)
    assert r.t_arrive == pytest.approx(1.0 + A_DATA, abs=1e-12)     # 1 s + 472 bits / 1000 bps
    assert Outcome(r.outcome) is Outcome.DELIVERED
    # delivered at the first step at or after the end of the reception
    assert delivered == {math.ceil((1.0 + A_DATA) / DT): {1: [p]}}


def test_receiver_moving_during_the_flight():
    # receiver at 1500 m receding at 3 m/s: the frame arrives 1500 / 1497 s after it leaves
    moving = Kinematics(((0.0, 0.0, 0.0), (1500.0, 0.0, 0.0)), ((0.0,) * 3, (3.0, 0.0, 0.0)))

    def kin(k):     # the receiver's status at t_k: it really moves at 3 m/s
        x = 1500.0 + 3.0 * k * DT
        return Kinematics(((0.0, 0.0, 0.0), (x, 0.0, 0.0)), moving.velocities)
    channel = AcousticChannel(config(), Graph.from_edges(2, [(0, 1)]), DT, seed=1)
    (r,), _ = run(channel, {0: [data(0, 0, 1, 1)]}, 40, kin)
    assert r.t_arrive - r.duration == pytest.approx(1500.0 / 1497.0, abs=1e-12)
    assert r.distance == pytest.approx(1500.0 * 1500.0 / 1497.0, abs=1e-9)


def test_world_velocity_from_the_attitude():
    yaw90 = (math.cos(math.pi / 4), 0.0, 0.0, math.sin(math.pi / 4))   # body x -> world y
    kin = kinematics([(1.0, 2.0, 3.0)], [yaw90], [(2.0, 0.0, 0.5)])
    assert kin.positions == ((1.0, 2.0, 3.0),)
    assert np.allclose(kin.velocities[0], (0.0, 2.0, 0.5), atol=1e-15)


# -- collisions, half-duplex, range ----------------------------------------------------------
def test_two_frames_overlapping_at_a_receiver_are_both_lost():
    # 1 and 2 are 750 m on either side of 0; their frames to 0 overlap there by 0.472 - 0.3 s
    g = Graph.from_edges(3, [(0, 1), (0, 2)])
    kin = still((0, 0, 0), (750, 0, 0), (-750, 0, 0))
    channel = AcousticChannel(config(), g, DT, seed=1)
    records, delivered = run(channel, {0: [data(0, 1, 0, 1)], 6: [data(6, 2, 0, 1)]}, 60, kin)
    assert by_outcome(records) == {(1, 0, 1): Outcome.COLLISION, (2, 0, 1): Outcome.COLLISION}
    assert not delivered and channel.counters.lost == 2
    # 0.5 s apart (> 0.472 s of airtime) they do not overlap: both delivered
    channel = AcousticChannel(config(), g, DT, seed=1)
    records, delivered = run(channel, {0: [data(0, 1, 0, 1)], 10: [data(10, 2, 0, 1)]}, 60, kin)
    assert set(by_outcome(records).values()) == {Outcome.DELIVERED} and len(delivered) == 2


def test_a_frame_to_someone_else_still_collides_at_the_receiver():
    # 2 -> 3 passes vehicle 0 (as close as 1's frame to 0) and garbles 1's frame there
    g = Graph.from_edges(4, [(0, 1), (2, 3), (0, 2)])
    kin = still((0, 0, 0), (750, 0, 0), (-750, 0, 0), (-2250, 0, 0))
    channel = AcousticChannel(config(), g, DT, seed=1)
    records, _ = run(channel, {0: [data(0, 1, 0, 1), data(0, 2, 3, 1)]}, 80, kin)
    assert by_outcome(records) == {(1, 0, 1): Outcome.COLLISION, (2, 3, 1): Outcome.DELIVERED}


def test_a_receiver_that_is_transmitting_loses_the_arrival():
    # 0 -> 1 arrives at 1 during [1.0, 1.472); 1 transmits during [1.0, 1.472): lost there;
    # 1's own frame reaches 0 during [2.0, 2.472), when 0 is quiet: delivered
    channel = AcousticChannel(config(), Graph.from_edges(2, [(0, 1)]), DT, seed=1)
    records, _ = run(channel, {0: [data(0, 0, 1, 1)], 20: [data(20, 1, 0, 1)]}, 80,
                     still((0, 0, 0), (1500, 0, 0)))
    assert by_outcome(records) == {(0, 1, 1): Outcome.HALF_DUPLEX, (1, 0, 1): Outcome.DELIVERED}
    (lost,) = [r for r in records if r.outcome == Outcome.HALF_DUPLEX]
    assert lost.t_arrive == pytest.approx(1.0 + A_DATA)       # it arrived, undecodable


def test_beyond_the_maximum_range_a_frame_never_arrives():
    channel = AcousticChannel(config(max_range=1000.0), Graph.from_edges(2, [(0, 1)]), DT, 1)
    (r,), delivered = run(channel, {0: [data(0, 0, 1, 1)]}, 60, still((0, 0, 0), (1500, 0, 0)))
    assert Outcome(r.outcome) is Outcome.RANGE and math.isnan(r.t_arrive) and not delivered
    assert not channel.holds(data(0, 0, 1, 1))


# -- SNR and frame error rate ----------------------------------------------------------------
def test_sonar_equation_terms_by_hand():
    # Thorp at 10 kHz: 0.11*100/101 + 44*100/4200 + 2.75e-4*100 + 0.003 = 1.187030 dB/km
    assert thorp_absorption(10.0) == pytest.approx(1.187030, abs=1e-6)
    # TL at 2 km, spherical: 20 log10(2000) + 2 * 1.18703 = 66.0206 + 2.37406
    assert transmission_loss(2000.0, 10.0, 2.0) == pytest.approx(68.39466, abs=1e-5)
    # noise: a flat band is the spectral level + 10 log10(B); the model's band level lies
    # between its spectrum at the band edges + 10 log10(B)
    lo, hi = noise_spectrum_db(22.5, 0.5, 5.0), noise_spectrum_db(27.5, 0.5, 5.0)
    assert hi < band_noise_db(25.0, 5.0, 0.5, 5.0) - 10 * math.log10(5000.0) < lo
    cfg = config()
    assert cfg.snr_db(3000.0) == pytest.approx(
        185.0 - 15.0 * math.log10(3000.0) - 3.0 * thorp_absorption(25.0) - cfg.noise_db)


@pytest.mark.parametrize("modulation, ber", [
    ("fsk", lambda e: 0.5 * math.exp(-e / 2)),
    ("psk", lambda e: 0.5 * math.erfc(math.sqrt(e)))])
def test_frame_error_rate_at_a_known_snr_is_the_formula(modulation, ber):
    # SNR 3 dB in a 5 kHz band at 5 kbps: Eb/N0 = 10^0.3 = 1.995
    ebn0 = 10 ** 0.3
    assert bit_error_rate(ebn0, modulation) == pytest.approx(ber(ebn0), rel=1e-15)
    expected = 1.0 - (1.0 - ber(ebn0)) ** 472
    assert frame_error_rate(3.0, 5000.0, 5000.0, 472, modulation) == pytest.approx(expected,
                                                                                   rel=1e-12)


def test_snr_losses_occur_at_the_frame_error_rate():
    # a distance where the FER of a 59-byte frame is about 0.3; frames one per step, no overlap
    cfg = config(bit_rate=10_000.0, source_level=130.0, modulation="fsk")
    bits = 59 * 8
    d = next(x for x in np.arange(100.0, 20_000.0, 1.0) if cfg.frame_error_rate(x, bits) > 0.3)
    fer = cfg.frame_error_rate(float(d), bits)
    channel = AcousticChannel(cfg, Graph.from_edges(2, [(0, 1)]), DT, seed=4)
    n = 3000
    records, _ = run(channel, {k: [data(k, 0, 1, k + 1)] for k in range(n)}, n + 200,
                     still((0, 0, 0), (float(d), 0, 0)))
    lost = sum(r.outcome == Outcome.SNR for r in records)
    assert len(records) == n and {Outcome(r.outcome) for r in records} <= {
        Outcome.SNR, Outcome.DELIVERED}
    assert abs(lost / n - fer) < 4 * math.sqrt(fer * (1 - fer) / n)


# -- the modem queue and TDMA ----------------------------------------------------------------
def test_queue_sends_one_frame_at_a_time_and_keeps_the_newest_data_per_destination():
    g = Graph.from_edges(3, [(0, 1), (0, 2)])
    kin = still((0, 0, 0), (15, 0, 0), (0, 15, 0))
    channel = AcousticChannel(config(), g, DT, seed=1)
    sends = {0: [data(0, 0, 1, 1), data(0, 0, 2, 2), echo(0, 0, 1, 7)],
             2: [data(2, 0, 2, 3)],              # replaces DATA 2 to vehicle 2, still queued
             30: [data(30, 0, 1, 4)]}
    records, _ = run(channel, sends, 80, kin)
    out = {(r.receiver, r.kind, r.sequence): r for r in records}
    assert Outcome(out[(2, 0, 2)].outcome) is Outcome.QUEUE_DROP
    assert math.isnan(out[(2, 0, 2)].t_send)
    # ECHO first, then DATA by destination; DATA 3 took DATA 2's place in the queue
    assert out[(1, 1, 7)].t_send == 0.0
    assert out[(1, 0, 1)].t_send == pytest.approx(A_ECHO)
    assert out[(2, 0, 3)].t_send == pytest.approx(A_ECHO + A_DATA)        # waited 2 frames
    assert out[(1, 0, 4)].t_send == 30 * DT                               # idle modem: at once
    assert channel.counters.lost == 1 and sum(r.outcome == 0 for r in records) == 4


def test_tdma_slot_waits():
    # n = 3, slot 0.5 s, guard 0.1 s: vehicle 1 owns [0.5, 1.0), [2.0, 2.5), ...
    tdma = Tdma(slot=0.5, guard=0.1, n=3)
    a = 59 * 8 / 10_000.0
    assert tdma.next_start(0.0, 1, a) == 0.5
    assert tdma.next_start(0.6, 1, a) == 0.6                  # inside its slot, and it fits
    assert tdma.next_start(0.36, 0, a) == 1.5                 # 0.36 + a + guard > 0.5
    assert tdma.next_start(0.3, 0, a) == 0.3
    g = Graph.from_edges(3, [(0, 1), (1, 2), (0, 2)])
    channel = AcousticChannel(config(bit_rate=10_000.0, tdma=tdma), g, DT, seed=1)
    sends = {0: [data(0, 1, 0, 1), data(0, 1, 2, 2), data(0, 2, 0, 1)], 9: [data(9, 0, 1, 1)]}
    records, _ = run(channel, sends, 80, still((0, 0, 0), (15, 0, 0), (0, 15, 0)))
    out = {(r.sender, r.receiver): r for r in records}
    assert (out[(1, 0)].t_send, out[(1, 0)].mac_wait) == (0.5, 0.5)
    assert out[(1, 2)].t_send == pytest.approx(0.5 + a)        # same slot, right after
    assert out[(1, 2)].mac_wait == pytest.approx(0.0)          # waited behind a frame, not a slot
    assert (out[(2, 0)].t_send, out[(2, 0)].mac_wait) == (1.0, 1.0)
    assert out[(0, 1)].t_send == 1.5 and out[(0, 1)].mac_wait == pytest.approx(1.5 - 0.45)
    assert all(r.outcome == Outcome.DELIVERED for r in records)


def test_queue_wait_bounds_by_hand():
    cfg = config()
    # random access, 2 neighbours: the frame on the air + 2 DATA + 2 ECHO - itself
    assert queue_wait_max(cfg, 2, Kind.ECHO) == pytest.approx(A_DATA + 2 * (A_DATA + A_ECHO)
                                                              - A_ECHO)
    cfg = config(backoff=0.25)
    assert queue_wait_max(cfg, 1, Kind.DATA) == pytest.approx(A_DATA + A_ECHO + 2 * 0.25)
    # TDMA: one DATA per slot (0.6 - 0.1 < 2 frames): 4 slots ahead at most, then the slot
    cfg = config(tdma=Tdma(0.6, 0.1, 3))
    assert queue_wait_max(cfg, 2, Kind.DATA) == pytest.approx(4 * 1.8 + 0.6 - 0.1 - A_DATA)


# -- burst loss ------------------------------------------------------------------------------
@pytest.mark.parametrize("params", [GilbertElliott(0.05, 0.3, 0.01, 0.8),
                                    GilbertElliott(0.01, 0.1, 0.0, 1.0)])
def test_gilbert_elliott_long_run_loss_is_its_stationary_value(params):
    n = 200_000
    chain = BurstChannel(params, [5, 0, 1])
    lost = np.array([chain.lose() for _ in range(n)])
    p, bad = params.stationary_loss, params.bad_fraction
    assert bad == pytest.approx(params.p_good_bad / (params.p_good_bad + params.p_bad_good))
    # asymptotic variance of the mean of the chain's loss indicator (lag-k correlation l^k)
    lam = 1.0 - params.p_good_bad - params.p_bad_good
    var = (p * (1 - p) + 2 * (params.loss_bad - params.loss_good) ** 2 * bad * (1 - bad)
           * lam / (1 - lam)) / n
    assert abs(lost.mean() - p) < 4 * math.sqrt(var)
    # losses come in bursts: a loss follows a loss more often than the average
    assert np.mean(lost[1:][lost[:-1]]) > 1.5 * p


def test_burst_loss_on_the_delay_models_leaves_the_bernoulli_draws_alone():
    g = Graph.from_edges(2, [(0, 1)])
    delays = {(0, 1): ConstantDelay(0.1), (1, 0): ConstantDelay(0.1)}
    plain = LinkModel(g, DT, delays, loss=0.2, seed=3)
    burst = LinkModel(g, DT, delays, loss=0.2, seed=3, burst=GilbertElliott(0.05, 0.3))
    a = [plain.transmit(k, data(k, 0, 1, k + 1), 1) for k in range(4000)]
    b = [burst.transmit(k, data(k, 0, 1, k + 1), 1) for k in range(4000)]
    assert all(y is None for x, y in zip(a, b, strict=True) if x is None)
    extra = sum(x is not None and y is None for x, y in zip(a, b, strict=True)) / 4000
    expected = 0.8 * GilbertElliott(0.05, 0.3).stationary_loss
    assert abs(extra - expected) < 0.05


def test_the_channel_is_deterministic_for_a_seed():
    cfg = config(bit_rate=10_000.0, backoff=0.4, burst=GilbertElliott(0.1, 0.3, 0.0, 0.7))
    g = Graph.from_edges(3, [(0, 1), (0, 2)])
    sends = {k: [data(k, 1, 0, k + 1), data(k, 2, 0, k + 1)] for k in range(0, 2000, 20)}

    def frames(seed):
        channel = AcousticChannel(cfg, g, DT, seed)
        records, _ = run(channel, sends, 2100, still((0, 0, 0), (100, 0, 0), (0, 120, 0)))
        return [repr(r) for r in records], records
    assert frames(3)[0] == frames(3)[0] and frames(3)[0] != frames(4)[0]
    assert {Outcome(r.outcome) for r in frames(3)[1]} >= {Outcome.DELIVERED, Outcome.BURST,
                                                       Outcome.COLLISION}
