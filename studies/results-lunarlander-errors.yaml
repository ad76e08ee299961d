# Results record, part 5 of 5: LunarLanderContinuous-v3 with 30 % erroneous feedback (paper Fig. 4):
#   ppmp, pmp and dcoach with the oracle at error rate 0.3, 3 seeds each.
agents: [ppmp, pmp, dcoach]
envs: [LunarLanderContinuous-v3]
error_rates: [0.3]
seeds: [0, 1, 2]
episodes: 100
eval_every: 10
eval_episodes: 3
