"""D-COACH (Perez-Dattari et al. 2018): a deep policy learned from corrections alone.

No critic, no reward: on feedback h the actor is regressed towards the
corrected target clip(pi(s) + e h) (normalised action units), one step per
correction, and every ``replay_every`` steps on a minibatch of its small
correction buffer. As in its authors' code, the executed action is the
policy's own: the correction is learned from, not executed.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np
import torch
import torch.nn.functional as F

from agents.base import Agent, Proposal, Transition
from agents.networks import MultiHeadActor, adam, make_generator
from agents.replay import ReplayBuffer


@dataclass(frozen=True)
class DCOACHConfig:
    """D-COACH's hyperparameters."""

    hidden: tuple[int, ...] = (400, 300)
    """Hidden layer sizes of the policy network (the paper's networks)."""
    lr: float = 3e-4
    """Adam learning rate of the policy."""
    error_magnitude: float = 1.0
    """e: size of a correction in normalised action units ([-1, 1] per channel)."""
    buffer_size: int = 1000
    """Capacity of the correction buffer."""
    batch_size: int = 32
    """Minibatch size of the buffer replays."""
    replay_every: int = 10
    """Train on a buffer minibatch every this many env steps."""
    actor_init: float = 0.001
    """Half-width of the uniform init of the output layer."""


#: DCOACHConfig fields that reproduce the cited D-COACH code (the ``authors`` preset applies them).
AUTHORS_DCOACH: dict[str, Any] = {}


class DCOACH(Agent):
    name = "dcoach"
    takes_feedback = True
    assumes_resolution = False  # the paper runs D-COACH's oracle with d = 0
    config_cls = DCOACHConfig
    config: DCOACHConfig

    def __init__(self, observation_space: gym.spaces.Box, action_space: gym.spaces.Box,
                 config: DCOACHConfig, rng: np.random.Generator) -> None:
        super().__init__(observation_space, action_space, config, rng)
        self.policy = MultiHeadActor(self.obs_dim, self.act_dim, self.low, self.high, make_generator(rng),
                                     config.hidden, heads=1, final_init=config.actor_init)
        self.opt = adam(self.policy.parameters(), config.lr)
        self.buffer = ReplayBuffer(config.buffer_size, self.obs_dim, self.act_dim)
        self.center = torch.as_tensor((self.high + self.low) / 2)
        self.half_range = torch.as_tensor((self.high - self.low) / 2)
        self._pending: tuple[np.ndarray, np.ndarray] | None = None
        self.steps = 0

    def _act(self, obs: np.ndarray) -> np.ndarray:
        with torch.inference_mode():
            return self.policy(torch.as_tensor(obs, dtype=torch.float32).view(1, -1))[0, 0].numpy()

    def propose(self, obs: np.ndarray) -> Proposal:
        return Proposal(action=self.clip(self._act(obs)), obs=obs)

    def act_greedy(self, obs: np.ndarray) -> np.ndarray:
        return self.clip(self._act(obs))

    def target(self, action: np.ndarray, h: np.ndarray) -> np.ndarray:
        """clip(pi(s) + e h) in normalised units, mapped back to env units."""
        norm = (torch.as_tensor(action) - self.center) / self.half_range
        tgt = torch.clamp(norm + self.config.error_magnitude * torch.as_tensor(h), -1.0, 1.0)
        return (self.center + self.half_range * tgt).numpy()

    def observe(self, transition: Transition) -> None:
        self.steps += 1
        if transition.feedback is not None:
            tgt = self.target(transition.proposal.action, transition.feedback)
            self.buffer.add(transition.obs, tgt, 0.0, transition.obs, False)
            self._pending = (transition.obs, tgt)

    def update(self) -> dict[str, float]:
        losses: dict[str, float] = {}
        if self._pending is not None:
            obs, tgt = self._pending
            self._pending = None
            losses["loss/policy"] = self._step(torch.as_tensor(obs).view(1, -1), torch.as_tensor(tgt).view(1, -1))
        if self.steps % self.config.replay_every == 0 and len(self.buffer) >= self.config.batch_size:
            batch = self.buffer.sample(self.config.batch_size, self.rng)
            losses["loss/replay"] = self._step(batch["obs"], batch["action"])
        return losses

    def _step(self, obs: torch.Tensor, target: torch.Tensor) -> float:
        # The loss is taken in normalised units so every channel counts alike.
        pred = (self.policy(obs)[:, 0] - self.center) / self.half_range
        loss = F.mse_loss(pred, (target - self.center) / self.half_range)
        self.opt.zero_grad(set_to_none=True)
        loss.backward()
        self.opt.step()
        return float(loss.detach())

    def state_dict(self, include_optimizers: bool = True) -> dict[str, Any]:
        state: dict[str, Any] = {"policy": self.policy.state_dict(), "steps": self.steps}
        if include_optimizers:
            state["opt"] = self.opt.state_dict()
        return state

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.policy.load_state_dict(state["policy"])
        if "opt" in state:
            self.opt.load_state_dict(state["opt"])
        self.steps = int(state.get("steps", 0))
