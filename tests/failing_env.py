"""Envs that fail on purpose, for the grid's failure-isolation test.

A grid lists this module under ``imports:``; the grid process and every
worker import it, so the ids below are registered wherever a cell runs.
"""

from __future__ import annotations

import os
import signal

import gymnasium as gym
from gymnasium.envs.classic_control.pendulum import PendulumEnv

#: Steps after which the envs below fail (episode 2 with max_episode_steps 20).
FAIL_AFTER = 25


class FailingPendulum(PendulumEnv):
    """Pendulum that raises after FAIL_AFTER steps: a cell that raises."""

    def step(self, action):
        self._count = getattr(self, "_count", 0) + 1
        if self._count > FAIL_AFTER:
            raise RuntimeError("FailingPendulum: injected failure")
        return super().step(action)


class DyingPendulum(PendulumEnv):
    """Pendulum that SIGKILLs its own process after FAIL_AFTER steps: a worker that dies."""

    def step(self, action):
        self._count = getattr(self, "_count", 0) + 1
        if self._count > FAIL_AFTER:
            os.kill(os.getpid(), signal.SIGKILL)
        return super().step(action)


for _id, _cls in (("FailingPendulum-v0", "FailingPendulum"), ("DyingPendulum-v0", "DyingPendulum")):
    if _id not in gym.registry:
        gym.register(_id, entry_point=f"tests.failing_env:{_cls}", max_episode_steps=200)
