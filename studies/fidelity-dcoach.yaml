# D-COACH: the harness's Adam variant (`dcoach`) against the cited code (`dcoach-authors`), with
# today's feedback schedule and with the schedule of the authors' D-COACH logs (linear from
# episode 1 to 0 at episode 97, amount 0.3 on Pendulum: docs/authors-schedule.md). Oracle error
# rates 0 and 0.2.
# Fast: D-COACH trains no critic (about 5 CPU-minutes in all on this machine).
agents: [dcoach, dcoach-authors]
envs: [Pendulum-v1]
error_rates: [0.0, 0.2]
seeds: [0, 1, 2]
episodes: 60
variants:
  default: {}
  schedule=authors: {teacher: {amount: 0.3, end: 97, span: 97}}
