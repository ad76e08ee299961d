# ppmp-bc under the paper's conditions on LunarLander (issue 35, beyond the paper): the authors' network in the
# authors' LunarLander, 500 episodes, 5 seeds; judged by studies/rules-ppmp-bc.md against the cells of
# results-lunarlander-authors (same seeds), both committed before its first cell. Run after the paper's cells:
#   ppmp grid studies/results-ppmp-bc-lunarlander-authors.yaml -j 2 --record docs/results/results-ppmp-bc-lunarlander-authors
# Dry run: at most 2,500,000 training env steps, at most 1.9 h with 2 workers.
agents: [ppmp-bc]
envs: [LunarLanderContinuousAuthors-v2]
expert: authors
error_rates: [0.0]
seeds: [0, 1, 2, 3, 4]
episodes: 500
eval_every: 20
eval_episodes: 3
