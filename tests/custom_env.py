"""A custom env registered on import, for ``--env tests.custom_env:ShortPendulum-v0`` (gymnasium's module:id).

Nothing imports this module but the env id itself: the harness imports it, in
the CLI process and in every grid worker, because the id names it.
"""

from __future__ import annotations

import gymnasium as gym

#: Its registered time limit: short, so runs on it are quick.
STEPS = 30

if "ShortPendulum-v0" not in gym.registry:
    gym.register("ShortPendulum-v0", entry_point="gymnasium.envs.classic_control.pendulum:PendulumEnv",
                 max_episode_steps=STEPS)
