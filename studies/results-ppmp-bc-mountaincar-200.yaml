# ppmp-bc at the paper's 200 episodes on MountainCarContinuous-v0 (issue 35, beyond the paper): judged by studies/rules-ppmp-bc.md
# against the ppmp, pmp, ddpg and dcoach cells of results-mountaincar-200 (same seeds), both committed before its
# first cell. Run after the paper's cells:
#   ppmp grid studies/results-ppmp-bc-mountaincar-200.yaml -j 2 --record docs/results/results-ppmp-bc-mountaincar-200
# Dry run: at most 3,996,000 training env steps, at most 3.0 h with 2 workers (a car at the flag ends early).
agents: [ppmp-bc]
envs: [MountainCarContinuous-v0]
error_rates: [0.0, 0.3]
seeds: [0, 1, 2, 3, 4, 5, 6, 7, 8, 9]
episodes: 200
eval_every: 5
eval_episodes: 3
