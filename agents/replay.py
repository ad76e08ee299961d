"""Replay buffers: preallocated arrays, vectorised sampling, no Python loops."""

from __future__ import annotations

import numpy as np
import torch

#: The float columns of a stored row, in order (``head`` is kept apart, as int64).
FIELDS = ("obs", "action", "reward", "next_obs", "done")


class ReplayBuffer:
    """FIFO buffer of (s, a, r, s', terminal, head) with uniform sampling.

    The float fields live side by side in one row-major array (``obs``, ``action``, ... are views
    of its columns), so a minibatch is one gather and one tensor whose columns the update reads.
    """

    # Views of ``rows``' columns, bound by ``_bind`` (one per name in FIELDS).
    obs: np.ndarray
    action: np.ndarray
    reward: np.ndarray
    next_obs: np.ndarray
    done: np.ndarray

    def __init__(self, capacity: int, obs_dim: int, act_dim: int) -> None:
        self.capacity = int(capacity)
        self.widths = {"obs": obs_dim, "action": act_dim, "reward": 1, "next_obs": obs_dim, "done": 1}
        # Grow lazily so a 1M-capacity buffer costs memory only for what is stored.
        self._alloc = min(self.capacity, 4096)
        self.rows = np.zeros((self._alloc, sum(self.widths.values())), np.float32)
        self.head = np.zeros((self._alloc,), np.int64)
        self._bind()
        self.size = 0
        self.pos = 0

    def _bind(self) -> None:
        """The field attributes as column views of ``rows``; ``slices`` the same for tensors."""
        start, self.slices = 0, {}
        for name in FIELDS:
            self.slices[name] = slice(start, start + self.widths[name])
            setattr(self, name, self.rows[:, self.slices[name]])
            start += self.widths[name]

    def _grow(self) -> None:
        new = min(self.capacity, self._alloc * 2)
        rows = np.zeros((new, self.rows.shape[1]), np.float32)
        rows[: self._alloc] = self.rows
        head = np.zeros((new,), np.int64)
        head[: self._alloc] = self.head
        self.rows, self.head, self._alloc = rows, head, new
        self._bind()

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

    def sample(self, batch_size: int, rng: np.random.Generator, device: str | torch.device = "cpu",
               ) -> dict[str, torch.Tensor]:
        """A uniform minibatch (with replacement) as column views of one tensor on ``device``."""
        idx = rng.integers(0, self.size, size=batch_size)
        rows = torch.from_numpy(self.rows[idx])
        head = torch.from_numpy(self.head[idx])
        if str(device) != "cpu":
            rows, head = rows.to(device, non_blocking=True), head.to(device, non_blocking=True)
        batch = {name: rows[:, s] for name, s in self.slices.items()}
        batch["head"] = head
        return batch

    def __len__(self) -> int:
        return self.size
