# Five of the paper's AUVs on a line graph auv1-auv2-auv3-auv4-auv5, over links with
# per-direction sinusoidal delays between 0.2 and 1.5 s (no loss), AUV 1 slowed down during
# [150, 250) s as in the paper. With the `reference` estimator (the default here) law (25)
# stays bounded; with dead reckoning it goes unstable under these delays:
#     scripts/run_scenario.sh scenarios/auv5_line_delay.yaml --set communication.estimator=last_rate
# is reported "diverged": true (docs/coordination.md, "Divergence").
name: auv5_line_delay
description: Five AUVs on a line graph over delayed links (0.2-1.5 s); AUV 1 slowed down during [150, 250) s.
dt: 0.05
t_final: 1000.0
seed: 1
v_r: 1.0
graph:
  edges: [[auv1, auv2], [auv2, auv3], [auv3, auv4], [auv4, auv5]]
formation: {auv1: 0.0, auv2: 0.0, auv3: 0.0, auv4: 0.0, auv5: 0.0}
coordination:
  k: 0.2                      # k_i of (25)
  k2: 0.8                     # k2_i of (25)
communication:
  estimator: reference        # --set communication.estimator=last_rate: law (25) diverges
  c: 4.0                      # epsilon = 0.5
links:
  delay: {model: sinusoid, base: 0.85, amplitude: 0.65, period: 10.0}   # 0.2-1.5 s
  tau_bar: 1.35               # >= largest asymmetry 1.3 s + dt (the loader checks it)
  directed:                   # every direction its own period and phase: tau^{ij} != tau^{ji}
    auv1->auv2: {model: sinusoid, base: 0.85, amplitude: 0.65, period: 7.0, phase: 0.0}
    auv2->auv1: {model: sinusoid, base: 0.85, amplitude: 0.65, period: 11.0, phase: 1.3}
    auv2->auv3: {model: sinusoid, base: 0.85, amplitude: 0.65, period: 13.0, phase: 2.1}
    auv3->auv2: {model: sinusoid, base: 0.85, amplitude: 0.65, period: 5.0, phase: 0.7}
    auv3->auv4: {model: sinusoid, base: 0.85, amplitude: 0.65, period: 9.0, phase: 3.0}
    auv4->auv3: {model: sinusoid, base: 0.85, amplitude: 0.65, period: 6.0, phase: 4.2}
    auv4->auv5: {model: sinusoid, base: 0.85, amplitude: 0.65, period: 17.0, phase: 5.1}
    auv5->auv4: {model: sinusoid, base: 0.85, amplitude: 0.65, period: 8.0, phase: 2.6}
  loss: 0.0
agents:
  - name: auv1
    model: auv
    vehicle: sirene
    path: {type: helix, radius: 15.0, period: 400.0, phase: -2.356194490192345, climb: 0.05}
    initial: {position: [5.0, 0.0, 0.0], gamma: 0.0}
  - name: auv2
    model: auv
    vehicle: sirene
    path: {type: helix, radius: 20.0, period: 400.0, phase: -2.356194490192345, climb: 0.05}
    initial: {position: [10.0, -15.0, -5.0], gamma: 0.0}
  - name: auv3
    model: auv
    vehicle: sirene
    path: {type: helix, radius: 25.0, period: 400.0, phase: -2.356194490192345, climb: 0.05}
    initial: {position: [20.0, -25.0, 5.0], gamma: 0.0}
  - name: auv4
    model: auv
    vehicle: sirene
    path: {type: helix, radius: 30.0, period: 400.0, phase: -2.356194490192345, climb: 0.05}
    initial: {position: [-20.0, -25.0, 0.0], gamma: 0.0}
  - name: auv5
    model: auv
    vehicle: sirene
    path: {type: helix, radius: 35.0, period: 400.0, phase: -2.356194490192345, climb: 0.05}
    initial: {position: [-25.0, -30.0, 0.0], gamma: 0.0}
events:
  - {type: limit_gamma_rate, agent: auv1, t0: 150.0, t1: 250.0, rate: 0.1}
windows:
  settle: [100.0, 150.0]
  slowdown: [150.0, 250.0]
  recover: [300.0, 400.0]
  late: [900.0, 1000.0]
