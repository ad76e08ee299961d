"""Exploration noise processes."""

from __future__ import annotations

import numpy as np


class OrnsteinUhlenbeck:
    """Ornstein-Uhlenbeck process, discretised as in the reference DDPG code.

    x_{k+1} = x_k + theta (mu - x_k) dt + sigma sqrt(dt) N(0, 1), in action units.
    """

    def __init__(self, size: int, rng: np.random.Generator, sigma: float = 0.3,
                 theta: float = 0.15, dt: float = 0.01, mu: float = 0.0) -> None:
        self.size, self.rng = size, rng
        self.sigma, self.theta, self.dt, self.mu = sigma, theta, dt, mu
        self.state = np.full(size, mu, dtype=np.float64)

    def reset(self) -> None:
        self.state[:] = self.mu

    def __call__(self) -> np.ndarray:
        self.state += self.theta * (self.mu - self.state) * self.dt + \
            self.sigma * np.sqrt(self.dt) * self.rng.standard_normal(self.size)
        return self.state.astype(np.float32)
