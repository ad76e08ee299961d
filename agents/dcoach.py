"""D-COACH (Perez-Dattari et al. 2018): a deep policy learned from corrections alone.

No critic, no reward: on feedback h the actor is regressed towards the
corrected target clip(pi(s) + e h) (normalised action units), one step per
correction, and every ``replay_every`` steps on a minibatch of its small
correction buffer. As in its authors' code, the executed action is the
policy's own: the correction is learned from, not executed. An all-zero h
is no correction: it is treated exactly like None.

The defaults are this harness's D-COACH (Adam, the paper's network sizes).
``AUTHORS_DCOACH`` sets every switch to the low-dimensional-state D-COACH
code the paper cites (ARCHITECTURE.md, "D-COACH as cited").
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym
import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from agents.base import Agent, Proposal, Transition
from agents.compute import Compute
from agents.networks import MultiHeadActor, adam, make_generator
from agents.replay import ReplayBuffer

OPTIMIZERS = ("adam", "sgd")
INITS = ("fan_in", "glorot")
ACTIVATIONS = ("relu", "tanh")


@dataclass(frozen=True)
class DCOACHConfig:
    """D-COACH's hyperparameters; each field says what the cited code does where it differs.

    ``implicit`` marks fields added after grids were stored: at that value a cell keeps its cell_key.
    """

    hidden: tuple[int, ...] = (400, 300)
    """Hidden layer sizes of the policy network (the paper's networks; the cited code: 64, 64)."""
    hidden_activation: str = field(default="relu", metadata={"implicit": "relu"})
    """Hidden-layer activation, relu or tanh (the cited low-dim code: relu; its later general code: tanh)."""
    layer_norm: bool = field(default=False, metadata={"implicit": False})
    """Layer normalisation (with gain and bias) after each hidden linear layer, before the activation
    (the cited code: yes)."""
    init: str = field(default="fan_in", metadata={"implicit": "fan_in"})
    """fan_in: Lillicrap's uniform +-1/sqrt(fan_in) for weights and biases; glorot: Glorot-uniform hidden
    weights and zero biases throughout (TensorFlow's dense-layer defaults, the cited code)."""
    actor_init: float = 0.001
    """Half-width of the uniform init of the output layer's weights (the cited code: 0.003)."""
    optimizer: str = field(default="adam", metadata={"implicit": "adam"})
    """Optimiser of the policy: adam, or sgd (plain gradient descent, no momentum: the cited code)."""
    lr: float = 3e-4
    """Learning rate of the policy's optimiser (the cited code: 3e-4, with sgd)."""
    loss_factor: float = field(default=1.0, metadata={"implicit": 1.0})
    """Factor on the mean squared error in normalised units (the cited code minimises 0.5 x MSE,
    which with sgd halves the step; Adam does not notice)."""
    error_magnitude: float = 1.0
    """e: size of a correction in normalised action units ([-1, 1] per channel; the cited code: 1 on
    its tanh output, the same units)."""
    buffer_size: int = 1000
    """Capacity of the correction buffer, oldest out first (the cited code: 1000)."""
    batch_size: int = 32
    """Minibatch size of the buffer replays (the cited code: 100)."""
    partial_batch: bool = field(default=False, metadata={"implicit": False})
    """While fewer than batch_size corrections are stored, replay len // 4 + 1 of them instead of
    waiting for a full minibatch (the cited code)."""
    min_fill: int = field(default=0, metadata={"implicit": 0})
    """Replay only while the buffer holds more than this many corrections (the cited code: 50)."""
    sample_with_replacement: bool = field(default=True, metadata={"implicit": True})
    """Draw a replay minibatch with replacement (the cited code: without)."""
    replay_every: int = 10
    """Train on a buffer minibatch every this many env steps (the cited code: 10)."""
    replay_episode_clock: bool = field(default=False, metadata={"implicit": False})
    """Count replay_every in steps of the episode from its first step (the cited code replays at
    steps t = 0, 10, 20, ... of every episode) instead of in env steps since the start of the run."""
    replay_on_correction: bool = field(default=False, metadata={"implicit": False})
    """Also replay a minibatch right after each correction's own step, drawn before that correction
    joins the buffer (the cited code)."""
    clear_after_silent_episode: bool = field(default=False, metadata={"implicit": False})
    """At the start of an episode that follows one without any correction, empty the buffer and replay
    nothing during that episode (the cited code)."""

    def __post_init__(self) -> None:
        for name, value, allowed in (("optimizer", self.optimizer, OPTIMIZERS), ("init", self.init, INITS),
                                     ("hidden_activation", self.hidden_activation, ACTIVATIONS)):
            if value not in allowed:
                raise ValueError(f"dcoach config field {name} must be one of {', '.join(allowed)}, got {value!r}")
        for name in ("buffer_size", "batch_size", "replay_every"):
            if getattr(self, name) < 1:
                raise ValueError(f"dcoach config field {name} must be a positive integer, got {getattr(self, name)!r}")
        if self.min_fill < 0:
            raise ValueError(f"dcoach config field min_fill must be 0 or more, got {self.min_fill!r}")


AUTHORS_DCOACH: dict[str, Any] = {
    "hidden": (64, 64),
    "hidden_activation": "relu",
    "layer_norm": True,
    "init": "glorot",
    "actor_init": 0.003,
    "optimizer": "sgd",
    "lr": 3e-4,
    "loss_factor": 0.5,
    "error_magnitude": 1.0,
    "buffer_size": 1000,
    "batch_size": 100,
    "partial_batch": True,
    "min_fill": 50,
    "sample_with_replacement": False,
    "replay_every": 10,
    "replay_episode_clock": True,
    "replay_on_correction": True,
    "clear_after_silent_episode": True,
}
"""DCOACHConfig values of the D-COACH code the paper cites (rperezdattari, D-COACH_Low_Dim_State/NN.py)."""


def corrected_target(action: np.ndarray, h: np.ndarray, e: float) -> np.ndarray:
    """clip(a + e h, -1, 1): D-COACH's label, everything in normalised action units."""
    return np.clip(np.asarray(action, np.float32) + np.float32(e) * np.asarray(h, np.float32), -1.0, 1.0)


def replay_batch_size(stored: int, batch_size: int, min_fill: int, partial_batch: bool) -> int:
    """How many corrections a buffer replay draws now (0: no replay)."""
    if stored == 0 or stored <= min_fill:
        return 0
    if stored >= batch_size:
        return batch_size
    return stored // 4 + 1 if partial_batch else 0


def is_correction(h: np.ndarray | None) -> bool:
    """A correction is an h with a nonzero channel; None and an all-zero h are none."""
    return h is not None and bool(np.any(h))


def build_policy(obs_dim: int, act_dim: int, low: np.ndarray, high: np.ndarray,
                 generator: torch.Generator, config: DCOACHConfig) -> MultiHeadActor:
    """The policy network; the defaults give the harness's actor, draw for draw."""
    policy = MultiHeadActor(obs_dim, act_dim, low, high, generator, config.hidden, heads=1,
                            final_init=config.actor_init)
    linears = [m for m in policy.trunk.modules() if isinstance(m, nn.Linear)]
    if config.init == "glorot":
        with torch.no_grad():
            for lin in linears:
                bound = math.sqrt(6.0 / (lin.in_features + lin.out_features))
                lin.weight.uniform_(-bound, bound, generator=generator)
                lin.bias.zero_()
            policy.out.weight.uniform_(-config.actor_init, config.actor_init, generator=generator)
            policy.out.bias.zero_()
    if config.layer_norm or config.hidden_activation != "relu":
        layers: list[nn.Module] = []
        for lin in linears:
            layers.append(lin)
            if config.layer_norm:
                layers.append(nn.LayerNorm(lin.out_features))
            layers.append(nn.Tanh() if config.hidden_activation == "tanh" else nn.ReLU())
        policy.trunk = nn.Sequential(*layers)
    return policy


class DCOACH(Agent):
    name = "dcoach"
    takes_feedback = True
    assumes_resolution = False  # the paper runs D-COACH's oracle with d = 0
    config_cls = DCOACHConfig
    config: DCOACHConfig
    # One small update per correction: nothing for a GPU or bf16 to speed up, so not implemented.
    devices = ("cpu",)
    precisions = ("fp32",)

    def __init__(self, observation_space: gym.spaces.Box, action_space: gym.spaces.Box,
                 config: DCOACHConfig, rng: np.random.Generator, compute: Compute | None = None) -> None:
        super().__init__(observation_space, action_space, config, rng, compute)
        self.policy = build_policy(self.obs_dim, self.act_dim, self.low, self.high, make_generator(rng), config)
        if config.optimizer == "sgd":
            self.opt: torch.optim.Optimizer = torch.optim.SGD(self.policy.parameters(), lr=config.lr)
        else:
            self.opt = adam(self.policy.parameters(), config.lr)
        self.buffer = ReplayBuffer(config.buffer_size, self.obs_dim, self.act_dim)
        self.center = torch.as_tensor((self.high + self.low) / 2)
        self.half_range = torch.as_tensor((self.high - self.low) / 2)
        self._pending: tuple[np.ndarray, np.ndarray] | None = None
        self.steps = 0
        self.episode_steps = 0
        self.episodes = 0
        self.episode_corrections = 0
        self.replay_enabled = True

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
        tgt = torch.as_tensor(corrected_target(norm.numpy(), h, self.config.error_magnitude))
        return (self.center + self.half_range * tgt).numpy()

    def reset_episode(self) -> None:
        if self.config.clear_after_silent_episode and self.episodes > 0:
            self.replay_enabled = self.episode_corrections > 0
            if not self.replay_enabled:
                self.buffer = ReplayBuffer(self.config.buffer_size, self.obs_dim, self.act_dim)
        self.episodes += 1
        self.episode_steps = 0
        self.episode_corrections = 0

    def observe(self, transition: Transition) -> None:
        self.steps += 1
        self.episode_steps += 1
        h = transition.feedback
        if h is not None and is_correction(h):
            self.episode_corrections += 1
            self._pending = (transition.obs, self.target(transition.proposal.action, h))

    def replay_due(self) -> bool:
        """Whether this step's periodic replay is on (the clock of ``replay_episode_clock``)."""
        if self.config.replay_episode_clock:
            return (self.episode_steps - 1) % self.config.replay_every == 0
        return self.steps % self.config.replay_every == 0

    def update(self) -> dict[str, float]:
        losses: dict[str, float] = {}
        if self._pending is not None:
            obs, tgt = self._pending
            self._pending = None
            losses["loss/policy"] = self._step(torch.as_tensor(obs).view(1, -1), torch.as_tensor(tgt).view(1, -1))
            if self.config.replay_on_correction and (loss := self._replay()) is not None:
                losses["loss/replay_correction"] = loss
            self.buffer.add(obs, tgt, 0.0, obs, False)
        if self.replay_due() and (loss := self._replay()) is not None:
            losses["loss/replay"] = loss
        return losses

    def _replay(self) -> float | None:
        """One step on a minibatch of the buffer, if the buffer may replay now."""
        c = self.config
        n = replay_batch_size(len(self.buffer), c.batch_size, c.min_fill, c.partial_batch) if self.replay_enabled else 0
        if n == 0:
            return None
        if c.sample_with_replacement:
            batch = self.buffer.sample(n, self.rng)
            return self._step(batch["obs"], batch["action"])
        idx = self.rng.choice(len(self.buffer), size=n, replace=False)
        return self._step(torch.from_numpy(self.buffer.obs[idx]), torch.from_numpy(self.buffer.action[idx]))

    def _step(self, obs: torch.Tensor, target: torch.Tensor) -> float:
        # The loss is taken in normalised units so every channel counts alike.
        pred = (self.policy(obs)[:, 0] - self.center) / self.half_range
        loss = self.config.loss_factor * F.mse_loss(pred, (target - self.center) / self.half_range)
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
