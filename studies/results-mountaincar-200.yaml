# Results record round 3, MountainCarContinuous-v0 at the paper's 200 episodes and 10 seeds (issue 35): the cells
# of results-mountaincar-s10 (ppmp, pmp, dcoach x error rates 0 and 0.3; ddpg, ddpg-authors), 80 cells.
# Recorded in docs/results/results-mountaincar-200/ as cells finish, and resumes from that committed record alone:
#   ppmp grid studies/results-mountaincar-200.yaml -j 2 --record docs/results/results-mountaincar-200
# Judged by studies/rules-v2.md (and v1, studies/claims.py), both committed before its first cell.
# Dry run (harness/measured_rates.json, 2 workers): at most 15,984,000 training env steps, at most 7.7 h; a car
# at the flag ends its episode in about 100 of the 999 steps, so the cells that learn take far less.
agents: [ppmp, pmp, ddpg, ddpg-authors, dcoach]
envs: [MountainCarContinuous-v0]
error_rates: [0.0, 0.3]
seeds: [0, 1, 2, 3, 4, 5, 6, 7, 8, 9]
episodes: 200
eval_every: 5
eval_episodes: 3
