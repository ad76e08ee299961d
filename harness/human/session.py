"""A recorded teaching session: every feedback event plus what is needed to replay it.

Saved as ``session.json`` on the run; one format for a window session and a browser session. With the
same agent, config and seed the loop is deterministic, so giving the recorded h at the recorded
(episode, step) reproduces the episode returns exactly (ReplayTeacher), whatever else the file holds.

Format 2 adds what a browser measures: each key event with its timings (``inputs``) and, on each feedback
event, the latency of the key press behind it. Format 1 files (window sessions before it) read as format 2
with none of that; the replay reads (episode, step, h) only, so both replay alike.
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from harness.config import RunConfig
from harness.teachers.config import TeacherConfig

FORMAT = "ppmp-human-session/2"
#: The formats ``Session.from_json`` reads (format 1: no key timings).
READS = ("ppmp-human-session/1", FORMAT)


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
    latency: float | None = None
    """Display to key press, in seconds, of the newest key press behind this h: the press's
    ``performance.now()`` minus the one at which the frame then on screen was drawn (the page's clock);
    None in a window session."""
    rtt: float | None = None
    """The round trip (ping to pong, server clock) last measured before this step, in seconds; None in a
    window session or before the first pong."""


@dataclass(frozen=True)
class KeyInput:
    """One key event a browser sent, with its timings (every one, feedback keys and session keys alike)."""

    code: str
    """``KeyboardEvent.code`` (the key's place: "ArrowLeft", "KeyA", "Space")."""
    down: bool
    """keydown (True) or keyup; the page sends no auto-repeated keydown."""
    seq: int
    """The page's count of key events sent, from 0: a gap would be a lost event."""
    frame: int
    """Id of the frame on screen at the event (-1: none yet)."""
    client_ms: float
    """``performance.now()`` at the event, on the page's clock (milliseconds)."""
    shown_ms: float | None
    """``performance.now()`` when that frame was drawn (None: no frame yet)."""
    server_ns: int
    """``time.monotonic_ns()`` when the server received the event, minus the session's ``origin_ns``."""
    recorded_ns: int
    """``time.monotonic_ns()`` when the session's loop took it into the key state, minus ``origin_ns``."""
    rtt: float | None
    """The round trip last measured when the event arrived, in seconds (None before the first pong)."""
    seen: tuple[int, int] | None
    """(episode, step) the frame on screen showed: the state the participant was looking at."""
    applied: tuple[int, int]
    """(episode, step) whose feedback first read the key state after the event."""
    key: str | None = None
    """The key map's name of a feedback key ("left"), the session command of a session key ("pause"), or None."""

    @property
    def display_to_key(self) -> float | None:
        """Seconds from the frame on screen being drawn to the event (the page's clock)."""
        return None if self.shown_ms is None else (self.client_ms - self.shown_ms) / 1000.0

    @property
    def lag(self) -> int | None:
        """Env steps from the state on screen to the step the event reached (None across an episode end)."""
        if self.seen is None or self.seen[0] != self.applied[0]:
            return None
        return self.applied[1] - self.seen[1]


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
    source: str = "window"
    """Where the participant sat: "window" (``ppmp teach``) or "browser" (``ppmp serve-teach``)."""
    inputs: list[KeyInput] = field(default_factory=list)
    """Every key event of a browser session in arrival order, with its timings (empty for a window)."""
    origin_ns: int | None = None
    """``time.monotonic_ns()`` on the server at the session's start: the zero of the inputs' server times
    (comparable with other monotonic times of that host only)."""

    @property
    def episodes_finished(self) -> int:
        return len(self.returns)

    def run_config(self) -> RunConfig:
        return config_from_dict(self.config)

    def to_json(self) -> str:
        data = dataclasses.asdict(self)
        data["events"] = [_event_data(e) for e in self.events]
        return json.dumps({"format": FORMAT, "episodes_finished": self.episodes_finished, **data}, indent=1)

    @classmethod
    def from_json(cls, text: str) -> Session:
        try:
            data = json.loads(text)
        except json.JSONDecodeError as exc:
            raise ValueError(f"not a session file (invalid JSON: {exc.msg} at line {exc.lineno})") from None
        if not isinstance(data, dict) or data.get("format") not in READS:
            raise ValueError(f"not a session file: expected format {' or '.join(map(repr, READS))}")
        data.pop("format")
        data.pop("episodes_finished", None)
        try:
            events = [FeedbackEvent(int(e["episode"]), int(e["step"]), tuple(float(x) for x in e["h"]),
                                    float(e["t"]), _optional(e.get("latency")), _optional(e.get("rtt")))
                      for e in data.pop("events")]
            inputs = [_key_input(k) for k in data.pop("inputs", [])]
            session = cls(events=events, inputs=inputs, **data)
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


def _event_data(e: FeedbackEvent) -> dict[str, Any]:
    """An event as the file holds it: the measured latencies only where there are some."""
    data: dict[str, Any] = {"episode": e.episode, "step": e.step, "t": round(e.t, 4), "h": list(e.h)}
    if e.latency is not None:
        data["latency"] = round(e.latency, 6)
    if e.rtt is not None:
        data["rtt"] = round(e.rtt, 6)
    return data


def _optional(value: Any) -> float | None:
    return None if value is None else float(value)


def _pair(value: Any) -> tuple[int, int] | None:
    return None if value is None else (int(value[0]), int(value[1]))


def _key_input(k: dict[str, Any]) -> KeyInput:
    applied = _pair(k["applied"])
    if applied is None:
        raise ValueError("a key input without the step it reached (applied)")
    return KeyInput(str(k["code"]), bool(k["down"]), int(k["seq"]), int(k["frame"]), float(k["client_ms"]),
                    _optional(k.get("shown_ms")), int(k["server_ns"]), int(k["recorded_ns"]),
                    _optional(k.get("rtt")), _pair(k.get("seen")), applied, k.get("key"))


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
