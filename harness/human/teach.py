"""Teaching sessions: which runs a participant does (the protocol), running them, recording, replaying.

A session is a list of phases. ``--protocol none``: the recorded runs only.
``--protocol paper`` mirrors the paper's human study: one demo episode in
which the synthetic oracle gives the feedback (the participant watches which
keys it "presses" and what that does), one practice run with the
participant's own feedback, then the recorded runs. Only recorded runs are
tracked; the demo and the practice run leave nothing in the store.

Keys during a session: Esc (or closing the window) ends the whole session,
keeping every finished episode of the current run; Enter skips the rest of
the demo or the practice run. Every phase starts paused.

The window (``ppmp teach``) and the browser (``ppmp serve-teach``, harness/human/server.py) run their
sessions through ``run_session`` alike: only the display the teacher shows frames on differs.
"""

from __future__ import annotations

import dataclasses
import logging
import tempfile
import traceback
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from harness import names
from harness.config import RunConfig
from harness.envs import make_env
from harness.human.keymap import KeyMap, keymap_for
from harness.human.playback import ReplayTeacher
from harness.human.session import Session, config_to_dict
from harness.human.teacher import HumanTeacher
from harness.loop import EpisodeRecord, RunResult, train
from harness.teachers.factory import HUMAN_KIND, TeacherConfig, make_teacher
from harness.tracking import MlflowTracker

log = logging.getLogger(__name__)

PROTOCOLS = ("none", "paper")
#: Seeds of the demo and the practice run: offset so that they never preview a recorded run's start states.
DEMO_SEED_OFFSET = 10_000
PRACTICE_SEED_OFFSET = 20_000
SESSION_ARTIFACT = "session.json"
#: Ends of a run that end the whole session (the participant left, or the server stops).
ENDS_SESSION = frozenset({"esc", "closed", "dropout", "server_stopped"})
#: Ends that abort the run: it is KILLED (tag ``aborted``), its finished episodes and session.json kept, and
#: reports leave it out (reports/data.py reads FINISHED sessions).
ABORTS = frozenset({"dropout", "server_stopped"})


class SessionError(ValueError):
    """A session that cannot run (bad env for the protocol, nothing to replay, ...)."""


@dataclass(frozen=True)
class Phase:
    """One run of a session."""

    kind: str
    """demo, practice or recorded."""
    seed: int
    episodes: int
    index: int = 0
    """1-based number among the recorded runs (0 for demo and practice)."""
    of: int = 0
    """How many recorded runs the session has."""

    @property
    def tracked(self) -> bool:
        return self.kind == "recorded"

    @property
    def title(self) -> str:
        return {"demo": "Demo (oracle feedback)", "practice": "Practice run"}.get(
            self.kind, f"Recorded run {self.index} / {self.of}")

    @property
    def message(self) -> str:
        if self.kind == "demo":
            return "Space: watch the oracle teach one episode"
        if self.kind == "practice":
            return "Space: start practising (not recorded)"
        return f"Space: start recorded run {self.index} of {self.of}"


def plan_session(protocol: str, runs: int, seed: int, episodes: int) -> list[Phase]:
    """The phases of a session in order; recorded run i (from 0) uses seed + i."""
    if protocol not in PROTOCOLS:
        raise SessionError(f"unknown protocol {protocol!r}; expected one of: {', '.join(PROTOCOLS)}")
    if runs < 1 or episodes < 1:
        raise SessionError("a session needs at least one recorded run of at least one episode")
    phases: list[Phase] = []
    if protocol == "paper":
        phases += [Phase("demo", seed + DEMO_SEED_OFFSET, 1, 0, runs),
                   Phase("practice", seed + PRACTICE_SEED_OFFSET, episodes, 0, runs)]
    phases += [Phase("recorded", seed + i, episodes, i + 1, runs) for i in range(runs)]
    return phases


def human_config(base: RunConfig, phase: Phase | None = None) -> RunConfig:
    """The RunConfig of a human run: the base with the human teacher (and the phase's seed and budget)."""
    cfg = dataclasses.replace(base, teacher=TeacherConfig(kind=HUMAN_KIND))
    if phase is not None:
        cfg = dataclasses.replace(cfg, seed=phase.seed, episodes=phase.episodes)
    return cfg


def env_keymap(env_id: str) -> KeyMap:
    """The env's key map; a SessionError if the env cannot render rgb_array frames."""
    env = make_env(env_id)
    try:
        modes = list(env.metadata.get("render_modes", []))
        dims = int(np.prod(env.action_space.shape))
    finally:
        env.close()
    if "rgb_array" not in modes:
        raise SessionError(f"env {env_id!r} cannot render rgb_array frames (its render modes: "
                           f"{', '.join(modes) or 'none'}); human teaching shows the env in a window")
    return keymap_for(env_id, dims)


def demo_teacher(config: RunConfig):
    """The demo's feedback: the env's oracle, speaking on every step where it disagrees (rate 1, no errors)."""
    env = make_env(config.env_id)
    try:
        oracle = TeacherConfig(kind="oracle", amount=1.0, end=1e9, span=1.0)
        return make_teacher(oracle.resolve(config.env_id), env.action_space, np.random.default_rng(config.seed))
    finally:
        env.close()


@dataclass
class PhaseOutcome:
    phase: Phase
    result: RunResult
    session: Session
    run_id: str | None = None
    status: str | None = None
    """MLflow status of a tracked run: FINISHED, or KILLED when no episode finished."""


#: Called with each phase's session so far: after every finished episode, and once more when the phase ends.
Journal = Callable[[Phase, Session], None]


def run_session(base: RunConfig, participant: str, phases: list[Phase], window, controls,
                tracker: MlflowTracker | None, protocol: str = "none",
                teacher_cls: Callable[..., HumanTeacher] | None = None,
                on_episode: Callable[[Phase, EpisodeRecord], None] | None = None,
                tags: Mapping[str, str] | None = None, journal: Journal | None = None) -> list[PhaseOutcome]:
    """Run the phases on one display; Esc ends the session, Enter skips a demo or practice run.

    ``window`` is what the teacher shows frames on (harness/human/window.py's Window, or a browser's
    display); ``teacher_cls`` builds each phase's teacher (HumanTeacher; the browser's BrowserTeacher;
    tests pass a subclass that posts key events on cue). ``tags`` go on every tracked run beside the
    session's own; ``journal`` gets each phase's session as it grows (a browser study keeps it on disk,
    so a server that dies loses nothing recorded).
    """
    teacher_cls = teacher_cls or HumanTeacher
    outcomes: list[PhaseOutcome] = []
    for phase in phases:
        config = human_config(base, phase)
        controls.paused, controls.stop, controls.allow_skip = True, None, not phase.tracked
        source = demo_teacher(config) if phase.kind == "demo" else None
        teacher = teacher_cls(window, controls, title=phase.title,
                              subtitle=f"participant {participant} · {config.agent} · {config.env_id}",
                              episodes=phase.episodes, message=phase.message, source=source,
                              source_label="the oracle (demo)" if source else "you (keyboard)")
        outcome = _run_phase(config, participant, phase, teacher, tracker if phase.tracked else None,
                             protocol, on_episode, dict(tags or {}), journal)
        outcomes.append(outcome)
        if outcome.result.ended_by in ENDS_SESSION:
            break
    return outcomes


def _run_phase(config: RunConfig, participant: str, phase: Phase, teacher: HumanTeacher,
               tracker: MlflowTracker | None, protocol: str, on_episode, extra_tags: dict[str, str],
               journal: Journal | None) -> PhaseOutcome:
    returns: list[float] = []
    run_id: str | None = None
    keep = journal or (lambda phase, session: None)

    def session(ended_by: str | None) -> Session:
        return Session(participant=participant, config=config_to_dict(config),
                       act_dim=teacher.controls.keymap.act_dim, events=list(teacher.events), returns=list(returns),
                       ended_by=ended_by, started_at=teacher.started_at, fps=teacher.start_fps, phase=phase.kind,
                       keys=teacher.controls.keymap.lines(), run_id=run_id, source=teacher.source_kind,
                       inputs=list(teacher.inputs), origin_ns=teacher.origin_ns)

    def each(record: EpisodeRecord) -> None:
        returns.append(record.train_return)
        teacher.on_episode(record)
        keep(phase, session(None))
        if on_episode is not None:
            on_episode(phase, record)

    def train_phase(mrun) -> RunResult:
        keep(phase, session(None))  # from the start: a server that dies before an episode ends names the run
        result = train(config.resolve(), mrun, on_episode=each, teacher=teacher, render_mode="rgb_array")
        keep(phase, session(result.ended_by))
        return result

    if tracker is None:
        result = train_phase(None)
        return PhaseOutcome(phase, result, session(result.ended_by))
    tags = {names.PARTICIPANT: participant, names.PHASE: phase.kind, names.PROTOCOL: protocol,
            names.RUN_INDEX: str(phase.index), names.SESSION_SOURCE: teacher.source_kind, **extra_tags}
    mrun = tracker.start_run(f"human {participant} {config.agent} {config.env_id} seed={config.seed}", tags)
    run_id = mrun.run_id
    try:
        result = train_phase(mrun)
    except BaseException as exc:
        # Keep what the participant gave so far, then mark the run as it ended.
        try:
            mrun.flush()
            record = session("error")
            mrun.log_text(record.to_json(), SESSION_ARTIFACT)
            keep(phase, record)
            if not isinstance(exc, KeyboardInterrupt):
                mrun.log_text(traceback.format_exc(), "traceback.txt")
        finally:
            mrun.end("KILLED" if isinstance(exc, KeyboardInterrupt) else "FAILED")
        raise
    record = session(result.ended_by)
    mrun.log_text(record.to_json(), SESSION_ARTIFACT)
    ended = {names.ENDED_BY: result.ended_by or "done", names.EPISODES_FINISHED: str(len(result.records))}
    if result.ended_by in ABORTS:
        ended[names.ABORTED] = result.ended_by
    mrun.set_tags(ended)
    status = "FINISHED" if result.records and result.ended_by not in ABORTS else "KILLED"
    mrun.end(status)
    return PhaseOutcome(phase, result, record, mrun.run_id, status)


# -- replay -------------------------------------------------------------------------------------------

def load_session(source: str, tracker: MlflowTracker | None = None) -> Session:
    """A session from a session.json path, or from the run id of a recorded run in ``tracker``'s store."""
    path = Path(source)
    if path.is_file():
        return Session.load(path)
    if tracker is None:
        raise SessionError(f"{source!r} is not a session file")
    try:
        tracker.client.get_run(source)
    except Exception:
        raise SessionError(f"{source!r} is neither a session file nor a run in {tracker.uri}") from None
    with tempfile.TemporaryDirectory() as tmp:
        try:
            local = tracker.client.download_artifacts(source, SESSION_ARTIFACT, tmp)
        except Exception:
            raise SessionError(f"run {source} has no {SESSION_ARTIFACT} artifact (not a human run?)") from None
        return Session.load(Path(local))


def replay_teacher(session: Session) -> ReplayTeacher:
    """Replays the session; if the participant ended it early, the replay ends at the same point."""
    stop = session.episodes_finished if session.ended_by is not None else None
    return ReplayTeacher.from_session(session, stop_after=stop)


def replay_session(session: Session, tracker: MlflowTracker | None,
                   on_episode: Callable[[EpisodeRecord], None] | None = None,
                   teacher=None, render_mode: str | None = None) -> tuple[RunResult, str | None]:
    """Run the session's config again with its feedback; returns the result and the new run's id."""
    if session.episodes_finished == 0:
        raise SessionError("the session has no finished episode to replay")
    config = session.run_config()
    teacher = teacher or replay_teacher(session)
    if tracker is None:
        return train(config.resolve(), None, on_episode=on_episode, teacher=teacher, render_mode=render_mode), None
    tags = {names.PARTICIPANT: session.participant, names.PHASE: session.phase, names.REPLAY_OF: session.run_id or ""}
    with tracker.run(f"replay {session.participant} {config.agent} {config.env_id} seed={config.seed}",
                     tags) as mrun:
        result = train(config.resolve(), mrun, on_episode=on_episode, teacher=teacher, render_mode=render_mode)
        mrun.set_tags({"replay_identical": str(result.train_returns == session.returns).lower()})
    return result, mrun.run_id


__all__ = ["PROTOCOLS", "Phase", "PhaseOutcome", "SessionError", "plan_session", "run_session", "human_config",
           "env_keymap", "load_session", "replay_session", "replay_teacher"]
