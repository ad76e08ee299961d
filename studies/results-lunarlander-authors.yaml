# Results record under the paper's conditions on LunarLander (issue 34): the authors' oracle network
# (harness/teachers/authors.py, --expert authors) in the authors' LunarLander (LunarLanderContinuousAuthors-v2:
# gym 0.10.5's height scaling, harness/authors_lander.py), the paper's 500 episodes, 5 seeds:
#   ppmp grid studies/results-lunarlander-authors.yaml -j 2 --record docs/results/results-lunarlander-authors
# ppmp, pmp, dcoach and dcoach-authors with the oracle, ddpg-authors without a teacher: 25 cells. No partial
# section: the authors' code had one LunarLander oracle, this network, and in their env it flies and seldom
# lands (79 +- 74 over 30 rollouts, 9 at rest; docs/fidelity/authors-teachers/), the paper's "oracle that only
# knows how to fly"; so the oracle cells are claim 7's cells too. A subset runs first with the same cell keys:
#   ... --set agents=[dcoach,dcoach-authors]
# Judged by studies/rules-v2.md (and v1, studies/claims.py), both committed before its first cell.
# Dry run (harness/measured_rates.json, 2 workers): at most 12,500,000 training env steps, at most 6.7 h (the
# 500-episode v3 part took 5.0 h of grid wall time for 30 cells: landed episodes end early).
agents: [ppmp, pmp, ddpg-authors, dcoach, dcoach-authors]
envs: [LunarLanderContinuousAuthors-v2]
expert: authors
error_rates: [0.0]
seeds: [0, 1, 2, 3, 4]
episodes: 500
eval_every: 20
eval_episodes: 3
