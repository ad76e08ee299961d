"""Feedback-rate schedules: the probability that the teacher speaks in episode i."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class RateSchedule:
    """The reference code's linear anneal: p(i) = amount * clip((end - i) / span, 0, 1).

    ``i`` counts training episodes from 0, as in the reference code, so
    episode 1 of the harness is i = 0.
    """

    amount: float = 0.3
    """Feedback probability per step while the schedule is flat."""
    end: float = 50.0
    """Episode index at which feedback stops entirely."""
    span: float = 40.0
    """Number of episodes over which the rate falls from ``amount`` to 0."""

    def __call__(self, i: int) -> float:
        return rate(i, self.amount, self.end, self.span)


def rate(i: int, amount: float, end: float, span: float) -> float:
    """p(i) = amount * clip((end - i) / span, 0, 1)."""
    return float(amount * np.clip((end - i) / span, 0.0, 1.0))


#: The reference code's schedule per environment (Pendulum and LunarLander: end 50, span 40;
#: MountainCar: end 100, span 90); other envs get the Pendulum schedule.
DEFAULT_SCHEDULES: dict[str, RateSchedule] = {
    "Pendulum-v1": RateSchedule(0.3, 50, 40),
    "LunarLanderContinuous-v3": RateSchedule(0.3, 50, 40),
    "MountainCarContinuous-v0": RateSchedule(0.3, 100, 90),
}


def default_schedule(env_id: str) -> RateSchedule:
    return DEFAULT_SCHEDULES.get(env_id, RateSchedule())
