# Results record, part 3 of 5: LunarLanderContinuous-v3, the cells the paper's claims need most:
#   ppmp with the oracle (error 0) and ddpg, 3 seeds each, and ppmp taught by the partial oracle (can fly,
#   cannot land; paper Fig. 5) with the partial teacher's and the full oracle's own returns drawn beside it.
# 100 episodes (the paper: 500): the authors' logs separate PPMP from DDPG on LunarLander by episode 50-100.
# Episodes last up to 1000 steps (a hovering lander), so LunarLander is split over three parts of at most
# about an hour each on 2 cores; results-lunarlander-more.yaml and results-lunarlander-errors.yaml hold the rest.
agents: [ppmp, ddpg]
envs: [LunarLanderContinuous-v3]
error_rates: [0.0]
seeds: [0, 1, 2]
episodes: 100
eval_every: 10
eval_episodes: 3
partial:
  envs: [LunarLanderContinuous-v3]
  agents: [ppmp]
