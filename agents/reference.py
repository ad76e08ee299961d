"""The reference learning step: DDPG's and PPMP's ``update()`` as written before the hand-written one.

Autograd over ``agents.losses`` and one ``torch.optim.Adam`` per network (agents/autograd.py),
step for step what ``ActorCriticAgent.update`` and ``PPMP.update`` do with agents/fused.py. It is
the oracle of the equivalence test (tests/test_fused.py) and the baseline of
studies/bench/profile_update.py. It keeps its own optimiser state, so it must drive a copy of an agent
that has not been updated yet (or whose optimisers have never stepped).
"""

from __future__ import annotations

from agents.actor_critic import ActorCriticAgent
from agents.autograd import AutogradLearner, AutogradRegression
from agents.ppmp import PPMP


class ReferenceUpdate:
    """``update()`` of an actor-critic agent (DDPG, PMP, PPMP) the plain autograd way."""

    def __init__(self, agent: ActorCriticAgent, precision: str = "fp32") -> None:
        self.agent = agent
        c = agent.config
        bc_weight, bc_filter = agent.behaviour_cloning()
        self.learner = AutogradLearner(agent.actor, agent.critic, agent.actor_target, agent.critic_target,
                                       c.lr_actor, c.lr_critic, c.gamma, c.tau, c.heads, precision,
                                       bc_weight, bc_filter)
        self.actor_opt, self.critic_opt = self.learner.actor_opt, self.learner.critic_opt
        #: The agent again when it has a predictor (PPMP, PMP), which gets its own optimiser.
        self.ppmp = agent if isinstance(agent, PPMP) else None
        self.predictor = None if self.ppmp is None else \
            AutogradRegression(self.ppmp.predictor, self.ppmp.config.lr_predictor, precision)

    def update(self) -> dict[str, float]:
        a, c = self.agent, self.agent.config
        if not a.ready_to_update():
            return {}
        batch = a.buffer.sample(c.batch_size, a.rng)
        out = self.learner.step(batch, a.demonstrations())
        a.updates += 1
        if self.ppmp is not None and self.predictor is not None and self.ppmp.predictor_ready():
            out["loss/predictor"] = self.predictor.step(self.ppmp.corrections.sample(c.batch_size, a.rng))
        return out
