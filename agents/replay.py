"""Replay buffers: preallocated arrays, vectorised sampling, no Python loops."""

from __future__ import annotations

import numpy as np
import torch


class ReplayBuffer:
    """FIFO buffer of (s, a, r, s', terminal, head) with uniform sampling."""

    def __init__(self, capacity: int, obs_dim: int, act_dim: int) -> None:
        self.capacity = int(capacity)
        # Grow lazily so a 1M-capacity buffer costs memory only for what is stored.
        self._alloc = min(self.capacity, 4096)
        self.obs = np.zeros((self._alloc, obs_dim), np.float32)
        self.action = np.zeros((self._alloc, act_dim), np.float32)
        self.reward = np.zeros((self._alloc, 1), np.float32)
        self.next_obs = np.zeros((self._alloc, obs_dim), np.float32)
        self.done = np.zeros((self._alloc, 1), np.float32)
        self.head = np.zeros((self._alloc,), np.int64)
        self.size = 0
        self.pos = 0

    def _grow(self) -> None:
        new = min(self.capacity, self._alloc * 2)
        for name in ("obs", "action", "reward", "next_obs", "done", "head"):
            old = getattr(self, name)
            arr = np.zeros((new,) + old.shape[1:], old.dtype)
            arr[: self._alloc] = old
            setattr(self, name, arr)
        self._alloc = new

    def add(self, obs: np.ndarray, action: np.ndarray, reward: float, next_obs: np.ndarray,
            terminal: bool, head: int = 0) -> None:
        if self.pos >= self._alloc:
            self._grow()
        i = self.pos
        self.obs[i] = obs
        self.action[i] = action
        self.reward[i] = reward
        self.next_obs[i] = next_obs
        self.done[i] = float(terminal)
        self.head[i] = head
        self.pos = (self.pos + 1) % self.capacity
        self.size = min(self.size + 1, self.capacity)

    def sample(self, batch_size: int, rng: np.random.Generator) -> dict[str, torch.Tensor]:
        idx = rng.integers(0, self.size, size=batch_size)
        return {
            "obs": torch.from_numpy(self.obs[idx]),
            "action": torch.from_numpy(self.action[idx]),
            "reward": torch.from_numpy(self.reward[idx]),
            "next_obs": torch.from_numpy(self.next_obs[idx]),
            "done": torch.from_numpy(self.done[idx]),
            "head": torch.from_numpy(self.head[idx]),
        }

    def __len__(self) -> int:
        return self.size
