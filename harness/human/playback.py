"""ReplayTeacher: gives a recorded session's h at the recorded (episode, step), nothing elsewhere."""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np

from harness.human.session import FeedbackEvent, Session
from harness.teachers.base import EndSession, FeedbackContext


class ReplayTeacher:
    """Replays feedback events; with the session's agent, config and seed the returns repeat exactly.

    It uses no randomness and ignores ``obs`` and ``action``: what it replays
    is what the person pressed, at the time they pressed it. With
    ``stop_after`` it ends the run (EndSession) where a session that was
    ended early ended: at the first step after that many episodes.
    """

    last_was_error = False
    last_flips = 0

    def __init__(self, events: Iterable[FeedbackEvent], name: str = "replay",
                 stop_after: int | None = None) -> None:
        self.name, self.stop_after = name, stop_after
        self._h: dict[tuple[int, int], np.ndarray] = {}
        for e in events:
            self._h[(e.episode, e.step)] = np.asarray(e.h, np.float32)

    @classmethod
    def from_session(cls, session: Session, name: str = "replay",
                     stop_after: int | None = None) -> ReplayTeacher:
        return cls(session.events, name, stop_after)

    def __len__(self) -> int:
        return len(self._h)

    def feedback(self, obs: np.ndarray, action: np.ndarray, ctx: FeedbackContext) -> np.ndarray | None:
        if self.stop_after is not None and ctx.episode > self.stop_after:
            raise EndSession("end of recording")
        h = self._h.get((ctx.episode, ctx.step))
        return None if h is None else h.copy()
