# The delay-stability map of law (25): maximum link delay x k2 x estimator model on the
# 5-AUV line graph (scenarios/auv5_line_delay.yaml, whose delays are per-direction sinusoids
# between 0.2 and 1.5 s). `max_delay` is a derived axis: every direction keeps its own period
# and phase and its minimum of 0.2 s, and reaches max_delay (base = (0.2 + max_delay)/2,
# amplitude = (max_delay - 0.2)/2); tau_bar = max_delay - 0.15 s, the largest asymmetry
# (max_delay - 0.2 s) + dt, the least the loader accepts. max_delay = 1.5 is the scenario.
# The scenario's own 1000 s (so its `late` window [900, 1000) tells bounded from slowly
# growing); a cell stops at its divergence (stop_on_divergence: the cell is then failed,
# with its summary). 30 cells, ~5 min on 2 cores:
#     scripts/sweep.sh sweeps/stability_auv5.yaml
name: stability_auv5
description: Maximum delay x k2 x estimator on auv5_line_delay, law (25) (30 cells).
scenario: ../scenarios/auv5_line_delay.yaml
set: {t_final: 1000}
stop_on_divergence: true
grid:
  communication.estimator: [reference, last_rate]
  coordination.k2: [0.4, 0.8, 1.6]
  max_delay:                        # a derived axis: each value sets tau_bar and 16 delay keys
    values: [0.5, 1.0, 1.5, 2.0, 2.5]
    set:
      links.tau_bar: [0.35, 0.85, 1.35, 1.85, 2.35]
      links.directed.auv1->auv2.base: [0.35, 0.6, 0.85, 1.1, 1.35]
      links.directed.auv1->auv2.amplitude: [0.15, 0.4, 0.65, 0.9, 1.15]
      links.directed.auv2->auv1.base: [0.35, 0.6, 0.85, 1.1, 1.35]
      links.directed.auv2->auv1.amplitude: [0.15, 0.4, 0.65, 0.9, 1.15]
      links.directed.auv2->auv3.base: [0.35, 0.6, 0.85, 1.1, 1.35]
      links.directed.auv2->auv3.amplitude: [0.15, 0.4, 0.65, 0.9, 1.15]
      links.directed.auv3->auv2.base: [0.35, 0.6, 0.85, 1.1, 1.35]
      links.directed.auv3->auv2.amplitude: [0.15, 0.4, 0.65, 0.9, 1.15]
      links.directed.auv3->auv4.base: [0.35, 0.6, 0.85, 1.1, 1.35]
      links.directed.auv3->auv4.amplitude: [0.15, 0.4, 0.65, 0.9, 1.15]
      links.directed.auv4->auv3.base: [0.35, 0.6, 0.85, 1.1, 1.35]
      links.directed.auv4->auv3.amplitude: [0.15, 0.4, 0.65, 0.9, 1.15]
      links.directed.auv4->auv5.base: [0.35, 0.6, 0.85, 1.1, 1.35]
      links.directed.auv4->auv5.amplitude: [0.15, 0.4, 0.65, 0.9, 1.15]
      links.directed.auv5->auv4.base: [0.35, 0.6, 0.85, 1.1, 1.35]
      links.directed.auv5->auv4.amplitude: [0.15, 0.4, 0.65, 0.9, 1.15]
plots:
  stability: {x: max_delay, y: coordination.k2, panels: [communication.estimator]}
  heatmaps:
    - {x: max_delay, y: coordination.k2, panels: [communication.estimator],
       values: [late.coord_error_max, tx_total]}
  tradeoff: false
