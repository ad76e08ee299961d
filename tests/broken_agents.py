"""Agents that each break one rule of harness/tools/conformance.py, for ``ppmp check-agent``'s own tests."""

from __future__ import annotations

from typing import Any

import numpy as np

from agents.base import Agent, Proposal
from agents.ddpg import DDPG, DDPGConfig


class NoUpdate(Agent):
    """Forgets ``update`` (and the rest): it cannot be built."""

    config_cls = DDPGConfig

    def propose(self, obs: np.ndarray) -> Proposal:
        return Proposal(np.zeros(self.act_dim, np.float32), obs)


class Noisy(DDPG):
    """Explores with numpy's global RNG: the same seed gives another curve."""

    def propose(self, obs: np.ndarray) -> Proposal:
        proposal = super().propose(obs)
        return Proposal(self.clip(proposal.action + np.random.normal(0.0, 0.5, self.act_dim)), obs, proposal.info)


class Unbounded(DDPG):
    """Executes ten times what it proposes, past the bounds."""

    def correct(self, proposal: Proposal, h: np.ndarray | None) -> np.ndarray:
        return proposal.action * 10.0 + 5.0


class Amnesiac(DDPG):
    """Loads a checkpoint and ignores it."""

    def load_state_dict(self, state: dict[str, Any]) -> None:
        pass
