name: strict_feedback_ring
dt: 0.02
t_final: 120.0
seed: 1
v_r: 0.1
graph:
  edges: [[a0, a1], [a1, a2], [a2, a3], [a3, a0]]
coordination:
  k: 0.15
communication:
  estimator: reference
  c: 2500.0
links:
  delay: {model: none}
agents:
  - name: a0
    model: strict_feedback
    path: {type: circle, radius: 5.0, period: 6.283185307179586}
    initial: {x1: [2.48, -1.69], gamma: closest}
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
windows:
  settle: [20.0, 40.0]
  slowdown: [40.0, 60.0]
  recover: [90.0, 120.0]
