# The five trigger policies on the paper's scenario over their parameter ranges: the tuning
# grid behind the README's "Five trigger policies" table (each of its paper_auv3 rows is a
# cell here; the fairness rule picks it from results.csv). epsilon = 1/sqrt(c) = 0.5, so the
# ranges are decaying c0 in {0.2, 0.5, 1, 2} eps, c1 in {0, 2, 6} eps, alpha in {0.02, 0.1};
# relative beta in {0.02 ... 0.5}, eps_min in {0.2, 0.5, 1, 2} eps; period in {0.25 ... 10} s;
# fixed c in {1, 2, 4, 16, 64}. The scenario has no noise, loss or random delay: one seed.
#     scripts/sweep.sh sweeps/policies_paper.yaml        (56 cells, ~2.5 min on 2 cores)
name: policies_paper
description: The five trigger policies on paper_auv3 over their parameter ranges (56 cells).
scenario: ../scenarios/paper_auv3.yaml
cases:
  - label: fixed
    communication.trigger.policy: fixed
    grid:
      communication.c: [1.0, 2.0, 4.0, 16.0, 64.0]
  - label: decaying
    communication.trigger.policy: decaying
    grid:
      communication.trigger.c0: [0.1, 0.25, 0.5, 1.0]
      communication.trigger.c1: [0.0, 1.0, 3.0]
      communication.trigger.alpha: [0.02, 0.1]
  - label: relative
    communication.trigger.policy: relative
    grid:
      communication.trigger.beta: [0.02, 0.05, 0.1, 0.2, 0.5]
      communication.trigger.eps_min: [0.1, 0.25, 0.5, 1.0]
  - label: periodic
    communication.trigger.policy: periodic
    grid:
      communication.trigger.period: [0.25, 0.5, 1.0, 2.0, 5.0, 10.0]
  - label: every_step
    communication.trigger.policy: every_step
seeds: [1]
plots:
  tradeoff:
    x: tx_total
    y: [settle.coord_error_max, slowdown.coord_error_max, recover.coord_error_max]
    series: trigger_policy
