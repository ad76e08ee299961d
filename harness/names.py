"""The names the harness writes to the tracking store and reads back: tags, params, metrics, run kinds.

One module so that a writer (loop, grid, orchestrator, studies, human sessions,
reports) and its readers (reports, resume, tests) cannot drift apart. The
values are the store's schema (docs/guide/cli.md, "What a run records"): renaming one
orphans every run already stored, so a rename keeps the old name readable.
The provenance tags (``ppmp.git_commit``, ...) live in harness/provenance.py.
"""

from __future__ import annotations

from collections.abc import Mapping

# -- tags of every training run (harness/loop.py run_tags) -----------------------------------------

AGENT = "agent"
"""Registered agent name (ppmp, dcoach, ddpg, ...)."""
ENV = "env"
"""Gymnasium env id."""
ERROR_RATE = "error_rate"
"""The teacher's erroneous-feedback rate, as ``str(float)``."""
SEED = "seed"
"""The run's master seed."""
TEACHER = "teacher"
"""Teacher kind (oracle, partial, none, human) or the name of a teacher passed in."""
EXPERT = "expert"
"""Whose expert an oracle compared against (TeacherConfig.expert), only where it was not the analytic one."""
TEACHER_MODEL = "teacher.model"
"""Label of the teacher models (delay, noise, ...), ``none`` without any."""
CELL_KEY = "cell_key"
"""Hash of the resolved config: the identity a grid resumes by and reports deduplicate on."""
PRESET = "preset"
"""The preset the run was configured with (only when one was)."""
VARIANT = "variant"
"""A grid variant's name (grids with ``variants``; absent: the default variant)."""

# -- human sessions (harness/human/teach.py, harness/human/server.py) ------------------------------

PARTICIPANT = "participant"
"""Who taught a human session (a browser study's: the participant's pseudonym, never the id or link)."""
PHASE = "phase"
"""Session phase: demo, practice or recorded."""
REPLAY_OF = "replay_of"
"""Run id of the session a replay run re-ran (a replay is not a session)."""
EPISODES_FINISHED = "episodes_finished"
"""Episodes a session ended early on purpose actually did."""
ENDED_BY = "ended_by"
"""Why a session ended: done, or the key that ended it (esc)."""
PROTOCOL = "protocol"
"""The session's protocol (which phases it had)."""
RUN_INDEX = "run_index"
"""A phase's place in the session (0: demo or practice)."""
ABORTED = "aborted"
"""Why a session's run was cut off (dropout: the participant's page was gone too long; server_stopped); such a
run is KILLED, its finished episodes and session.json kept."""
SESSION_SOURCE = "session_source"
"""Where the participant sat: window or browser."""
STUDY = "study"
"""The study (protocol file's ``study``) a browser session belongs to."""
CONDITION = "condition"
"""A browser study's condition (agent x env) the run taught."""
CONDITION_POSITION = "condition_position"
"""The condition's place in the participant's counterbalanced order (1 first)."""

# -- grid parent runs and their cells (harness/grid/orchestrator.py) ------------------------------------

GRID_FILE = "grid_file"
"""Path of the grid file; the tag that marks a run as a grid's parent."""
GRID_COMMAND = "grid_command"
"""The command line that ran the grid (reruns it as it was)."""
GRID_HOST = "grid_host"
"""Host of the grid process (with GRID_PID: is it still alive?)."""
GRID_PID = "grid_pid"
"""pid[:start time] of the grid process."""
GRID_HEARTBEAT = "grid_heartbeat"
"""Unix time of the grid process's last sign of life."""
IMPORTS = "ppmp.imports"
"""On a grid's cells: the grid's ``imports`` (comma-separated modules that register its envs and agents),
which ``ppmp play`` imports before it rebuilds the run's agent."""
GRID_WORKER = "grid_worker"
"""host:pid of the worker that trained a cell."""
CELLS_TOTAL = "cells_total"
CELLS_DONE = "cells_done"
CELLS_FAILED = "cells_failed"
CELLS_SKIPPED = "cells_skipped"
"""Cells found FINISHED at the start and not rerun."""
CELLS_OTHER_CODE = "cells_other_code"
"""Cells finished at the start by another commit."""
RERUN_OTHER_CODE = "rerun_other_code"
"""``true`` when the grid ran with --rerun-other-code."""
EXECUTOR = "executor"
"""local or ray."""
WORKERS = "workers"
"""Parallel workers of the grid."""

# -- Optuna studies (harness/study/) ----------------------------------------------------------------

OPTUNA_STUDY = "optuna.study"
"""The study's name, on its study, trial and seed runs."""
OPTUNA_TRIAL = "optuna.trial"
"""Trial number, on trial and seed runs."""
OPTUNA_STATE = "optuna.state"
"""COMPLETE, PRUNED or FAIL, on trial runs."""
OPTUNA_STORAGE = "optuna.storage"
"""The study's storage URL, password redacted."""
SAMPLER = "sampler"
"""The study's Optuna sampler, on trial runs."""

# -- report runs (reports/report.py) ---------------------------------------------------------------

REPORT_RUNS = "ppmp.report.runs"
"""How many training runs the report read."""
REPORT_RUNS_KEY = "ppmp.report.runs_key"
"""Key of the set of runs the report read."""

# -- MLflow's own tags -----------------------------------------------------------------------------

PARENT_RUN_ID = "mlflow.parentRunId"
"""MLflow's parent link: cell -> grid, seed -> trial -> study."""
NOTE = "mlflow.note.content"
"""MLflow's run description (a grid's summary)."""

# -- run kinds -------------------------------------------------------------------------------------

KIND = "ppmp.kind"
"""What a run that is not a plain training run is: one of the KIND_* values below."""
OLD_KIND = "kind"
"""Where studies wrote the kind before KIND; stores made then still have it (see ``run_kind``)."""
KIND_REPORT = "report"
"""A ``ppmp report`` run (its figures and tables as artifacts)."""
KIND_STUDY = "study"
"""The one run of an Optuna study."""
KIND_TRIAL = "trial"
"""One trial of a study (its params and objective; its seeds are child runs)."""
KIND_SEED = "seed"
"""One seed of a trial: a training run with the run tags."""
NOT_TRAINING_KINDS = frozenset({KIND_REPORT, KIND_STUDY, KIND_TRIAL})
"""Kinds of runs that are never training runs, whatever other tags they carry."""


def run_kind(tags: Mapping[str, str]) -> str:
    """A run's kind; "" for a plain training or grid run.

    Reads the old ``kind`` tag where ``ppmp.kind`` is absent, so study runs
    stored before the rename are still told apart from training runs.
    """
    return tags.get(KIND) or tags.get(OLD_KIND) or ""


# -- params (the flattened resolved config, harness/config.py RunConfig.resolved_settings) -----------------

PARAM_AGENT = "agent."
"""Prefix of the agent config fields (agent.name, agent.lr_actor, ...)."""
PARAM_TEACHER = "teacher."
"""Prefix of the resolved teacher's fields (teacher.kind, teacher.error_rate, ...)."""
PARAM_TEACHER_MODEL = "teacher.model."
"""Prefix of the teacher models' settings (teacher.model.delay.k_max, ...)."""
PARAM_EPISODES = "episodes"
"""Training episodes configured."""
PARAM_MAX_EPISODE_STEPS = "max_episode_steps"
"""The episodes' time limit (``None`` for the env's own)."""

# -- per-episode metrics (step = episode; harness/loop.py EpisodeRecord.metrics) -------------------

TRAIN_RETURN = "train/return"
"""Return of the training episode (exploration noise and feedback on); logged every episode."""
EVAL_RETURN = "eval/return"
"""Mean greedy return of the actor alone, on evaluation episodes only."""
DEPLOYED_RETURN = "eval/deployed_return"
"""Mean return of the policy the agent would deploy (``Agent.act_deployed``: PPMP's noise-free Q-filter
between actor and predictor, no teacher), from the same start states; the actor's for other agents."""
FEEDBACK_RATE = "feedback/rate"
"""Share of the episode's steps with a correction (h != 0)."""
FEEDBACK_EVENTS = "feedback/events"
"""Share of steps with a feedback event, h = 0 included (``zero_feedback`` teachers)."""
FEEDBACK_COUNT = "feedback/count"
"""Corrections in the episode."""
FEEDBACK_CUMULATIVE = "feedback/cumulative"
"""Corrections so far in the run."""
FEEDBACK_ERRORS = "feedback/errors"
"""Erroneous corrections in the episode."""
ENV_STEPS = "env/steps"
"""Training env steps so far in the run."""
EPISODE_LENGTH = "episode/length"
"""Steps of the episode."""

# -- the actor's health (agents write these; docs/guide/results.md, "PPMP's actor saturates") -------

ACTOR_SATURATED = "actor/saturated"
"""Share of a fixed probe of replay states where some head's |pre-tanh| exceeds
agents.actor_critic.SATURATION_THRESHOLD (3: tanh' < 0.01), at the episode's end."""
ACTOR_PRE_TANH_MAX = "actor/pre_tanh_max"
"""The largest |pre-tanh| of any head on that probe."""
ACTOR_SHARE = "actor/share"
"""Share of the episode's executed actions whose a_Q was the actor's (corrected or not); 1 for DDPG and PMP."""
SELECTOR_COLLAPSED = "selector/collapsed"
"""Share of the episode's steps where every diagonal entry of G is below agents.ppmp.COLLAPSE_EPSILON (1e-3)."""

# -- other metrics ---------------------------------------------------------------------------------

GRID_CELLS_PER_HOUR = "grid/cells_per_hour"
"""On a grid's parent run, at its end."""
GRID_WALL_SECONDS = "grid/wall_seconds"
"""On a grid's parent run, at its end."""
BUDGET_RETURN = "budget/return"
"""A study seed run's return over its step budget (the trial's objective is their mean)."""
OBJECTIVE = "objective"
"""A trial's objective value."""
OBJECTIVE_RUNNING = "objective/running"
"""A trial's running mean after each seed (step = seed index)."""
SEED_RETURN = "return/seed_"
"""Prefix of a trial's per-seed returns (``return/seed_3``)."""
STUDY_TRIALS = "trials/"
"""Prefix of a study run's trial counts by state (``trials/complete``, ``trials/pruned``, ...)."""
BEST_OBJECTIVE = "best/objective"
"""A study run's best objective so far."""
