"""Off-policy actor-critic core shared by DDPG and PPMP/PMP.

A K-head actor (K = 1 for DDPG), a critic with the action entering at the
second layer, target networks, a replay buffer of (s, a, r, s', terminal, head)
and OU exploration. PPMP adds the Selector and the Predictor on top.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym
import numpy as np
import torch

from agents.autograd import AutogradLearner
from agents.base import Agent, Proposal, Transition
from agents.compute import Compute
from agents.fused import ActorCriticLearner, Precision
from agents.networks import INIT_SCHEMES, Critic, MultiHeadActor, make_generator
from agents.noise import OrnsteinUhlenbeck
from agents.replay import ReplayBuffer


@dataclass(frozen=True)
class ActorCriticConfig:
    """Hyperparameters shared by DDPG and PPMP; defaults are the paper's."""

    hidden: tuple[int, ...] = (400, 300)
    """Hidden layer sizes of actor and critic."""
    heads: int = 1
    """Number of actor heads K (DDPG: 1)."""
    lr_actor: float = 1e-4
    """Adam learning rate of the actor."""
    lr_critic: float = 2e-3
    """Adam learning rate of the critic (the reference code's 0.002)."""
    tau: float = 0.003
    """Soft target mixing factor."""
    gamma: float = 0.99
    """Discount rate."""
    batch_size: int = 64
    """Minibatch size N."""
    buffer_size: int = 1_000_000
    """Replay buffer capacity B."""
    ou_sigma: float = 0.3
    """OU volatility (action units)."""
    ou_theta: float = 0.15
    """OU damping."""
    ou_dt: float = 0.01
    """OU time step."""
    actor_init: float = 0.001
    """Half-width of the uniform init of the actor's output layer (the paper's "initial
    variance", which the authors' code uses as this bound); sets how far the K heads differ at first."""
    critic_init: float = 0.003
    """Half-width of the uniform init of the critic's output layer (Lillicrap et al.)."""
    learning_starts: int = 64
    """Updates begin once the buffer holds this many transitions (at least a batch)."""
    # -- fidelity switches (ARCHITECTURE.md, "Fidelity to the authors' code") ---------------------
    # ``implicit`` is the behaviour before the field existed: a run at that value keeps its cell_key.
    init: str = field(default="authors", metadata={"implicit": "lillicrap"})
    """Network initialisation of every network: authors (the authors' code, tflearn's defaults: truncated
    normal sigma 0.02 and zero biases in hidden layers, zero output biases; the default since the ablation
    of docs/guide/fidelity.md, "Which detail matters") or lillicrap (fan-in uniform, biases too: the default before)."""
    ou_reset: bool = field(default=True, metadata={"implicit": True})
    """Reset the OU noise at the start of every episode (the authors' code never reset it)."""
    timeout_terminal: bool = field(default=False, metadata={"implicit": False})
    """Store a time-limit end as terminal, so its target is y = r (the authors' code, through gym's
    old done flag); the default bootstraps through it."""
    bn_affine: bool = field(default=False, metadata={"implicit": False})
    """A learnable per-unit scale and shift after the actor's (and predictor's) hidden layers and the
    critic's first: the authors' tflearn batch norm, which ran in inference mode and so never
    normalised. Their learning step runs by autograd (agents/autograd.py), about half as fast."""


#: |pre-tanh| above this counts as saturated: tanh' = 1 - tanh^2 < 0.01 there, so the policy
#: gradient reaching the head is under 1% of its value at 0 (at about 9 it is exactly 0 in float32).
SATURATION_THRESHOLD = 3.0
#: Replay states the per-episode saturation probe reads: evenly spaced over the buffer, no RNG drawn.
PROBE_STATES = 256


def probe_indices(filled: int, states: int = PROBE_STATES) -> np.ndarray:
    """Evenly spaced indices into a buffer holding ``filled`` transitions (all of them if fewer)."""
    return np.unique(np.linspace(0, filled - 1, min(states, filled)).round().astype(np.int64))


def saturation(pre_tanh: np.ndarray, threshold: float = SATURATION_THRESHOLD) -> tuple[float, float]:
    """(share of states where some head's |pre-tanh| exceeds ``threshold``, the largest |pre-tanh|).

    ``pre_tanh``: (states, K, act_dim).
    """
    magnitude = np.abs(pre_tanh).reshape(len(pre_tanh), -1)
    return float(np.mean(magnitude.max(axis=1) > threshold)), float(magnitude.max())


class ActorCriticAgent(Agent):
    """DDPG generalised to K heads; subclasses override ``propose``/``correct``."""

    config: ActorCriticConfig

    def __init__(self, observation_space: gym.spaces.Box, action_space: gym.spaces.Box,
                 config: ActorCriticConfig, rng: np.random.Generator, compute: Compute | None = None) -> None:
        if config.init not in INIT_SCHEMES:
            raise ValueError(f"init must be one of {', '.join(INIT_SCHEMES)}, got {config.init!r}")
        super().__init__(observation_space, action_space, config, rng, compute)
        g = make_generator(rng)
        c = config
        # Built on the CPU from the CPU generator (the same weights on every device), then moved.
        dev = self.compute.device
        self.actor = MultiHeadActor(self.obs_dim, self.act_dim, self.low, self.high, g,
                                    c.hidden, c.heads, c.actor_init, c.init, c.bn_affine).to(dev)
        self.critic = Critic(self.obs_dim, self.act_dim, g, c.hidden, c.critic_init, c.init, c.bn_affine).to(dev)
        self.actor_target = copy.deepcopy(self.actor).requires_grad_(False)
        self.critic_target = copy.deepcopy(self.critic).requires_grad_(False)
        bc_weight, bc_filter = self.behaviour_cloning()
        nets = (self.actor, self.critic, self.actor_target, self.critic_target)
        # The learning step (agents/fused.py): flat parameters, hand-written backward, fused Adam;
        # the Affine layers of bn_affine are not written out there, so that switch runs by autograd.
        self.learner: ActorCriticLearner | AutogradLearner = (
            AutogradLearner(*nets, c.lr_actor, c.lr_critic, c.gamma, c.tau, c.heads, self.compute.precision,
                            bc_weight, bc_filter) if c.bn_affine else
            ActorCriticLearner(*nets, c.lr_actor, c.lr_critic, c.gamma, c.tau, c.heads,
                               Precision(self.compute.precision), bc_weight, bc_filter))
        self.actor_opt, self.critic_opt = self.learner.actor_opt, self.learner.critic_opt
        self.buffer = ReplayBuffer(c.buffer_size, self.obs_dim, self.act_dim)
        self.noise = OrnsteinUhlenbeck(self.act_dim, rng, c.ou_sigma, c.ou_theta, c.ou_dt)
        self.head = 0
        self.updates = 0

    # -- acting ---------------------------------------------------------------
    def reset_episode(self) -> None:
        if self.config.ou_reset:
            self.noise.reset()
        self.head = int(self.rng.integers(self.config.heads))

    def _policy_heads(self, obs: np.ndarray) -> np.ndarray:
        """All K heads' actions at ``obs``, shape (K, act_dim)."""
        with torch.inference_mode():
            return self.to_numpy(self.learner.policy(self.obs_tensor(obs))[0])

    def propose(self, obs: np.ndarray) -> Proposal:
        heads = self._policy_heads(obs)
        action = self.clip(heads[self.head] + self.noise())
        return Proposal(action=action, obs=obs, info={"heads": heads})

    def act_greedy(self, obs: np.ndarray) -> np.ndarray:
        """The active head, noise free (for K > 1 the mean of the heads)."""
        heads = self._policy_heads(obs)
        return self.clip(heads.mean(axis=0))

    # -- learning -------------------------------------------------------------
    def observe(self, transition: Transition) -> None:
        t = transition
        self.buffer.add(t.obs, t.action, t.reward, t.next_obs, self.stored_terminal(t), self.head)

    def stored_terminal(self, t: Transition) -> bool:
        """The terminal flag the critic target sees (y = r where True)."""
        return t.terminated or (self.config.timeout_terminal and t.truncated)

    def ready_to_update(self) -> bool:
        c = self.config
        return len(self.buffer) >= max(c.batch_size, c.learning_starts)

    def update(self) -> dict[str, float]:
        if not self.ready_to_update():
            return {}
        batch = self.buffer.sample(self.config.batch_size, self.rng, self.compute.device)
        out = self.learner.step(batch, self.demonstrations())
        self.updates += 1
        return out

    def behaviour_cloning(self) -> tuple[float, bool]:
        """(lambda, Q-filtered) of the actor's regression on demonstrations; DDPG has none."""
        return 0.0, False

    def demonstrations(self) -> dict[str, torch.Tensor] | None:
        """The minibatch the actor also regresses on in this update (drawn after the replay batch), or None."""
        return None

    # -- health of the actor (docs/guide/results.md, "PPMP's actor saturates") ---
    def diagnostics(self) -> dict[str, float]:
        """The actor's saturation on a fixed probe of replay states, once per episode (no RNG drawn)."""
        if len(self.buffer) == 0:
            return {"actor/share": 1.0}
        obs = self.buffer.obs[probe_indices(len(self.buffer))]
        with torch.inference_mode():
            pre = self.to_numpy(self.actor.pre_tanh(torch.as_tensor(obs, device=self.device)))
        share, largest = saturation(pre)
        # every executed action is the actor's here; PPMP's Q-filter and predictor lower the share
        return {"actor/saturated": share, "actor/pre_tanh_max": largest, "actor/share": 1.0}

    def td_target(self, batch: dict[str, torch.Tensor]) -> torch.Tensor:
        """The critic's regression target for ``batch`` (agents/losses.py ``td_target``)."""
        return self.learner.td_target(batch)

    def __setstate__(self, state: dict[str, Any]) -> None:
        # deepcopy and unpickling clone each nn.Parameter apart from the flat tensors it aliased
        self.__dict__.update(state)
        self.learner.rebind(self.actor, self.critic, self.actor_target, self.critic_target)

    # -- checkpoints ----------------------------------------------------------
    def _modules(self) -> dict[str, Any]:
        """Named networks and optimisers; subclasses add theirs (e.g. the predictor)."""
        return {"actor": self.actor, "critic": self.critic, "actor_target": self.actor_target,
                "critic_target": self.critic_target, "actor_opt": self.actor_opt,
                "critic_opt": self.critic_opt}

    def state_dict(self, include_optimizers: bool = True) -> dict[str, Any]:
        state: dict[str, Any] = {
            name: m.state_dict() for name, m in self._modules().items()
            if include_optimizers or not name.endswith("_opt")
        }
        state["updates"] = self.updates
        return state

    def load_state_dict(self, state: dict[str, Any]) -> None:
        for name, m in self._modules().items():
            if name in state:
                m.load_state_dict(state[name])
        self.updates = int(state.get("updates", 0))
