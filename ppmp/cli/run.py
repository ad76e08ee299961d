"""``ppmp run``: one tracked training run."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from harness.config import ConfigError, ResolvedRun, RunConfig
from harness.teachers.config import TeacherConfig
from harness.teachers.kinds import HUMAN_KIND, TEACHER_KINDS, default_kind
from ppmp.cli.commands import COMMANDS
from ppmp.cli.common import CliError, add_store_options, one_torch_thread, progress_bar
from ppmp.cli.flags import add_flags, flag_error, flags_of, values

#: RunConfig fields that are flags of ``ppmp run`` (all but the teacher, whose own fields follow).
RUN_FLAGS = flags_of(RunConfig)
#: TeacherConfig's fields: --teacher, --error-rate, --error-model, --teacher-model, --teacher-resolution, ...
#: ``--teacher`` defaults to the agent's own (the oracle, or none for agents that take no feedback).
TEACHER_FLAGS = flags_of(TeacherConfig, defaults={"kind": None}, section="teacher")


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("run", help=COMMANDS["run"].help,
                       description="Train one agent on one env with a synthetic teacher and log the run to MLflow. "
                                   "The flags are RunConfig's and TeacherConfig's fields (harness/config.py, "
                                   "harness/teachers/config.py).")
    add_flags(p, RUN_FLAGS)
    add_flags(p.add_argument_group("teacher (default: the env's oracle for agents that take feedback)"),
              TEACHER_FLAGS)
    p.add_argument("--json", action="store_true", help="print a JSON summary on stdout at the end")
    add_store_options(p, "Default")  # harness.tracking.DEFAULT_EXPERIMENT (kept light: --help loads no MLflow)
    p.set_defaults(handler=handle)


def feedback_agents() -> list[str]:
    """The registered agents that take a teacher's feedback."""
    from agents.registry import agent_names, get_entry  # startup time: --help loads no torch (harness/config.py)

    return [name for name in agent_names() if get_entry(name).cls.takes_feedback]


def run_config(args: argparse.Namespace) -> ResolvedRun:
    """The run of parsed ``ppmp run`` flags, resolved; a bad value is a one-line CliError naming its flag."""
    settings = values(args, RUN_FLAGS)
    teacher_settings = values(args, TEACHER_FLAGS)
    teacher = None
    if any(teacher_settings[f.field] != f.default for f in TEACHER_FLAGS):
        kind = teacher_settings["kind"]
        if kind is not None and kind not in TEACHER_KINDS:
            from harness.teachers.registry import get_teacher, teacher_names  # startup time: a plugin's kind (torch)

            why: str | None = ""  # why the kind cannot teach here; None: it can
            if kind != HUMAN_KIND:  # a person teaches through ppmp teach, not ppmp run
                try:
                    get_teacher(kind)
                    why = None
                except ValueError as exc:  # a plugin that did not load, a module that did not import: say so
                    why = "" if str(exc).startswith("unknown teacher") else f"{exc}; "
            if why is not None:
                raise CliError(f"--teacher: {why}expected one of {', '.join(teacher_names())} or module:factory "
                               f"(a person teaches with ppmp teach), got {kind!r}")
        if kind is None:
            from agents.registry import get_entry  # startup time: --help loads no torch (harness/config.py)

            try:
                takes = get_entry(args.agent).cls.takes_feedback
            except ValueError as exc:
                raise CliError(str(exc)) from None
            if not takes:  # the flags would be dropped without a word: the run would say err=0
                given = [f.option for f in TEACHER_FLAGS if teacher_settings[f.field] != f.default]
                raise CliError(f"{given[0]}: {args.agent} takes no feedback, so its runs have no teacher; "
                               f"drop {', '.join(given)} (agents that learn from a teacher: "
                               f"{', '.join(feedback_agents())})")
            kind = default_kind(takes)
        if teacher_settings["policy"] is not None:
            teacher_settings["policy"] = policy_checkpoint(teacher_settings["policy"], args.tracking_uri)
        teacher = TeacherConfig(**{**teacher_settings, "kind": kind})
    try:
        return RunConfig(**settings, teacher=teacher).resolve()
    except ConfigError as exc:
        raise CliError(flag_error(exc, [*RUN_FLAGS, *TEACHER_FLAGS])) from None


def policy_checkpoint(value: str, tracking_uri: str | None) -> str:
    """--teacher-policy: a checkpoint file as given, else the id of a run in the store whose checkpoint.pt it
    names (the file itself where the store keeps artifacts on this disk, else a copy in ~/.cache/ppmp)."""
    if Path(value).is_file():
        return value
    from mlflow import MlflowClient  # startup time: only for a run id

    from harness.checkpoint import CHECKPOINT, CheckpointError  # startup time: torch, only for a run id
    from harness.tools.play import run_checkpoint
    from ppmp.cli.common import existing_store

    uri = existing_store(tracking_uri, "--teacher-policy takes a checkpoint file or a run id of this store")
    client = MlflowClient(uri)
    try:
        run_checkpoint(client, value, uri)  # the run exists, has a checkpoint, and it is the run's agent and env
    except CheckpointError as exc:
        raise CliError(f"--teacher-policy: {exc} (expected a checkpoint file or a run id)") from None
    artifacts = client.get_run(value).info.artifact_uri
    local = Path(artifacts.removeprefix("file://")) / CHECKPOINT
    if local.is_file():
        return str(local)
    cache = Path.home() / ".cache" / "ppmp" / "policies" / value
    cache.mkdir(parents=True, exist_ok=True)
    return client.download_artifacts(value, CHECKPOINT, str(cache))


def handle(args: argparse.Namespace) -> int:
    from harness.loop import run_name, train  # startup time: `ppmp run --help` loads no torch (harness/config.py)
    from harness.tracking import MlflowTracker

    config = run_config(args)
    one_torch_thread()
    tracker = MlflowTracker(args.tracking_uri, args.experiment)
    name = run_name(config)
    last_eval = "-"
    with progress_bar() as bar, tracker.run(name) as mrun:
        task = bar.add_task(name, total=config.config.episodes, status="")

        def on_episode(rec) -> None:
            nonlocal last_eval
            if rec.eval_return is not None:
                last_eval = f"{rec.eval_return:.1f}"
            rate = rec.feedback_count / max(rec.steps, 1)
            bar.update(task, advance=1, status=f"return {rec.train_return:8.1f}  eval {last_eval}  "
                                              f"feedback {rate:4.0%}")

        result = train(config, mrun, on_episode=on_episode)
    run_id = mrun.run_id
    err = sys.stderr
    print(f"run {run_id} finished in {result.wall_seconds:.0f}s: experiment {args.experiment!r}, "
          f"store {tracker.uri}", file=err)
    print(f"open it: ppmp ui --tracking-uri {tracker.uri}  (or: mlflow ui --backend-store-uri {tracker.uri}),"
          f" then #/experiments/{tracker.experiment_id}/runs/{run_id}", file=err)
    if args.json:
        print(json.dumps({"run_id": run_id, "experiment_id": tracker.experiment_id,
                          "train_return": result.train_returns,
                          "eval_return": result.eval_returns, "wall_seconds": result.wall_seconds}))
    return 0
