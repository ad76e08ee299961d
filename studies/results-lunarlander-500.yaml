# Results record at the paper's budget, LunarLanderContinuous-v3 (issue 25): the paper's 500 episodes, 5 seeds,
# for the cells the claims need: ppmp, pmp, ddpg and dcoach with the oracle, and ppmp and pmp taught by the
# partial oracle (flies, cannot land; claim 7). 30 cells; the dry run says at most 8.1 h on 2 cores (a
# lander that hovers runs each episode to its 1000-step limit), so it was recorded over several sittings into
# docs/results/results-lunarlander-500/ (then docs/results/paper-scale/, until every cell was in) and resumes from
# that committed record alone:
#   ppmp grid studies/results-lunarlander-500.yaml -j 2 --record docs/results/results-lunarlander-500
# A subset runs first with the same cell keys, e.g. claim 7's cells:
#   ... --set agents=[ppmp] --set partial.agents=[ppmp]
# Made at the Pendulum part's commit (d689504). The rules that judge it are studies/claims.py's as committed at
# d689504; nothing in them was changed after any of its cells ran. It takes the place of the 100-episode parts
# (results-lunarlander*, 3 seeds; now in docs/results/earlier/).
agents: [ppmp, pmp, ddpg, dcoach]
envs: [LunarLanderContinuous-v3]
error_rates: [0.0]
seeds: [0, 1, 2, 3, 4]
episodes: 500
eval_every: 20
eval_episodes: 3
partial:
  envs: [LunarLanderContinuous-v3]
  agents: [ppmp, pmp]
