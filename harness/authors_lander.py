"""The authors' LunarLander: gymnasium's LunarLanderContinuous-v3 with the observation and reward of gym 0.10.5.

The authors ran gym's LunarLanderContinuous-v2 before gym 0.10.6. Diffed against gymnasium 1.4's v3 (the
fidelity guide lists the diff), one change alters what an agent sees or earns: gym commit 608cb3f (0.10.6)
divided the height above the pad, observation 1, by half the viewport's height (VIEWPORT_H/SCALE/2) where it had
divided by half its width (VIEWPORT_W/SCALE/2). So in the authors' env the height reads 2/3 of v3's (the start
reads about 0.94, not 1.41), and the shaping reward, which takes the distance sqrt(x^2 + y^2) from observations 0
and 1, pays the authors' distance. Everything else (physics, engines, dispersion draws, termination, the
1000-step limit) is v3's; the other differences of the diff (wind, a new Box2D world per reset, particles only
when rendering, actions clipped instead of asserted) change nothing an agent sees or earns.
"""

from __future__ import annotations

import math

from gymnasium.envs.box2d.lunar_lander import FPS, LEG_DOWN, SCALE, VIEWPORT_H, VIEWPORT_W, LunarLander

#: The id it is registered under (harness/envs.py): the authors' id with our suffix.
AUTHORS_LANDER_ID = "LunarLanderContinuousAuthors-v2"
#: Observation 1 in the authors' env over observation 1 in v3.
HEIGHT_RATIO = VIEWPORT_H / VIEWPORT_W


def authors_shaping(x: float, y: float, vx: float, vy: float, angle: float, leg0: float, leg1: float) -> float:
    """The shaping potential of gym 0.10.5's LunarLander (its observations 0-4, 6, 7; y in its own scaling)."""
    return (-100 * math.sqrt(x * x + y * y) - 100 * math.sqrt(vx * vx + vy * vy) - 100 * abs(angle)
            + 10 * leg0 + 10 * leg1)


class AuthorsLunarLander(LunarLander):
    """LunarLanderContinuous-v3 with gym 0.10.5's height observation and the shaping reward it implies."""

    def __init__(self, render_mode: str | None = None, **kwargs) -> None:
        super().__init__(render_mode=render_mode, continuous=True, **kwargs)
        self._authors_shaping: float | None = None

    def _authors_state(self) -> tuple[float, ...]:
        """The state as gym 0.10.5 computed it, in float64 (gymnasium's but for the height's divisor)."""
        pos, vel = self.lander.position, self.lander.linearVelocity
        return ((pos.x - VIEWPORT_W / SCALE / 2) / (VIEWPORT_W / SCALE / 2),
                (pos.y - (self.helipad_y + LEG_DOWN / SCALE)) / (VIEWPORT_W / SCALE / 2),
                vel.x * (VIEWPORT_W / SCALE / 2) / FPS, vel.y * (VIEWPORT_H / SCALE / 2) / FPS,
                self.lander.angle,
                1.0 if self.legs[0].ground_contact else 0.0, 1.0 if self.legs[1].ground_contact else 0.0)

    def step(self, action):
        before = self.prev_shaping  # v3's potential before this step (None on reset's first step)
        obs, reward, terminated, truncated, info = super().step(action)
        x, y, vx, vy, angle, leg0, leg1 = self._authors_state()
        shaping = authors_shaping(x, y, vx, vy, angle, leg0, leg1)
        if before is not None and not terminated:  # a terminal step pays a flat +-100 in both versions
            reward = reward - (self.prev_shaping - before) + (shaping - self._authors_shaping)
        self._authors_shaping = shaping
        obs[1] = y
        return obs, reward, terminated, truncated, info
