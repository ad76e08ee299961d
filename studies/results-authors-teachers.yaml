# Does the authors' teacher move anything on Pendulum and MountainCar (issue 34)? ppmp and dcoach taught by the
# authors' oracle networks (--expert authors), 3 seeds, at the budgets of results-pendulum-s10 and
# results-mountaincar-s10 (60 and 30 episodes), whose seeds 0-2 of the same cells with the analytic experts
# are the comparison:
#   ppmp grid studies/results-authors-teachers.yaml -j 2 --record docs/results/results-authors-teachers
# Judged by studies/rules-v2.md's equivalence rule (G3): final return, analytic minus authors' teacher, within
# the env's margin or not. Dry run: at most 251,820 training env steps, at most 7 min with 2 workers.
agents: [ppmp, dcoach]
envs: [Pendulum-v1, MountainCarContinuous-v0]
expert: authors
error_rates: [0.0]
seeds: [0, 1, 2]
episodes: {Pendulum-v1: 60, MountainCarContinuous-v0: 30}
eval_every: 5
eval_episodes: 3
