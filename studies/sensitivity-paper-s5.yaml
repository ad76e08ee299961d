# The sensitivity study of PPMP's N_Q and N_P at the paper's budget (issue 25): the paper's measure, the mean
# training return over the first 15,000 env steps of Pendulum, on a 3 x 3 grid with 5 seeds per point, no
# pruning. The 5 x 5 x 10 file (sensitivity-paper.yaml) takes about 3.5 h on 2 cores; this one about 35 min.
# The points span the defaults (N_Q = 4000, N_P = 1500) from a quarter to two or three times, as its corners.
# Recorded in docs/results/sensitivity-paper-s5/:
#   ppmp study studies/sensitivity-paper-s5.yaml -j 2 --out docs/results/sensitivity-paper-s5
# The rule that judges it is studies/claims.py's as committed with this file: "N_Q and N_P need no careful
# tuning" holds when the bootstrap CI of the spread of the trial means (max - min) lies within 10% of
# R_oracle - R_random (reports/normalization.json), does not hold when its lower end is beyond, and is
# inconclusive otherwise.
study:
  name: ppmp-sensitivity-paper-s5
  sampler: grid
  trials: 9
  seeds: 5
  pruner: none
run:
  env: Pendulum-v1
  agent: ppmp
  budget_steps: 15000
  overrides: {}
search_space:
  n_q: {type: int, values: [1000, 4000, 8000]}
  n_p: {type: int, values: [500, 1500, 4500]}
