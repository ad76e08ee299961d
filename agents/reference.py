"""The reference learning step: DDPG's and PPMP's ``update()`` as written before the hand-written one.

Autograd over ``agents.losses`` and one ``torch.optim.Adam`` per network, step for step what
``ActorCriticAgent.update`` and ``PPMP.update`` did until agents/fused.py replaced them. It is the
oracle of the equivalence test (tests/test_fused.py) and the baseline of studies/profile_update.py;
nothing in training calls it. It keeps its own optimiser state, so it must drive a copy of an agent
that has not been updated yet (or whose optimisers have never stepped).
"""

from __future__ import annotations

import contextlib

import torch

from agents import losses
from agents.actor_critic import ActorCriticAgent
from agents.ppmp import PPMP


class ReferenceUpdate:
    """``update()`` of an actor-critic agent (DDPG, PMP, PPMP) the plain autograd way."""

    def __init__(self, agent: ActorCriticAgent, precision: str = "fp32") -> None:
        self.agent = agent
        c = agent.config
        self.autocast = precision == "bf16"
        self._critic_params = list(agent.critic.parameters())
        self._pairs = [(list(agent.critic_target.parameters()), self._critic_params),
                       (list(agent.actor_target.parameters()), list(agent.actor.parameters()))]
        self.actor_opt = torch.optim.Adam(agent.actor.parameters(), lr=c.lr_actor, fused=True)
        self.critic_opt = torch.optim.Adam(agent.critic.parameters(), lr=c.lr_critic, fused=True)
        #: The agent again when it has a predictor (PPMP, PMP), which gets its own optimiser.
        self.ppmp = agent if isinstance(agent, PPMP) else None
        self.predictor_opt = None if self.ppmp is None else \
            torch.optim.Adam(self.ppmp.predictor.parameters(), lr=self.ppmp.config.lr_predictor, fused=True)

    def _cast(self):
        return torch.autocast("cpu", dtype=torch.bfloat16) if self.autocast else contextlib.nullcontext()

    def update(self) -> dict[str, float]:
        a, c = self.agent, self.agent.config
        if not a.ready_to_update():
            return {}
        batch = a.buffer.sample(c.batch_size, a.rng)
        critic_loss = self._critic_step(batch)
        actor_loss = self._actor_step(batch["obs"])
        with torch.no_grad():
            for target, source in self._pairs:
                torch._foreach_lerp_(target, source, c.tau)
        a.updates += 1
        out = {"loss/critic": critic_loss, "loss/actor": actor_loss}
        if self.ppmp is not None and self.predictor_opt is not None and self.ppmp.predictor_ready():
            out["loss/predictor"] = self._predictor_step(self.ppmp, self.predictor_opt)
        return out

    def _critic_step(self, batch: dict[str, torch.Tensor]) -> float:
        a = self.agent
        with self._cast():
            y = losses.td_target(a.actor_target, a.critic_target, batch, a.config.gamma)
            loss = losses.critic_loss(a.critic, batch, y)
        self.critic_opt.zero_grad(set_to_none=True)
        loss.backward()
        self.critic_opt.step()
        return float(loss.detach())

    def _actor_step(self, obs: torch.Tensor) -> float:
        a = self.agent
        for p in self._critic_params:  # the actor step must not accumulate critic gradients
            p.requires_grad_(False)
        try:
            with self._cast():
                loss = losses.actor_loss(a.actor, a.critic.state_features, a.critic.q_many, obs)
            self.actor_opt.zero_grad(set_to_none=True)
            loss.backward()
            self.actor_opt.step()
        finally:
            for p in self._critic_params:
                p.requires_grad_(True)
        return float(loss.detach()) / a.config.heads

    def _predictor_step(self, a: PPMP, opt: torch.optim.Optimizer) -> float:
        batch = a.corrections.sample(a.config.batch_size, a.rng)
        with self._cast():
            loss = losses.predictor_loss(a.predictor, batch)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        return float(loss.detach())
