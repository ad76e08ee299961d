"""``ppmp run``: one tracked training run."""

from __future__ import annotations

import argparse
import json
import sys

from agents.registry import agent_names
from harness.cli.common import (CliError, add_compute_options, add_preset_option, add_store_options, one_torch_thread,
                                positive_int, probability, progress_bar)
from harness.teachers.errors import ERROR_MODELS
from harness.teachers.factory import TEACHER_KINDS


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("run", help="train one agent on one env, tracked in MLflow",
                       description="Train one agent on one env with a synthetic teacher and log the run to MLflow.")
    p.add_argument("--agent", required=True, help=f"one of: {', '.join(agent_names())}")
    p.add_argument("--env", required=True, help="gymnasium id, e.g. Pendulum-v1")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--episodes", type=positive_int, default=100)
    p.add_argument("--error-rate", type=probability, default=0.0, help="erroneous-feedback rate in [0, 1]")
    p.add_argument("--error-model", choices=sorted(ERROR_MODELS), default="vector")
    p.add_argument("--teacher", choices=TEACHER_KINDS, default=None,
                   help="oracle (default for agents that take feedback), partial (LunarLander), none")
    p.add_argument("--eval-every", type=int, default=5, help="greedy evaluation every N episodes (0: never)")
    p.add_argument("--eval-episodes", type=int, default=3)
    p.add_argument("--max-episode-steps", type=positive_int, default=None)
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="agent config override (YAML value), e.g. --set lr_actor=0.001; repeatable")
    add_preset_option(p)
    p.add_argument("--json", action="store_true", help="print a JSON summary on stdout at the end")
    add_compute_options(p)
    add_store_options(p, "default")
    p.set_defaults(handler=handle)


def parse_overrides(items: list[str]) -> dict:
    """``KEY=VALUE`` pairs, each value read as YAML 1.2 (so ``1e-4`` is a number)."""
    import yaml

    from harness import yaml12

    out = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise CliError(f"--set expects KEY=VALUE, got {item!r}")
        try:
            out[key.strip()] = yaml12.load(value)
        except yaml.YAMLError:
            raise CliError(f"--set {key.strip()}: {value!r} is not a YAML value") from None
    return out


def handle(args: argparse.Namespace) -> int:
    from harness.config import ConfigError, RunConfig
    from harness.loop import run_name, train
    from harness.teachers.factory import TeacherConfig
    from harness.tracking import MlflowTracker

    teacher = None
    if args.teacher is not None or args.error_rate or args.error_model != "vector":
        from agents.registry import get_entry

        try:
            takes = get_entry(args.agent).cls.takes_feedback
        except ValueError as exc:
            raise CliError(str(exc)) from None
        kind = args.teacher or ("oracle" if takes else "none")
        teacher = TeacherConfig(kind=kind, error_rate=args.error_rate, error_model=args.error_model)
    config = RunConfig(env_id=args.env, agent=args.agent, seed=args.seed, episodes=args.episodes,
                       teacher=teacher, agent_overrides=parse_overrides(args.set),
                       eval_every=args.eval_every, eval_episodes=args.eval_episodes,
                       max_episode_steps=args.max_episode_steps, preset=args.preset,
                       device=args.device, precision=args.precision)
    try:
        config.validate()
    except ConfigError as exc:
        raise CliError(str(exc)) from None
    one_torch_thread()
    tracker = MlflowTracker(args.tracking_uri, args.experiment)
    name = run_name(config)
    last_eval = "-"
    with progress_bar() as bar, tracker.run(name) as mrun:
        task = bar.add_task(name, total=config.episodes, status="")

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
