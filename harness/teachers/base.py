"""The Teacher protocol: corrective feedback h in {-1, 0, 1}^n on a proposed action."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np


@dataclass(frozen=True)
class FeedbackContext:
    """Where in the run the feedback is asked for."""

    episode: int
    """Training episode, counted from 1."""
    step: int
    """Step within the episode, counted from 0."""
    episode_return: float = 0.0
    """Return of this episode so far (the rewards of steps 0 .. step-1); a human teacher shows it."""
    past_returns: tuple[float, ...] = ()
    """Training returns of the run's finished episodes, oldest first (a teacher that quits after success)."""


class EndSession(Exception):
    """Raised by a teacher's ``feedback`` to end the run cleanly (a human pressed Esc).

    The loop stops at once, drops the unfinished episode and returns normally
    with every finished one (logged, checkpointed). ``reason`` says why
    (``"esc"``, ``"closed"``, ``"skip"``).
    """

    def __init__(self, reason: str = "esc") -> None:
        super().__init__(reason)
        self.reason = reason


@runtime_checkable
class Teacher(Protocol):
    """Anything that judges proposed actions.

    ``feedback`` returns h with at least one nonzero entry, or None when no
    feedback is given this step. ``last_was_error`` tells the loop whether the
    h just returned was deliberately corrupted (synthetic teachers only), and
    ``last_flips`` how many of its components were flipped.

    Optional, for teachers that watch the env (the human one): a method
    ``attach(env)``, which the loop calls once with its training env before
    the first episode (made with ``train(..., render_mode=...)`` so that
    ``env.render()`` gives frames), and ``feedback`` may raise EndSession.
    """

    name: str
    last_was_error: bool
    last_flips: int

    def feedback(self, obs: np.ndarray, action: np.ndarray, ctx: FeedbackContext) -> np.ndarray | None:
        ...


class NoTeacher:
    """Never gives feedback (DDPG, or any agent run autonomously)."""

    name = "none"
    last_was_error = False
    last_flips = 0

    def feedback(self, obs: np.ndarray, action: np.ndarray, ctx: FeedbackContext) -> np.ndarray | None:
        return None
