# Results record, part 2 of 5: MountainCarContinuous-v0 (paper Figs. 3 and 4, Mountain Car panels).
#   ppmp, pmp, dcoach x error rates 0 and 0.3 x 3 seeds = 18 cells
#   ddpg and ddpg-authors x 3 seeds = 6 cells
# 30 episodes: the authors' logs separate PMP from DDPG by about episode 20. An episode that does not reach
# the flag runs to the 999-step limit, so DDPG cells are the long ones.
agents: [ppmp, pmp, ddpg, ddpg-authors, dcoach]
envs: [MountainCarContinuous-v0]
error_rates: [0.0, 0.3]
seeds: [0, 1, 2]
episodes: 30
eval_every: 5
eval_episodes: 3
