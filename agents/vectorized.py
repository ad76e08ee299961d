"""Many seeds of one actor-critic agent in one process, their updates batched.

The S agents stay ordinary agents (their own buffers, noise, heads, RNG
streams and acting code); only their networks move: each network's
parameters are stacked along a leading seed axis, each agent's module reads
its own slice (a view, so acting always sees the current weights), and one
``update`` runs the S learning steps together through ``torch.func.vmap``
over the very loss functions of ``agents.losses``. Adam is elementwise, so
a stacked Adam with per-seed step counts is S independent Adams (torch's fused
kernel on each seed's slices); a seed that is not ready (or already
finished) is left out and its parameters, moments and step count stay untouched.
"""

from __future__ import annotations

import contextlib
from collections.abc import Sequence
from typing import Any, ClassVar, TypeGuard

import torch
from torch import nn
from torch.func import functional_call, vmap
from torch.optim.adam import adam as functional_adam

from agents import losses
from agents.actor_critic import ActorCriticAgent
from agents.ppmp import PPMP


class _Method(nn.Module):
    """Calls ``inner.<method>`` as forward, so functional_call can reach q_many and state_features."""

    def __init__(self, inner: nn.Module, method: str) -> None:
        super().__init__()
        self.inner, self.method = inner, method

    def forward(self, *args: torch.Tensor) -> torch.Tensor:
        return getattr(self.inner, self.method)(*args)


class StackedNet:
    """S copies of one network as stacked tensors; each copy's module is rebound to its slice."""

    def __init__(self, modules: Sequence[nn.Module], trainable: bool) -> None:
        self.base = modules[0]
        self.names = [n for n, _ in self.base.named_parameters()]
        with torch.no_grad():
            self.params = {n: torch.stack([m.get_parameter(n).detach() for m in modules]).clone()
                           for n in self.names}
        for p in self.params.values():
            p.requires_grad_(trainable)
        self.buffers = {n: b for n, b in self.base.named_buffers()}  # bounds: the same for every seed
        for s, m in enumerate(modules):
            for n in self.names:
                owner_name, _, leaf = n.rpartition(".")
                owner = m.get_submodule(owner_name) if owner_name else m
                owner._parameters[leaf] = self.params[n].detach()[s]  # shares storage with the stack
        self._methods: dict[str, _Method] = {}

    def fn(self, method: str = "forward"):
        """f(params_of_one_seed, *args) -> the network's ``method`` with those parameters."""
        if method == "forward":
            module, prefix = self.base, ""
        else:
            module = self._methods.setdefault(method, _Method(self.base, method))
            prefix = "inner."

        def call(params: dict[str, torch.Tensor], *args: torch.Tensor) -> torch.Tensor:
            tensors = {prefix + k: v for k, v in params.items()}
            tensors.update({prefix + k: v for k, v in self.buffers.items()})
            return functional_call(module, tensors, args)

        return call

    def select(self, idx: torch.Tensor | None) -> dict[str, torch.Tensor]:
        """The stacked parameters of the seeds in ``idx`` (all when None, without a copy)."""
        return self.params if idx is None else {n: p[idx] for n, p in self.params.items()}


class StackedAdam:
    """Adam over stacked parameters: each seed's slices stepped by torch's own fused Adam.

    Every (seed, parameter) slice keeps its own moments and step count, so a
    seed masked out of a step is left exactly as it was, and a seed that is
    stepped gets the very update a per-seed ``torch.optim.Adam`` would give.
    """

    def __init__(self, params: Sequence[torch.Tensor], lr: float, seeds: int,
                 betas: tuple[float, float] = (0.9, 0.999), eps: float = 1e-8) -> None:
        self.params = list(params)
        self.lr, self.betas, self.eps = lr, betas, eps
        self.m = [torch.zeros_like(p) for p in self.params]
        self.v = [torch.zeros_like(p) for p in self.params]
        self.steps = [[torch.zeros((), device=p.device) for p in self.params] for _ in range(seeds)]

    @torch.no_grad()
    def step(self, seeds: Sequence[int]) -> None:
        """One Adam step for the listed seeds; then the gradients are cleared."""
        def sl(ts: Sequence[Any]) -> list[torch.Tensor]:  # the seeds' slices: views, no copies
            return [t.detach()[s] for s in seeds for t in ts]

        grads = [p.grad for p in self.params]
        functional_adam(
            sl(self.params), sl(grads), sl(self.m), sl(self.v), [], [self.steps[s][i] for s in seeds
                                                                  for i in range(len(self.params))],
            fused=True, amsgrad=False, beta1=self.betas[0], beta2=self.betas[1], lr=self.lr,
            weight_decay=0.0, eps=self.eps, maximize=False)
        for p in self.params:
            p.grad = None


def _soft_update(target: StackedNet, source: StackedNet, tau: float, seeds: Sequence[int]) -> None:
    """theta' <- tau theta + (1 - tau) theta' for the listed seeds' slices."""
    with torch.no_grad():
        if len(seeds) == target.params[target.names[0]].shape[0]:
            torch._foreach_lerp_(list(target.params.values()), [source.params[n] for n in target.names], tau)
            return
        torch._foreach_lerp_([target.params[n][s] for s in seeds for n in target.names],
                             [source.params[n].detach()[s] for s in seeds for n in target.names], tau)


class BatchedActorCritic:
    """One batched ``update`` for S agents of the same actor-critic kind (DDPG, PMP, PPMP)."""

    compile_objectives: ClassVar[bool] = False
    """torch.compile the vmapped objectives of every batch built while set (studies/bench/gpu.py --compile)."""

    def __init__(self, agents: Sequence[ActorCriticAgent]) -> None:
        if len({type(a) for a in agents}) != 1 or len({(a.config, a.compute) for a in agents}) != 1:
            raise ValueError("a seed batch needs agents of one kind with one config")
        self.agents = list(agents)
        c = self.agents[0].config
        self.config = c
        compute = self.agents[0].compute
        self.device = compute.device
        # bf16: autocast's matmuls over the fp32 stacks (the maths of agents/fused.py's Precision)
        self._cast = (lambda: torch.autocast(torch.device(compute.device).type, dtype=torch.bfloat16)) \
            if compute.precision == "bf16" else contextlib.nullcontext
        s = len(agents)
        self.actor = StackedNet([a.actor for a in agents], True)
        self.critic = StackedNet([a.critic for a in agents], True)
        self.actor_target = StackedNet([a.actor_target for a in agents], False)
        self.critic_target = StackedNet([a.critic_target for a in agents], False)
        self.actor_opt = StackedAdam(list(self.actor.params.values()), c.lr_actor, s)
        self.critic_opt = StackedAdam(list(self.critic.params.values()), c.lr_critic, s)
        # One kind, one config: every agent has a predictor to learn (PPMP) or none does (PMP, DDPG).
        self._ppmps = [a for a in self.agents if isinstance(a, PPMP) and a.config.use_predictor]
        self.predictor: StackedNet | None = None
        if self._ppmps:
            self.predictor = StackedNet([a.predictor for a in self._ppmps], True)
            lr = self._ppmps[0].config.lr_predictor
            self.predictor_opt = StackedAdam(list(self.predictor.params.values()), lr, s)

        gamma = c.gamma
        actor_f, critic_f = self.actor.fn(), self.critic.fn()
        at_f, ct_f = self.actor_target.fn(), self.critic_target.fn()
        feat_f, many_f = self.critic.fn("state_features"), self.critic.fn("q_many")

        def critic_obj(pc, pat, pct, batch):
            y = losses.td_target(lambda o: at_f(pat, o), lambda o, a: ct_f(pct, o, a), batch, gamma)
            return losses.critic_loss(lambda o, a: critic_f(pc, o, a), batch, y)

        def actor_obj(pa, pc, obs):
            return losses.actor_loss(lambda o: actor_f(pa, o), lambda o: feat_f(pc, o),
                                     lambda f, a: many_f(pc, f, a), obs)

        self._critic_obj = vmap(critic_obj)
        self._actor_obj = vmap(actor_obj)
        if self.predictor is not None:
            pred_f = self.predictor.fn()
            self._predictor_obj = vmap(lambda pp, batch: losses.predictor_loss(lambda o: pred_f(pp, o), batch))
        if self.compile_objectives:
            self._critic_obj = torch.compile(self._critic_obj, dynamic=False)
            self._actor_obj = torch.compile(self._actor_obj, dynamic=False)
            if self.predictor is not None:
                self._predictor_obj = torch.compile(self._predictor_obj, dynamic=False)

    def update(self, active: Sequence[bool]) -> list[dict[str, float]]:
        """One learning step for every active agent that is ready, as each would do alone."""
        out: list[dict[str, float]] = [{} for _ in self.agents]
        c = self.config
        ready = [bool(on) and a.ready_to_update() for on, a in zip(active, self.agents, strict=True)]
        if any(ready):
            idx, sel = self._subset(ready)
            batches = [self.agents[s].buffer.sample(c.batch_size, self.agents[s].rng, self.device) for s in sel]
            batch = {k: torch.stack([b[k] for b in batches]) for k in batches[0]}
            with self._cast():
                closs = self._critic_obj(self.critic.select(idx), self.actor_target.select(idx),
                                         self.critic_target.select(idx), batch)
            closs.sum().backward()
            self.critic_opt.step(sel)
            with torch.no_grad():
                frozen_critic = {n: p.detach() for n, p in self.critic.select(idx).items()}
            with self._cast():
                aloss = self._actor_obj(self.actor.select(idx), frozen_critic, batch["obs"])
            aloss.sum().backward()
            self.actor_opt.step(sel)
            _soft_update(self.critic_target, self.critic, c.tau, sel)
            _soft_update(self.actor_target, self.actor, c.tau, sel)
            for s, cl, al in zip(sel, closs.detach().tolist(), aloss.detach().tolist(), strict=True):
                self.agents[s].updates += 1
                out[s]["loss/critic"] = cl
                out[s]["loss/actor"] = al / c.heads
        if self.predictor is not None:
            pready = [bool(on) and a.predictor_ready() for on, a in zip(active, self._ppmps, strict=True)]
            if any(pready):
                idx, sel = self._subset(pready)
                batches = [self._ppmps[s].corrections.sample(c.batch_size, self._ppmps[s].rng, self.device)
                           for s in sel]
                batch = {k: torch.stack([b[k] for b in batches]) for k in batches[0]}
                with self._cast():
                    ploss = self._predictor_obj(self.predictor.select(idx), batch)
                ploss.sum().backward()
                self.predictor_opt.step(sel)
                for s, pl in zip(sel, ploss.detach().tolist(), strict=True):
                    out[s]["loss/predictor"] = pl
        return out

    def _subset(self, flags: list[bool]) -> tuple[torch.Tensor | None, list[int]]:
        """Index tensor of the flagged seeds (None: all of them, no copy) and their list."""
        sel = [s for s, f in enumerate(flags) if f]
        return (None if len(sel) == len(flags) else torch.tensor(sel, device=self.device)), sel


#: The updates ``BatchedActorCritic`` reproduces: DDPG's (ActorCriticAgent's) and PPMP's, with PMP's.
_BATCHED_UPDATES = (ActorCriticAgent.update, PPMP.update)


def batchable(agent: object) -> TypeGuard[ActorCriticAgent]:
    """Whether ``BatchedActorCritic`` can batch this agent's updates: an actor-critic agent that learns as
    DDPG or PPMP do. Seeds of any other cell in lockstep update one by one, the same maths: ``actor_bc``'s,
    and a subclass's with an ``update`` of its own (TD3's twin critics, say), which the batch would otherwise
    replace by DDPG's without a word (``ppmp check-agent``'s lockstep check holds every agent to this)."""
    return (isinstance(agent, ActorCriticAgent) and agent.behaviour_cloning()[0] == 0
            and type(agent).update in _BATCHED_UPDATES)


__all__ = ["BatchedActorCritic", "StackedAdam", "StackedNet", "batchable"]
