"""The synthetic teacher: a resolution-d oracle with a rate schedule and erroneous feedback."""

from __future__ import annotations

import numpy as np

from harness.teachers.base import FeedbackContext
from harness.teachers.errors import ERROR_MODELS, ErrorModel
from harness.teachers.experts import Expert
from harness.teachers.schedule import RateSchedule


def oracle_feedback(expert_action: np.ndarray, action: np.ndarray, d: np.ndarray) -> np.ndarray:
    """h = sign(a* - a) per dimension where |a* - a| > d, else 0."""
    diff = np.asarray(expert_action, np.float64) - np.asarray(action, np.float64)
    return np.where(np.abs(diff) > d, np.sign(diff), 0.0).astype(np.float32)


class OracleTeacher:
    """Compares the proposed action with an expert's, as the paper's oracle does.

    ``feedback`` returns None when the coin does not land, and also when every
    channel is within d unless ``zero_feedback`` is set, when it returns h = 0.
    Every step draws the same random numbers (one coin, one uniform per
    action dimension for the error model) whatever happens, so for a given
    seed every agent meets the same coin flips and the same mistakes.
    """

    def __init__(self, expert: Expert, d: np.ndarray | float, schedule: RateSchedule,
                 error_rate: float, error_model: str | ErrorModel, rng: np.random.Generator,
                 act_dim: int, name: str = "oracle", zero_feedback: bool = False) -> None:
        if not 0.0 <= error_rate <= 1.0:
            raise ValueError(f"error rate {error_rate} is outside [0, 1]")
        self.expert, self.schedule, self.error_rate, self.rng = expert, schedule, error_rate, rng
        self.d = np.broadcast_to(np.asarray(d, np.float64), (act_dim,)).copy()
        self.error_model = ERROR_MODELS[error_model] if isinstance(error_model, str) else error_model
        self.act_dim = act_dim
        self.name = name
        # The authors' oracle returns h = 0 (not None) when the coin lands but every channel is
        # within d; their agent stores such an event in B_c with the uncorrected action.
        self.zero_feedback = zero_feedback
        self.last_was_error = False
        self.last_flips = 0

    def feedback(self, obs: np.ndarray, action: np.ndarray, ctx: FeedbackContext) -> np.ndarray | None:
        coin = self.rng.random()
        u = self.rng.random(self.act_dim)
        self.last_was_error, self.last_flips = False, 0
        if coin >= self.schedule(ctx.episode - 1):
            return None
        h = oracle_feedback(self.expert(obs), action, self.d)
        if not h.any():
            return h if self.zero_feedback else None  # a negated or flipped zero is still zero
        corrupted, self.last_was_error = self.error_model(h, self.error_rate, u)
        self.last_flips = int(np.count_nonzero(corrupted != h))
        return corrupted.astype(np.float32)
