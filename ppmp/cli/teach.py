"""``ppmp teach``: a person gives corrective feedback from the keyboard; recorded runs are tracked."""

from __future__ import annotations

import argparse
import re
import sys

from harness.config import RunConfig
from harness.human.keymap import help_text
from ppmp.cli.commands import COMMANDS
from ppmp.cli.common import CliError, add_store_options, one_torch_thread, positive_int, progress_bar
from ppmp.cli.flags import add_flags, flag_error, flags_of, values

PARTICIPANT = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]{0,63}$")

DESCRIPTION = """\
Teach an agent from the keyboard: the env plays in a window and you correct the action the agent
proposes, per action dimension, by holding a key (h = -1 or +1; no key: no feedback). Every
recorded run is tracked like any other (experiment 'human', tags teacher=human, participant=ID),
and every feedback event (episode, step, h, wall time) is saved on it as session.json.
--replay runs a recorded session again without a window and checks that it gives the same returns.
"""


#: RunConfig's fields that a teaching session takes, with the session's own defaults (the teacher is the person).
TEACH_FLAGS = flags_of(RunConfig, defaults={"agent": "ppmp", "env_id": "Pendulum-v1", "episodes": 20},
                       only=("agent", "env_id", "seed", "episodes", "eval_every", "eval_episodes", "max_episode_steps",
                             "agent_overrides", "preset"),
                       helps={"seed": "seed of the first recorded run; run i uses seed + i",
                              "episodes": "episodes per run"})


def fps_value(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected steps per second in (0, 1000], got {text!r}") from None
    if not 0 < value <= 1000:
        raise argparse.ArgumentTypeError(f"expected steps per second in (0, 1000], got {text}")
    return value


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("teach", help=COMMANDS["teach"].help,
                       description=DESCRIPTION, epilog=help_text(),
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    add_flags(p, TEACH_FLAGS)
    p.add_argument("--participant", default=None, metavar="ID",
                   help="who teaches (letters, digits, _ . -); required unless --replay")
    p.add_argument("--fps", type=fps_value, default=20.0, help="env steps per second to start at (default: 20)")
    p.add_argument("--runs", type=positive_int, default=None,
                   help="recorded runs (default: 1, or 4 with --protocol paper)")
    p.add_argument("--protocol", choices=("none", "paper"), default="none",
                   help="paper: one demo episode with the oracle's feedback, one practice run (neither "
                        "recorded), then the recorded runs")
    p.add_argument("--replay", default=None, metavar="SESSION",
                   help="replay a recorded session (a session.json file or the id of a human run in the store)")
    p.add_argument("--show", action="store_true", help="with --replay: show the replay in the window")
    add_store_options(p, "human")
    p.set_defaults(handler=handle)


def handle(args: argparse.Namespace) -> int:
    if args.replay is not None:
        return _replay(args)
    from harness.config import ConfigError  # startup time: `ppmp teach --help` loads no torch (harness.human.teach)
    from harness.human.teach import SessionError, env_keymap, human_config, plan_session
    from harness.teachers.experts import EXPERTS

    if args.participant is None:
        raise CliError("--participant ID is required (who gives the feedback)")
    if not PARTICIPANT.match(args.participant):
        raise CliError(f"--participant must be 1-64 letters, digits, _ . - (starting with a letter or digit), "
                       f"got {args.participant!r}")
    base = RunConfig(**values(args, TEACH_FLAGS))
    try:
        human_config(base).validate()
        keymap = env_keymap(args.env_id)
        runs = args.runs or (4 if args.protocol == "paper" else 1)
        phases = plan_session(args.protocol, runs, args.seed, args.episodes)
    except ConfigError as exc:
        raise CliError(flag_error(exc, TEACH_FLAGS)) from None
    except SessionError as exc:
        raise CliError(str(exc)) from None
    if args.protocol == "paper" and args.env_id not in EXPERTS:
        raise CliError(f"--protocol paper demonstrates with the synthetic oracle, and {args.env_id!r} has none; "
                       f"oracles exist for: {', '.join(EXPERTS)}")
    return _teach(args, base, keymap, phases)


def _teach(args, base, keymap, phases) -> int:
    from harness.human.teach import run_session  # startup time, as in handle()
    from harness.human.window import Controls, HumanUIError, open_window, require_pygame
    from harness.tracking import MlflowTracker

    try:
        require_pygame()
    except HumanUIError as exc:
        raise CliError(str(exc)) from None
    one_torch_thread()
    try:  # the window first: without a display nothing is created in the store
        window = open_window(f"ppmp teach: {args.env_id} ({args.participant})")
    except HumanUIError as exc:
        raise CliError(str(exc)) from None
    recorded = [p for p in phases if p.tracked]
    try:
        tracker = MlflowTracker(args.tracking_uri, args.experiment)
        controls = Controls(keymap, fps=args.fps)
        with progress_bar() as bar:
            tasks = {}

            def on_episode(phase, rec) -> None:
                if phase not in tasks:
                    tasks[phase] = bar.add_task(phase.title, total=phase.episodes, status="")
                rate = rec.feedback_count / max(rec.steps, 1)
                bar.update(tasks[phase], advance=1, status=f"return {rec.train_return:8.1f}  feedback {rate:4.0%}")

            outcomes = run_session(base, args.participant, phases, window, controls, tracker,
                                   protocol=args.protocol, on_episode=on_episode)
    finally:
        window.close()
    err = sys.stderr
    for o in outcomes:
        if o.run_id is None:
            continue
        ended = "" if o.result.ended_by is None else f", ended with {o.result.ended_by}"
        print(f"{o.phase.title}: run {o.run_id} ({o.status}), {len(o.result.records)} episodes{ended}, "
              f"{len(o.session.events)} feedback events", file=err)
    done = sum(1 for o in outcomes if o.run_id is not None and o.result.records)
    print(f"{done} of {len(recorded)} recorded runs kept in experiment {args.experiment!r}, store {tracker.uri}; "
          f"replay one: ppmp teach --replay RUN_ID --tracking-uri {tracker.uri}", file=err)
    return 0


def _replay(args: argparse.Namespace) -> int:
    from pathlib import Path  # with this function's other imports

    from harness.human.teach import (  # startup time, as in handle()
        SessionError,
        load_session,
        replay_session,
        replay_teacher,
    )
    from harness.tracking import MlflowTracker  # startup time, as above

    try:
        local = Path(args.replay).is_file()
        session = load_session(args.replay) if local else None  # a bad file: nothing created in the store
        tracker = MlflowTracker(args.tracking_uri, args.experiment)
        session = session or load_session(args.replay, tracker)
        config = session.run_config()
        config.validate()
    except (SessionError, ValueError) as exc:
        raise CliError(str(exc)) from None
    one_torch_thread()
    teacher, window, render_mode = None, None, None
    if args.show:
        from harness.human.teach import env_keymap  # startup time, as in handle(); only for --show
        from harness.human.teacher import HumanTeacher
        from harness.human.window import Controls, HumanUIError, open_window

        try:
            keymap = env_keymap(config.env_id)
            window = open_window(f"ppmp teach --replay: {config.env_id} ({session.participant})")
        except (SessionError, HumanUIError) as exc:
            raise CliError(str(exc)) from None
        teacher = HumanTeacher(window, Controls(keymap, fps=args.fps), title="Replay",
                               subtitle=f"participant {session.participant} · {config.agent} · {config.env_id}",
                               episodes=config.episodes, message="Space: start the replay",
                               source=replay_teacher(session), source_label="the recording", name="replay")
        render_mode = "rgb_array"
    try:
        with progress_bar() as bar:
            task = bar.add_task(f"replay {session.participant}", total=session.episodes_finished, status="")

            def on_episode(rec) -> None:
                if teacher is not None:
                    teacher.on_episode(rec)
                bar.update(task, advance=1, status=f"return {rec.train_return:8.1f}")

            result, run_id = replay_session(session, tracker, on_episode, teacher, render_mode)
    finally:
        if window is not None:
            window.close()
    n = len(result.records)
    same = result.train_returns == session.returns[:n]
    print(f"replayed {n} of {session.episodes_finished} episodes of {session.participant}'s session into run "
          f"{run_id}: returns {'identical to' if same else 'DIFFER from'} the recording", file=sys.stderr)
    if not same:
        # A replay cut short differs in length: the first difference is then where it stopped.
        pairs = zip(result.train_returns, session.returns, strict=False)
        shorter = min(len(result.train_returns), len(session.returns))
        first = next((i for i, (a, b) in enumerate(pairs) if a != b), shorter)
        print(f"first difference at episode {first + 1}", file=sys.stderr)
        return 1
    return 0
