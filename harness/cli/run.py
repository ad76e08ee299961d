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
    p.add_argument("--env", required=True,
                   help="gymnasium id, e.g. Pendulum-v1, or module:id to import the module that registers it "
                        "(my_package.envs:MyEnv-v0)")
    p.add_argument("--env-kwargs", default=None, metavar="YAML",
                   help="keyword arguments of gymnasium.make as a YAML mapping, e.g. '{g: 9.81}'")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--episodes", type=positive_int, default=100)
    p.add_argument("--error-rate", type=probability, default=0.0, help="erroneous-feedback rate in [0, 1]")
    p.add_argument("--error-model", choices=sorted(ERROR_MODELS), default="vector")
    p.add_argument("--teacher", choices=TEACHER_KINDS, default=None,
                   help="oracle (default for agents that take feedback), partial (LunarLander), none")
    p.add_argument("--eval-every", type=int, default=5, help="greedy evaluation every N episodes (0: never)")
    p.add_argument("--eval-episodes", type=int, default=3)
    p.add_argument("--max-episode-steps", type=positive_int, default=None,
                   help="episode time limit in place of the env's own, shorter or longer")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="agent config override (YAML value), e.g. --set lr_actor=0.001; repeatable")
    p.add_argument("--teacher-model", action="append", default=[], metavar="MODEL=VALUE",
                   help="a teacher model (YAML value, as in a grid's teachers entry), e.g. --teacher-model delay=8 "
                        "--teacher-model 'lapses={on: 0.9, off: 0.8}'; repeatable, they compose")
    add_preset_option(p)
    p.add_argument("--json", action="store_true", help="print a JSON summary on stdout at the end")
    add_compute_options(p)
    add_store_options(p, "default")
    p.set_defaults(handler=handle)


def parse_overrides(items: list[str], flag: str = "--set", form: str = "KEY=VALUE") -> dict:
    """``KEY=VALUE`` pairs, each value read as YAML 1.2 (so ``1e-4`` is a number)."""
    import yaml

    from harness import yaml12

    out = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise CliError(f"{flag} expects {form}, got {item!r}")
        try:
            out[key.strip()] = yaml12.load(value)
        except yaml.YAMLError:
            raise CliError(f"{flag} {key.strip()}: {value!r} is not a YAML value") from None
    return out


def parse_teacher_models(items: list[str]) -> dict | None:
    """``MODEL=VALUE`` pairs (``delay=8``, ``lapses={on: 0.9}``) -> a model spec; None when there are none."""
    if not items:
        return None
    models = {}
    for item in items:
        ((name, value),) = parse_overrides([item], "--teacher-model", "MODEL=VALUE").items()
        if name in models:
            raise CliError(f"--teacher-model {name} is given twice; expected each model once")
        models[name] = value
    return models


def parse_env_kwargs(text: str | None) -> dict:
    """``--env-kwargs '{g: 9.81}'`` -> {"g": 9.81}; anything but a YAML mapping is a CliError."""
    import yaml

    from harness import yaml12

    if text is None:
        return {}
    try:
        value = yaml12.load(text)
    except yaml.YAMLError:
        raise CliError(f"--env-kwargs: {text!r} is not YAML; expected a mapping such as '{{g: 9.81}}'") from None
    if not isinstance(value, dict) or not all(isinstance(k, str) for k in value):
        raise CliError(f"--env-kwargs: expected a mapping of keyword names to values such as '{{g: 9.81}}', "
                       f"got {value!r}")
    return value


def handle(args: argparse.Namespace) -> int:
    from harness.config import ConfigError, RunConfig
    from harness.loop import run_name, train
    from harness.teachers.factory import TeacherConfig
    from harness.tracking import MlflowTracker

    teacher = None
    model = parse_teacher_models(args.teacher_model)
    if args.teacher is not None or args.error_rate or args.error_model != "vector" or model is not None:
        from agents.registry import get_entry

        try:
            takes = get_entry(args.agent).cls.takes_feedback
        except ValueError as exc:
            raise CliError(str(exc)) from None
        kind = args.teacher or ("oracle" if takes else "none")
        teacher = TeacherConfig(kind=kind, error_rate=args.error_rate, error_model=args.error_model, model=model)
    config = RunConfig(env_id=args.env, agent=args.agent, seed=args.seed, episodes=args.episodes,
                       teacher=teacher, agent_overrides=parse_overrides(args.set),
                       eval_every=args.eval_every, eval_episodes=args.eval_episodes,
                       max_episode_steps=args.max_episode_steps, preset=args.preset,
                       env_kwargs=parse_env_kwargs(args.env_kwargs),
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
