# The paper's grid (Scholten, Wout, Celemin, Kober: PPMP), 450 cells:
#   ppmp, pmp, dcoach x 3 envs x error rates 0, 0.1, 0.2, 0.3 x 10 seeds = 360 cells
#   ddpg and ddpg-authors (no feedback: once per env and seed, no teacher) x 3 envs x 10 seeds = 60 cells
#     ddpg has PPMP's learning rates and tau; ddpg-authors the authors' baseline (critic lr 0.001,
#     tau 0.001), the DDPG of the paper's figures: both, so the confound shows.
#   partial oracle (can fly, cannot land) on LunarLander, error rate 0 x 10 seeds x 3 agents = 30 cells
# Episodes as in the paper: 200 for Pendulum and Mountain Car, 500 for Lunar Lander.
# This is days of CPU time (estimate in docs/guide/grids.md); run it on many cores or a Ray cluster:
#   ppmp grid studies/paper.yaml -j 16
#   ppmp grid studies/paper.yaml --executor ray --ray-address auto   (workers never open the store)
# It is resumable: started again, it skips every cell that already has a FINISHED run.
#
# Keys (every one is validated before anything runs; `--set KEY.PATH=VALUE` edits any of them from the
# command line, e.g. ppmp grid studies/paper.yaml --set seeds=[0,1] --set overrides.ppmp.n_q=2000):
#   agents, envs, error_rates, seeds   the axes; an agent that takes no feedback ignores error_rates
#   episodes                           one number, or a map with an entry for every env
#   run settings                       every field of RunConfig that is not an axis (harness/config.py;
#                                      the same settings as `ppmp run`'s flags, with their defaults):
#     eval_every, eval_episodes          greedy evaluation cadence (defaults 5 and 3)
#     max_episode_steps                  the episodes' time limit in place of the env's, shorter or longer
#                                        (gymnasium's max_episode_steps; default: the env's)
#     checkpoint                         save each cell's final networks (default true)
#     preset                             a set of switches for every cell (authors: as the authors'
#                                        code did; human-like: a teacher fitted to the authors'
#                                        participants, Pendulum only; `ppmp agents` lists them)
#     env_kwargs                         keyword arguments of gymnasium.make (better given per env)
#   error_model                        vector (negate h, the reference code) or per_dim (default vector)
#   expert                             the oracle's expert: analytic (default) or authors (the authors'
#                                      trained networks, harness/teachers/authors.py)
#   overrides                          per agent name: agent config fields (see `ppmp agents`), e.g.
#                                        ppmp: {n_q: 2000}
#                                      and under an env id, fields for that env's cells (over the agent's):
#                                        ppmp: {n_q: 2000, MountainCarContinuous-v0: {n_p: 100}}
#                                      per env id: any run setting, for that env's cells, e.g.
#                                        MountainCarContinuous-v0: {eval_every: 10}
#                                        Pendulum-v1: {env_kwargs: {g: 9.81}}
#   partial                            extra cells taught by the partial oracle: envs (each one of the
#                                      grid's envs, with a partial oracle), agents (that take feedback),
#                                      error_rates (default [0.0]), seeds (default the grid's)
#   imports                            modules to import first (they may register custom envs/agents);
#                                      an env id may also be module:id (gymnasium's convention)
#   teachers                           teacher-model axis for agents that take feedback, crossed with
#                                      the error rates: [oracle, {delay: 8}, {lapses: {on: 0.9}}, ...]
#                                      (default [oracle]; studies/teachers.yaml is an example)
#   variants                           named override sets, one grid pass each, tagged `variant`:
#                                      {NAME: {preset, agent: {fields}, teacher: {error_model, resolution,
#                                      amount, end, span, zero_feedback}, agents: [subset], seeds: [...]}}
#                                      (studies/fidelity-*.yaml are examples)
agents: [ppmp, pmp, ddpg, ddpg-authors, dcoach]
envs: [Pendulum-v1, MountainCarContinuous-v0, LunarLanderContinuous-v3]
error_rates: [0.0, 0.1, 0.2, 0.3]
seeds: [0, 1, 2, 3, 4, 5, 6, 7, 8, 9]
episodes:
  Pendulum-v1: 200
  MountainCarContinuous-v0: 200
  LunarLanderContinuous-v3: 500
# Greedy evaluations (no noise, no feedback) every 5 training episodes, 3 episodes each.
eval_every: 5
eval_episodes: 3
# "PPMP learns to land, and thereby outperforms the oracle that only knows how to fly."
partial:
  envs: [LunarLanderContinuous-v3]
  agents: [ppmp, pmp, dcoach]
  error_rates: [0.0]
