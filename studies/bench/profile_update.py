"""The op profile of one agent's ``update()`` (one torch thread, buffers filled), as in docs/guide/throughput.md.

    python -m studies.bench.profile_update --agent ppmp [--reference] [--updates 200] [--rows 25]

``--reference`` profiles the autograd update of agents/reference.py instead of the hand-written one.
Prints torch.profiler's table by self CPU time, grouped by op and input shape.
"""

from __future__ import annotations

import argparse
import copy
import sys

import gymnasium as gym
import numpy as np
import torch
from torch.profiler import ProfilerActivity, profile

from agents import make_agent
from agents.base import Transition
from agents.reference import ReferenceUpdate


def filled(name: str, env_id: str = "Pendulum-v1", steps: int = 3000):
    """An agent after ``steps`` env steps with feedback on every third (its buffers and B_c filled)."""
    env = gym.make(env_id)
    agent = make_agent(name, env.observation_space, env.action_space, seed=0)
    rng = np.random.default_rng(0)
    obs, _ = env.reset(seed=0)
    for i in range(steps):
        p = agent.propose(obs)
        h = np.sign(rng.normal(size=agent.act_dim)) if i % 3 == 0 else None
        a = agent.correct(p, h)
        obs2, r, term, trunc, _ = env.step(a)
        agent.observe(Transition(obs, a, float(r), obs2, term, trunc, h, p))
        obs = obs2 if not (term or trunc) else env.reset()[0]
    return agent


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--agent", default="ppmp")
    p.add_argument("--env", default="Pendulum-v1")
    p.add_argument("--reference", action="store_true")
    p.add_argument("--updates", type=int, default=200)
    p.add_argument("--rows", type=int, default=25)
    args = p.parse_args(argv)
    torch.set_num_threads(1)
    agent = filled(args.agent, args.env)
    update = ReferenceUpdate(copy.deepcopy(agent)).update if args.reference else agent.update
    for _ in range(20):
        update()
    with profile(activities=[ProfilerActivity.CPU], record_shapes=True) as prof:
        for _ in range(args.updates):
            update()
    print(prof.key_averages(group_by_input_shape=True).table(sort_by="self_cpu_time_total", row_limit=args.rows))
    return 0


if __name__ == "__main__":
    sys.exit(main())
