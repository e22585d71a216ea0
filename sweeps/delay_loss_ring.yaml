# epsilon x delay x loss on the delayed strict-feedback ring (scenarios/strict_feedback_delay.yaml):
# the eq. (21) protocol (unicast, delay echo, agreed switch at t_k + 2 tau_k + tau_bar) under a
# tighter or looser threshold epsilon = 1/sqrt(c), the scenario's delays scaled by 0.5, 1, 2
# (every direction's sinusoid: base and amplitude; tau_bar = 0.35 s x scale + 0.05 s, above
# the loader's minimum of the largest asymmetry + dt), and packet loss (seeded per link
# direction, hence three seeds). 108 cells of 120 s, ~3 min on 2 cores:
#     scripts/sweep.sh sweeps/delay_loss_ring.yaml
name: delay_loss_ring
description: epsilon x delay scale x loss on strict_feedback_delay (108 cells).
scenario: ../scenarios/strict_feedback_delay.yaml
grid:
  epsilon:                          # a derived axis: each value sets communication.c
    values: [0.01, 0.02, 0.05]
    set:
      communication.c: [10000.0, 2500.0, 400.0]
  delay_scale:                      # x the scenario's delays (1: as the scenario has them)
    values: [0.5, 1.0, 2.0]
    set:
      links.tau_bar: [0.225, 0.4, 0.75]
      links.directed.a0->a1.base: [0.125, 0.25, 0.5]
      links.directed.a0->a1.amplitude: [0.05, 0.1, 0.2]
      links.directed.a1->a0.base: [0.1, 0.2, 0.4]
      links.directed.a1->a0.amplitude: [0.04, 0.08, 0.16]
      links.directed.a1->a2.base: [0.15, 0.3, 0.6]
      links.directed.a1->a2.amplitude: [0.05, 0.1, 0.2]
      links.directed.a2->a1.base: [0.175, 0.35, 0.7]
      links.directed.a2->a1.amplitude: [0.025, 0.05, 0.1]
      links.directed.a2->a3.base: [0.075, 0.15, 0.3]
      links.directed.a2->a3.amplitude: [0.025, 0.05, 0.1]
      links.directed.a3->a2.base: [0.1, 0.2, 0.4]
      links.directed.a3->a2.amplitude: [0.05, 0.1, 0.2]
      links.directed.a3->a0.base: [0.2, 0.4, 0.8]
      links.directed.a3->a0.amplitude: [0.075, 0.15, 0.3]
      links.directed.a0->a3.base: [0.15, 0.3, 0.6]
      links.directed.a0->a3.amplitude: [0.05, 0.1, 0.2]
  links.loss: [0.0, 0.05, 0.1, 0.2]
seeds: [1, 2, 3]
plots:
  tradeoff: {x: tx_total, y: [slowdown.coord_error_max, recover.coord_error_max], series: epsilon}
  heatmaps:
    - {x: links.loss, y: delay_scale, panels: [epsilon],
       values: [recover.coord_error_max, slowdown.coord_error_max, tx_total]}
  stability: false
