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


@runtime_checkable
class Teacher(Protocol):
    """Anything that judges proposed actions.

    ``feedback`` returns h with at least one nonzero entry, or None when no
    feedback is given this step. ``last_was_error`` tells the loop whether the
    h just returned was deliberately corrupted (synthetic teachers only), and
    ``last_flips`` how many of its components were flipped.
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
