# The full-size sensitivity study of PPMP's N_Q and N_P (paper Fig. 5, top right): the paper's measure,
# the mean training return over the first 15,000 env steps of Pendulum, for every point of a 5 x 5 grid,
# 10 seeds each (the paper's ten runs per setting). No pruning: a sensitivity study wants every point's
# whole distribution. The figure's axis values are not in the paper's text; this grid spans the defaults
# (N_Q = 4000, N_P = 1500) from about a quarter to twice or three times.
#   ppmp study studies/sensitivity-paper.yaml -j 16 --storage postgresql://USER@HOST/optuna
study:
  name: ppmp-sensitivity
  sampler: grid
  trials: 25
  seeds: 10
  pruner: none
run:
  env: Pendulum-v1
  agent: ppmp
  budget_steps: 15000
  overrides: {}
search_space:
  n_q: {type: int, values: [1000, 2000, 4000, 6000, 8000]}
  n_p: {type: int, values: [500, 1000, 1500, 3000, 4500]}
