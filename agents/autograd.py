"""The learning step by autograd over agents.losses, with one ``torch.optim.Adam`` per network.

The same interface as agents/fused.py's learners (``step``, ``td_target``, ``rebind``, the
optimisers), for networks the hand-written step does not write out: ``bn_affine``'s ``Affine``
layers (agents/networks.py). agents/reference.py drives the same code as the oracle of the
hand-written step (tests/test_fused.py).
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator

import torch
from torch import nn

from agents import losses


def _autocast(precision: str) -> contextlib.AbstractContextManager:
    """bf16: autocast's products over fp32 weights (the maths of fused.Precision); fp32: nothing."""
    return torch.autocast("cpu", dtype=torch.bfloat16) if precision == "bf16" else contextlib.nullcontext()


@contextlib.contextmanager
def frozen(module: nn.Module) -> Iterator[None]:
    """The module's parameters take no gradient inside (the actor step must not touch the critic's)."""
    params = list(module.parameters())
    for p in params:
        p.requires_grad_(False)
    try:
        yield
    finally:
        for p in params:
            p.requires_grad_(True)


class AutogradLearner:
    """The critic step, the K-head actor step (plus ``actor_bc``) and the soft update, by autograd."""

    def __init__(self, actor: nn.Module, critic: nn.Module, actor_target: nn.Module, critic_target: nn.Module,
                 lr_actor: float, lr_critic: float, gamma: float, tau: float, heads: int,
                 precision: str = "fp32", bc_weight: float = 0.0, bc_filter: bool = False) -> None:
        self.gamma, self.tau, self.heads = gamma, tau, heads
        self.precision = precision
        self.bc_weight, self.bc_filter = bc_weight, bc_filter
        self.actor_opt = torch.optim.Adam(actor.parameters(), lr=lr_actor, fused=True)
        self.critic_opt = torch.optim.Adam(critic.parameters(), lr=lr_critic, fused=True)
        self.rebind(actor, critic, actor_target, critic_target)

    def rebind(self, actor: nn.Module, critic: nn.Module, actor_target: nn.Module, critic_target: nn.Module) -> None:
        """Point at the agent's modules (a deepcopy or unpickling maps the optimisers' parameters along)."""
        self.actor, self.critic = actor, critic
        self.actor_target, self.critic_target = actor_target, critic_target
        self._pairs = [(list(critic_target.parameters()), list(critic.parameters())),
                       (list(actor_target.parameters()), list(actor.parameters()))]

    def policy(self, obs: torch.Tensor, target: bool = False) -> torch.Tensor:
        """Every head's action at ``obs``, (B, K, act): the (target) actor module itself."""
        return (self.actor_target if target else self.actor)(obs)

    def q_values(self, obs: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        """Q(s, a) of one state and M candidate actions -> (M,), sharing the critic's state layer."""
        features = self.critic.state_features(obs).expand(len(actions), -1)
        return self.critic.q_from_features(features, actions).view(-1)

    def td_target(self, batch: dict[str, torch.Tensor]) -> torch.Tensor:
        with _autocast(self.precision):
            return losses.td_target(self.actor_target, self.critic_target, batch, self.gamma)

    def step(self, batch: dict[str, torch.Tensor], demo: dict[str, torch.Tensor] | None = None) -> dict[str, float]:
        with _autocast(self.precision):
            critic_loss = losses.critic_loss(self.critic, batch, self.td_target(batch))
        self.critic_opt.zero_grad(set_to_none=True)
        critic_loss.backward()
        self.critic_opt.step()
        out = {"loss/critic": float(critic_loss.detach())}
        with frozen(self.critic), _autocast(self.precision):
            c = self.critic
            actor_loss = losses.actor_loss(self.actor, c.state_features, c.q_many, batch["obs"])
            total = actor_loss
            if demo is not None:
                bc = losses.actor_bc_loss(self.actor, c.state_features, c.q_many, demo,
                                          self.actor.bound.half_range, self.bc_weight, self.bc_filter)
                total = actor_loss + bc
                out["loss/actor_bc"] = float(bc.detach())
            self.actor_opt.zero_grad(set_to_none=True)
            total.backward()
        self.actor_opt.step()
        out["loss/actor"] = float(actor_loss.detach()) / self.heads
        with torch.no_grad():
            for target, source in self._pairs:
                torch._foreach_lerp_(target, source, self.tau)
        return out


class AutogradRegression:
    """The predictor step (losses.predictor_loss) by autograd."""

    def __init__(self, predictor: nn.Module, lr: float, precision: str = "fp32") -> None:
        self.predictor, self.precision = predictor, precision
        self.opt = torch.optim.Adam(predictor.parameters(), lr=lr, fused=True)

    def rebind(self) -> None:
        """Nothing to do: the optimiser holds the module's own parameters."""

    def predict(self, obs: torch.Tensor) -> torch.Tensor:
        """P(s) at ``obs``, (B, act): the predictor module itself."""
        return self.predictor(obs)

    def step(self, batch: dict[str, torch.Tensor]) -> float:
        with _autocast(self.precision):
            loss = losses.predictor_loss(self.predictor, batch)
        self.opt.zero_grad(set_to_none=True)
        loss.backward()
        self.opt.step()
        return float(loss.detach())
