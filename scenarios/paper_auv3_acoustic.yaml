# The paper's run (paper_auv3.yaml: Aguiar & Pascoal, CDC 2007, Section IV.A) over a shared
# underwater acoustic channel instead of an instantaneous link: range-dependent propagation at
# the speed of sound, the modem's airtime, one frame at a time per vehicle, half-duplex, TDMA,
# collisions, SNR-dependent and burst loss (docs/acoustic.md). The delayed protocol (unicast
# DATA, delay echo, agreed switch at t_k + 2 tau_k + tau_bar) runs over it unchanged.
#
# Modem: a WHOI Micro-Modem class modem in its PSK mode. Freitag et al., "The WHOI
# Micro-Modem: an acoustic communications and navigation system for multiple platforms",
# OCEANS 2005, and acomms.whoi.edu/micro-modem: 80-5400 bps; PSK "Rate 5" has a burst rate of
# about 5000 bps in a 5 kHz band (FH-FSK: 80 bps in 4 kHz); the standard band is centred at
# 25 kHz. The source level, 185 dB re 1 uPa at 1 m, is an assumption in the middle of the
# 180-190 dB of this class of modem and transducer, not a datasheet figure. The 8-byte modem
# header (addresses, type, length, CRC) is an assumption too. Frames: DATA 59 + 8 = 67 bytes
# (0.1072 s at 5000 bps), ECHO 35 + 8 = 43 bytes (0.0688 s) (docs/interfaces.md, wire encoding).
#
# MAC: TDMA, one slot of 0.16 s per vehicle (one DATA frame plus a 0.05 s guard; cycle 0.48 s).
# The guard covers the propagation time up to 75 m; the vehicles here stay within 20 m of each
# other, so the slots never collide. `--set links.acoustic.tdma=null --set
# links.acoustic.backoff=0.3` gives random access (ALOHA with a seeded backoff) instead.
#
# tau_bar is left out: the loader derives it (2.01 s here) from the longest echo wait in the
# queue (four frames ahead at one per cycle, then the slot), the airtimes, the vehicles'
# speed bound and dt; tau_max (2.70 s, the echo timeout's basis) adds the 1000 m range / c.
name: paper_auv3_acoustic
description: The paper's three AUVs over an acoustic channel (WHOI Micro-Modem class PSK modem, 5000 bps, 25 kHz, TDMA).
dt: 0.05
t_final: 400.0
seed: 1
v_r: 1.0                      # formation speed (gamma per second): one revolution in T = 400 s
graph:
  edges: [[auv1, auv2], [auv1, auv3]]
formation: {auv1: 0.0, auv2: 0.0, auv3: 0.0}   # all gamma equal: a common radial line
coordination:
  k: 0.2                      # k_i of (25)
  k2: 0.5                     # k2_i of (25)
communication:
  estimator: reference        # D2: predicted rate = transmitted v_r
  c: 4.0                      # epsilon_i = 1/sqrt(c_i) = 0.5
  c_dot: 0.0                  # D3 default
links:
  medium: acoustic
  acoustic:
    # coastal water: Mackenzie (1981) at 12 C, 35 ppt, 20 m depth -> c = 1497.15 m/s
    sound_speed: {temperature: 12.0, salinity: 35.0, depth: 20.0}
    max_range: 1000.0         # hard maximum range (m) of the modem
    max_speed: 5.0            # m/s, bound on every vehicle's speed (the transient peaks at 3.9)
    spreading: 1.5            # practical spreading, TL = 15 log10(d) + alpha(f) d
    noise: {shipping: 0.5, wind: 5.0}   # Wenz-curve ambient noise (Coates 1989)
    modem: {bit_rate: 5000.0, header_bytes: 8, carrier_khz: 25.0, bandwidth_khz: 5.0,
            source_level: 185.0, modulation: psk}
    tdma: {slot: 0.16, guard: 0.05}
agents:
  - name: auv1
    model: auv
    vehicle: sirene
    path: {type: helix, radius: 20.0, period: 400.0, phase: -2.356194490192345, climb: 0.05}
    initial: {position: [10.0, -15.0, -5.0], gamma: 0.0}
    controller: {delta1: -1.0, k1: 0.3, e_max: 1.5, k2: 1.0, update_law: tracking}
  - name: auv2
    model: auv
    vehicle: sirene
    path: {type: helix, radius: 15.0, period: 400.0, phase: -2.356194490192345, climb: 0.05}
    initial: {position: [5.0, 0.0, 0.0], gamma: 0.0}
    controller: {delta1: -1.0, k1: 0.3, e_max: 1.5, k2: 1.0, update_law: tracking}
  - name: auv3
    model: auv
    vehicle: sirene
    path: {type: helix, radius: 25.0, period: 400.0, phase: -2.356194490192345, climb: 0.05}
    initial: {position: [20.0, -25.0, 5.0], gamma: 0.0}
    controller: {delta1: -1.0, k1: 0.3, e_max: 1.5, k2: 1.0, update_law: tracking}
events:
  - {type: limit_gamma_rate, agent: auv1, t0: 150.0, t1: 250.0, rate: 0.1}
windows:
  settle: [100.0, 150.0]
  slowdown: [150.0, 250.0]
  recover: [300.0, 400.0]
