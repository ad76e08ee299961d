# Results record at the paper's budget, LunarLanderContinuous-v3 at 30% erroneous feedback (issue 25): ppmp, pmp
# and dcoach with the oracle at error 0.3, the paper's 500 episodes, 3 seeds (the issue's "at least 3 if the
# budget allows"): 9 cells. Recorded cell by cell into docs/results/results-lunarlander-errors-500/ (then
# docs/results/paper-scale/, until every cell was in); results-lunarlander-500's error-0 cells are the other side of
# claim 4's drop:
#   ppmp grid studies/results-lunarlander-errors-500.yaml -j 2 --record docs/results/results-lunarlander-errors-500
# Made at the Pendulum part's commit (d689504). The rules that judge it are studies/claims.py's as committed at
# d689504; nothing in them was changed after any of its cells ran.
agents: [ppmp, pmp, dcoach]
envs: [LunarLanderContinuous-v3]
error_rates: [0.3]
seeds: [0, 1, 2]
episodes: 500
eval_every: 20
eval_episodes: 3
