# Section III of Aguiar & Pascoal (CDC 2007): agents in strict-feedback form (relative degree
# one), closed by the backstepping maneuvering PF controller (cpf_vehicle.strict_feedback),
# coordinated by the neighbouring rule (18) with logic-based communication, no delay.
# Four planar agents on concentric circles (radii 5, 7.5, 10, 12 m, period 2 pi: gamma is the
# polar angle in rad), ring graph a0-a1-a2-a3-a0; formation: all gamma equal (the agents line
# up along a common radial line, as in the paper's AUV scenario).
# For t in [40, 60) s agent a1 can only progress with gamma_dot = 0.02 rad/s (v_r = 0.1) and does
# not tell its neighbours; the `reference` estimator model then mis-predicts it and its
# transmission rate rises (about 10 packets/s), while the others keep communicating rarely.
# Typical figures (in-process, about 2 s wall): tx_total 265 (1.1 % of per-step broadcast),
# 0 estimate-bound violations; `settle`: 3 packets, coordination error <= 0.04;
# `slowdown`: 211 packets, coordination error up to 1.8; `recover`: no packet, coordination
# error 0.025-0.035 and PF error 0.038 (flat: a residual of order epsilon = 0.02 per estimate,
# the price of not communicating).
name: strict_feedback_ring
description: Four strict-feedback agents on concentric circles, ring graph, no delay; agent a1 slowed down during [40, 60) s.
dt: 0.02
t_final: 120.0
seed: 1
v_r: 0.1                      # formation speed (rad/s of gamma): one revolution in about 63 s
graph:
  edges: [[a0, a1], [a1, a2], [a2, a3], [a3, a0]]   # the ring; lambda_2(L) = 2
formation: {a0: 0.0, a1: 0.0, a2: 0.0, a3: 0.0}     # all gamma equal: a common radial line
coordination:
  k: 0.15                     # k_i of (18): disagreement modes decay as exp(-k lambda t), k lambda_2 = 0.3/s
communication:
  estimator: reference        # D2: predicted rate = transmitted v_r + v_tilde + omega_bar
  c: 2500.0                   # epsilon_i = 1/sqrt(c_i) = 0.02 rad: the bound (10) on |gamma_hat - gamma|
links:
  delay: {model: none}        # broadcast protocol: a packet reaches every neighbour at the next step
  loss: 0.0
agents:
  - name: a0
    model: strict_feedback
    path: {type: circle, radius: 5.0, period: 6.283185307179586}
    initial: {x1: [2.48, -1.69], gamma: closest}     # D8: gamma(0) = closest path point
    controller: {k1: 1.0, k2: 1.5, update_law: tracking}
  - name: a1
    model: strict_feedback
    path: {type: circle, radius: 7.5, period: 6.283185307179586}
    initial: {x1: [8.29, 3.50], gamma: closest}
    controller: {k1: 1.0, k2: 1.5, update_law: tracking}
  - name: a2
    model: strict_feedback
    path: {type: circle, radius: 10.0, period: 6.283185307179586}
    initial: {x1: [8.33, -1.69], gamma: closest}
    controller: {k1: 1.0, k2: 1.5, update_law: tracking}
  - name: a3
    model: strict_feedback
    path: {type: circle, radius: 12.0, period: 6.283185307179586}
    initial: {x1: [10.71, 9.02], gamma: closest}
    controller: {k1: 1.0, k2: 1.5, update_law: tracking}
events:
  - {type: limit_gamma_rate, agent: a1, t0: 40.0, t1: 60.0, rate: 0.02}
windows:                      # half-open [t0, t1)
  settle: [20.0, 40.0]
  slowdown: [40.0, 60.0]
  recover: [90.0, 120.0]
