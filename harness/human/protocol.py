"""A browser study's protocol file: who takes part, what they teach, in which order, and what they agree to.

A YAML file read as grid and study files are (harness/schema.py: one reader, unknown keys refused with "did
you mean", every problem one line ``FILE: key.path: what, expected``)::

    study: pilot                      # the study's name: tag ``study`` on every run
    participants: 3                   # a count (ids p01, p02, ...) or a list of ids
    conditions:                       # agent x env, with the session's settings
      - {agent: ppmp, env: Pendulum-v1, episodes: 20}
      - {agent: dcoach, env: Pendulum-v1, episodes: 20}
    protocol: paper                   # per condition: one demonstration, one test run, then `runs` recorded
    runs: 4
    counterbalance: latin-square      # each participant's order of the conditions
    consent: |
      What the participant agrees to, shown before anything starts.

Each participant's conditions come in the order of one row of a balanced Latin square (Williams' design:
each condition once in each position over the rows; with an even number of conditions each follows each
other exactly once; with an odd number the rows and their mirror images, 2n rows), participant k taking
row k mod the number of rows, in the order the file lists the participants.
"""

from __future__ import annotations

import dataclasses
import re
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any, Literal

from pydantic import AfterValidator, Field

from agents.registry import get_entry
from harness.config import ConfigError, RunConfig
from harness.fields import Range
from harness.human.teach import Phase, SessionError, env_keymap, human_config, plan_session
from harness.schema import Seed, Strict, load_file, model_of, ranged
from harness.teachers.experts import EXPERTS

#: A participant's id and a study's or condition's name: what a tag and a file name can hold.
NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]{0,63}$")
NAME_RULE = "1-64 letters, digits, _ . - (starting with a letter or digit)"
if TYPE_CHECKING:  # checked numbers, floats to mypy
    Fps = float
    Seconds = float
else:
    #: Steps per second, as ``ppmp teach --fps`` takes them.
    Fps = ranged(Range(0.0, 1000.0, low_open=True))
    #: A time in seconds, more than 0.
    Seconds = ranged(Range(0.0, None, low_open=True))


class ProtocolError(ConfigError):
    """A protocol file that cannot run; one line, ``FILE: key.path: what, expected``."""


def _name(value: Any) -> Any:
    if not isinstance(value, str) or not NAME.match(value):
        raise ValueError(NAME_RULE)
    return value


def _participants(value: Any) -> Any:
    expected = f"a count of participants (an integer >= 1) or a list of distinct ids ({NAME_RULE})"
    if isinstance(value, int) and not isinstance(value, bool):
        if value < 1:
            raise ValueError(expected)
        return value
    if not isinstance(value, list) or not value or any(not isinstance(v, str) or not NAME.match(v) for v in value):
        raise ValueError(expected)
    if len(set(value)) != len(value):
        raise ValueError(f"distinct ids; {next(v for v in value if value.count(v) > 1)!r} is there twice")
    return value


def _text(value: Any) -> Any:
    if not isinstance(value, str) or not value.strip():
        raise ValueError("the consent page's text (a non-empty string)")
    return value


class _Condition(Strict):
    """One condition: an agent taught on an env, with the session's settings (RunConfig's where it has them)."""

    agent: str
    """A registered agent name (``ppmp agents`` lists them)."""
    env: str
    """A gymnasium id with a continuous Box action space that renders rgb_array frames."""
    name: Annotated[str, AfterValidator(_name)] | None = None
    """What tags and messages call the condition (default: AGENT-ENV)."""
    fps: Fps = 20.0
    """Env steps per second each run starts at (the participant's + / - change it)."""

    missing_hint = {"agent": "the agent this condition teaches (a registered name)",
                    "env": "the env this condition teaches on (a gymnasium id)"}


#: RunConfig's fields a condition sets by name (the settings ``ppmp teach`` takes, the seed aside).
CONDITION_SETTINGS = ("episodes", "eval_every", "eval_episodes", "max_episode_steps", "agent_overrides", "preset")

if TYPE_CHECKING:  # the RunConfig keys are made at run time; code reads them through run_config
    Condition = _Condition
else:
    Condition = model_of(RunConfig, "Condition", _Condition.__doc__, base=_Condition, names=CONDITION_SETTINGS,
                         defaults={"episodes": 20})


class ProtocolFile(Strict):
    """A browser study's protocol file (the module docstring shows one)."""

    study: Annotated[str, AfterValidator(_name)]
    """The study's name: the tag ``study`` on every recorded run, and the folder of its state."""
    participants: Annotated[Any, AfterValidator(_participants)]
    """How many take part (ids p01, p02, ...), or their ids; each gets a link of their own."""
    conditions: Annotated[list[Condition], Field(min_length=1)]
    """What each participant teaches: agent x env with the session's settings, in this order before
    counterbalancing."""
    consent: Annotated[str, AfterValidator(_text)]
    """The consent page's text; nothing starts before the participant agrees to it."""
    protocol: Literal["paper", "none"] = "paper"
    """Per condition: paper, one demonstration (the oracle teaching) and one test run, neither recorded, then
    the recorded runs (the paper's order); none: the recorded runs only."""
    runs: Annotated[int, Field(ge=1)] = 4
    """Recorded runs per condition (the paper: 4); recorded run i uses seed + i."""
    seed: Seed = 0
    """Seed of each condition's first recorded run, the same for every participant (as the paper's seeds)."""
    counterbalance: Literal["latin-square", "none"] = "latin-square"
    """latin-square: each participant's order of the conditions is a row of a balanced Latin square; none: the
    file's order for everyone."""
    experiment: Annotated[str, Field(min_length=1)] = "human"
    """The MLflow experiment of the recorded runs (``ppmp report`` draws experiment human's beside the oracle
    runs)."""
    resume_seconds: Seconds = 300.0
    """How long a participant's page may be gone (closed, reloaded, offline) before the run they were in is
    ended as a dropout; within it, opening the link again finds the run paused where it was."""

    missing_hint = {"study": "the study's name (letters, digits, _ . -)",
                    "participants": "a count of participants or a list of ids",
                    "conditions": "a list of conditions, each with agent and env",
                    "consent": "the consent page's text"}


@dataclass(frozen=True)
class StudyCondition:
    """A condition, checked: its name, its base RunConfig (the human teacher is set per phase) and pace."""

    name: str
    """What tags and messages call it (the file's ``name``, or AGENT-ENV)."""
    config: RunConfig
    """agent, env and the file's run settings; the seed and the teacher are each phase's (teach.py)."""
    fps: float
    """Env steps per second each of its runs starts at."""


@dataclass(frozen=True)
class StudyProtocol:
    """A checked protocol file (ProtocolFile's docstrings say what each key means)."""

    path: Path
    """Where it was read from."""
    study: str
    """The study's name (tag ``study``; the state folder's default name)."""
    participants: tuple[str, ...]
    """The participants' ids, in the file's order (participant k takes row k of the Latin square)."""
    conditions: tuple[StudyCondition, ...]
    """The conditions in the file's order."""
    protocol: str
    """paper (a demonstration and a test run first) or none."""
    runs: int
    """Recorded runs per condition."""
    seed: int
    """Seed of each condition's first recorded run."""
    counterbalance: str
    """latin-square or none."""
    consent: str
    """The consent page's text."""
    experiment: str
    """The MLflow experiment of the recorded runs."""
    resume_seconds: float
    """How long a page may be gone before its run ends as a dropout."""

    def order(self, index: int) -> list[StudyCondition]:
        """The conditions in participant ``index``'s order (0: the first participant)."""
        if self.counterbalance == "none":
            return list(self.conditions)
        rows = latin_square(len(self.conditions))
        return [self.conditions[i] for i in rows[index % len(rows)]]

    def phases(self, condition: StudyCondition) -> list[Phase]:
        """One condition's phases (harness/human/teach.py plan_session: the same for every participant)."""
        return plan_session(self.protocol, self.runs, self.seed, condition.config.episodes)


def phase_key(condition: StudyCondition, phase: Phase) -> str:
    """A phase's name in the study's progress ("ppmp-Pendulum-v1/recorded-2")."""
    return f"{condition.name}/{phase.kind}-{phase.index}"


def latin_square(n: int) -> list[list[int]]:
    """Williams' balanced Latin square of ``n`` conditions (the module docstring); rows are orders."""
    if n < 1:
        raise ValueError(f"a Latin square needs at least one condition, got {n}")
    first = [0] + [(j + 1) // 2 if j % 2 else n - j // 2 for j in range(1, n)]
    rows = [[(c + r) % n for c in first] for r in range(n)]
    return rows if n % 2 == 0 else rows + [row[::-1] for row in rows]


def participant_ids(value: int | Sequence[str]) -> tuple[str, ...]:
    """The file's participants: its ids, or p01 .. pNN for a count."""
    if isinstance(value, int):
        width = max(2, len(str(value)))
        return tuple(f"p{i:0{width}d}" for i in range(1, value + 1))
    return tuple(value)


def load_protocol(path: str | Path, sets: Sequence[str] = ()) -> StudyProtocol:
    """Read and check a protocol file: the file's keys, then every condition as a run (agent, env, settings,
    frames to show, an oracle for the paper's demonstration); a one-line ProtocolError otherwise."""
    loaded = load_file(path, ProtocolFile, sets, what="protocol file", error=ProtocolError)
    spec = loaded.spec
    conditions = [_condition(loaded.path, i, c, spec.protocol) for i, c in enumerate(spec.conditions)]
    names = [c.name for c in conditions]
    twice = next((n for n in names if names.count(n) > 1), None)
    if twice is not None:
        raise ProtocolError(f"{loaded.path}: conditions[{names.index(twice, names.index(twice) + 1)}]: the name "
                            f"{twice!r} is taken by an earlier condition; expected distinct names (set name:)")
    return StudyProtocol(loaded.path, spec.study, participant_ids(spec.participants), tuple(conditions),
                         spec.protocol, spec.runs, spec.seed, spec.counterbalance, spec.consent, spec.experiment,
                         float(spec.resume_seconds))


def _condition(path: Path, index: int, spec: Any, protocol: str) -> StudyCondition:
    where = f"{path}: conditions[{index}]"
    settings = {name: getattr(spec, name) for name in CONDITION_SETTINGS}
    config = dataclasses.replace(RunConfig(agent=spec.agent, env_id=spec.env), **settings)
    for key, check in (("agent", lambda: get_entry(spec.agent)), ("env", lambda: env_keymap(spec.env))):
        try:
            check()
        except (ValueError, SessionError) as exc:
            raise ProtocolError(f"{where}.{key}: {exc}") from None
    try:
        human_config(config).validate()
    except ConfigError as exc:
        at = {"env_id": "env"}.get(exc.path or "", exc.path)
        raise ProtocolError(f"{where}{'.' + at if at else ''}: {exc}") from None
    if protocol == "paper" and spec.env not in EXPERTS:
        raise ProtocolError(f"{where}.env: protocol paper demonstrates with the synthetic oracle, and {spec.env!r} "
                            f"has none; expected one of {', '.join(EXPERTS)} (or protocol: none)")
    return StudyCondition(spec.name or f"{spec.agent}-{spec.env}", config, float(spec.fps))
