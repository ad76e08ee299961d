# Results record round 3, Pendulum-v1 at the paper's 200 episodes and 10 seeds (issue 35): the cells of
# results-pendulum-s10 (ppmp, pmp, dcoach x error rates 0, 0.1, 0.2, 0.3; ddpg, ddpg-authors), 140 cells.
# Recorded in docs/results/results-pendulum-200/ as cells finish, and resumes from that committed record alone:
#   ppmp grid studies/results-pendulum-200.yaml -j 2 --record docs/results/results-pendulum-200
# Judged by studies/rules-v2.md (and v1, studies/claims.py), both committed before its first cell.
# Dry run (harness/measured_rates.json, 2 workers): at most 5,600,000 training env steps, at most 2.7 h (the
# 60-episode part took 53 min against its 49-minute estimate).
agents: [ppmp, pmp, ddpg, ddpg-authors, dcoach]
envs: [Pendulum-v1]
error_rates: [0.0, 0.1, 0.2, 0.3]
seeds: [0, 1, 2, 3, 4, 5, 6, 7, 8, 9]
episodes: 200
eval_every: 5
eval_episodes: 3
