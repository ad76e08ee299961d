# Results record, part 4 of 5: LunarLanderContinuous-v3, the other agents at error 0:
#   pmp, ddpg-authors and dcoach with the oracle, and pmp and dcoach taught by the partial oracle, 3 seeds each.
# Same episodes and cadence as results-lunarlander.yaml, so the two parts report together.
agents: [pmp, ddpg-authors, dcoach]
envs: [LunarLanderContinuous-v3]
error_rates: [0.0]
seeds: [0, 1, 2]
episodes: 100
eval_every: 10
eval_episodes: 3
partial:
  envs: [LunarLanderContinuous-v3]
  agents: [pmp, dcoach]
