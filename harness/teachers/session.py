"""A recorded teaching session: every feedback event plus what is needed to replay it.

Saved as ``session.json`` on the run. With the same agent, config and seed
the loop is deterministic, so giving the recorded h at the recorded
(episode, step) reproduces the episode returns exactly (ReplayTeacher).
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from harness.config import RunConfig
from harness.teachers.factory import TeacherConfig

FORMAT = "ppmp-human-session/1"


@dataclass(frozen=True)
class FeedbackEvent:
    """One step on which the teacher gave a nonzero h."""

    episode: int
    """Training episode, counted from 1."""
    step: int
    """Step within the episode, counted from 0."""
    h: tuple[float, ...]
    """The feedback per action dimension, each -1, 0 or +1."""
    t: float
    """Wall time in seconds since the session's ``started_at`` (pauses included)."""


@dataclass
class Session:
    """Everything a replay needs, and what the analysis of a human run reads."""

    participant: str
    """Who gave the feedback (the --participant ID)."""
    config: dict[str, Any]
    """The RunConfig as plain data (config_to_dict)."""
    act_dim: int
    """Number of action dimensions (the length of every h)."""
    events: list[FeedbackEvent] = field(default_factory=list)
    """Every feedback event in order."""
    returns: list[float] = field(default_factory=list)
    """Training return of each finished episode, for checking a replay."""
    ended_by: str | None = None
    """None when every configured episode ran; "esc" / "closed" when the participant ended it."""
    started_at: str = ""
    """Wall-clock start, ISO 8601 (UTC)."""
    fps: float = 20.0
    """Steps per second the session started at (+/- may have changed it)."""
    phase: str = "recorded"
    """recorded, practice or demo (--protocol paper)."""
    keys: list[str] = field(default_factory=list)
    """The key map the participant saw, one line per action dimension."""
    run_id: str | None = None
    """The MLflow run the session was recorded in, if any."""

    @property
    def episodes_finished(self) -> int:
        return len(self.returns)

    def run_config(self) -> RunConfig:
        return config_from_dict(self.config)

    def to_json(self) -> str:
        data = dataclasses.asdict(self)
        data["events"] = [{"episode": e.episode, "step": e.step, "t": round(e.t, 4), "h": list(e.h)}
                          for e in self.events]
        return json.dumps({"format": FORMAT, "episodes_finished": self.episodes_finished, **data}, indent=1)

    @classmethod
    def from_json(cls, text: str) -> Session:
        try:
            data = json.loads(text)
        except json.JSONDecodeError as exc:
            raise ValueError(f"not a session file (invalid JSON: {exc.msg} at line {exc.lineno})") from None
        if not isinstance(data, dict) or data.get("format") != FORMAT:
            raise ValueError(f"not a session file: expected format {FORMAT!r}")
        data.pop("format")
        data.pop("episodes_finished", None)
        try:
            events = [FeedbackEvent(int(e["episode"]), int(e["step"]), tuple(float(x) for x in e["h"]),
                                    float(e["t"])) for e in data.pop("events")]
            session = cls(events=events, **data)
        except (KeyError, TypeError, ValueError) as exc:
            raise ValueError(f"session file is malformed ({type(exc).__name__}: {exc})") from None
        bad = [e for e in session.events if len(e.h) != session.act_dim]
        if bad:
            raise ValueError(f"session file is malformed: event at episode {bad[0].episode} step {bad[0].step} "
                             f"has {len(bad[0].h)} dimensions, expected {session.act_dim}")
        return session

    def save(self, path: Path) -> None:
        Path(path).write_text(self.to_json())

    @classmethod
    def load(cls, path: Path) -> Session:
        return cls.from_json(Path(path).read_text())


def config_to_dict(config: RunConfig) -> dict[str, Any]:
    """A RunConfig as JSON-able data (tuples become lists; config_from_dict undoes it)."""
    return json.loads(json.dumps(dataclasses.asdict(config)))


def config_from_dict(data: dict[str, Any]) -> RunConfig:
    values = dict(data)
    teacher = values.pop("teacher", None)
    try:
        return RunConfig(teacher=TeacherConfig(**teacher) if teacher else None, **values)
    except TypeError as exc:
        raise ValueError(f"session file has a bad config: {exc}") from None
