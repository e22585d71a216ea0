name: strict_feedback_delay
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
  delay: {model: sinusoid, base: 0.2, amplitude: 0.05, period: 10.0}
  tau_bar: 0.4
  directed:
    a0->a1: {model: sinusoid, base: 0.25, amplitude: 0.1, period: 7.0, phase: 0.0}
    a1->a0: {model: sinusoid, base: 0.2, amplitude: 0.08, period: 11.0, phase: 1.0}
    a1->a2: {model: sinusoid, base: 0.3, amplitude: 0.1, period: 13.0, phase: 2.0}
    a2->a1: {model: sinusoid, base: 0.35, amplitude: 0.05, period: 5.0, phase: 0.5}
    a2->a3: {model: sinusoid, base: 0.15, amplitude: 0.05, period: 9.0, phase: 3.0}
    a3->a2: {model: sinusoid, base: 0.2, amplitude: 0.1, period: 6.0, phase: 4.0}
    a3->a0: {model: sinusoid, base: 0.4, amplitude: 0.15, period: 17.0, phase: 1.5}
    a0->a3: {model: sinusoid, base: 0.3, amplitude: 0.1, period: 8.0, phase: 5.0}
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
