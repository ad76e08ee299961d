"""Where one training step's microseconds go: acting, the teacher, the env, storing, and the update's parts.

    python -m studies.bench.profile_step [--agent ppmp] [--env Pendulum-v1] [--warmup 1000] [--steps 1500] [--json F]

Runs the loop's step (harness/loop.py ``act`` then ``update``: propose -> teacher -> correct -> env step ->
observe -> update) by hand with one torch thread and times each phase with ``perf_counter_ns``; the update is
split into its replay sample, critic step, actor step, predictor step and the rest (targets' soft update,
bookkeeping) by timing the learner's own methods. PPMP's stages are shortened as in ``ppmp bench``
(harness/tools/bench.py ``BENCH_OVERRIDES``) so the timed steps run the Q-filter. Prints a table of microseconds
per step (docs/guide/throughput.md's table, "One PPMP step end to end"). Only public methods and the learner's
step functions are read, so the same script times an older checkout (``PYTHONPATH=worktree``).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections import defaultdict
from collections.abc import Callable
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch

from agents import make_agent
from agents.base import Transition
from harness.teachers import FeedbackContext, TeacherConfig, make_teacher
from harness.tools.bench import BENCH_OVERRIDES

ACTING = ("propose", "teacher", "correct", "env step", "observe")
UPDATE = ("sample", "critic step", "actor step", "predictor step")


def _timed(fn: Callable[..., Any], totals: dict[str, int], name: str) -> Callable[..., Any]:
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        t0 = time.perf_counter_ns()
        try:
            return fn(*args, **kwargs)
        finally:
            totals[name] += time.perf_counter_ns() - t0
    return wrapper


def profile_steps(agent_name: str, env_id: str, warmup: int, steps: int, seed: int = 0) -> dict[str, float]:
    """Microseconds per step of each phase over ``steps`` steps after ``warmup`` untimed ones."""
    torch.set_num_threads(1)
    env = gym.make(env_id)
    agent = make_agent(agent_name, env.observation_space, env.action_space, seed=seed,
                       **BENCH_OVERRIDES.get(agent_name, {}))
    rng = np.random.default_rng(seed)
    teacher = make_teacher(TeacherConfig().resolve(env_id), env.action_space, np.random.default_rng(seed + 1))
    totals: dict[str, int] = defaultdict(int)
    learner = getattr(agent, "learner", None)
    if learner is not None:  # the update's parts, timed where the learner calls them
        learner._critic_step = _timed(learner._critic_step, totals, "critic step")
        learner._actor_step = _timed(learner._actor_step, totals, "actor step")
        buffer = agent.buffer  # type: ignore[attr-defined]  # every agent with a learner has one
        buffer.sample = _timed(buffer.sample, totals, "sample")
    if hasattr(agent, "_predictor_step"):
        agent._predictor_step = _timed(agent._predictor_step, totals, "predictor step")
    obs, _ = env.reset(seed=int(rng.integers(2**31)))
    agent.reset_episode()
    episode, k = 1, 0
    for i in range(warmup + steps):
        if i == warmup:
            totals.clear()
        t = [time.perf_counter_ns()]
        proposal = agent.propose(obs)
        t.append(time.perf_counter_ns())
        h = teacher.feedback(obs, proposal.action, FeedbackContext(episode, k, 0.0, ()))
        t.append(time.perf_counter_ns())
        action = agent.correct(proposal, h)
        t.append(time.perf_counter_ns())
        next_obs, reward, term, trunc, _ = env.step(action)
        t.append(time.perf_counter_ns())
        agent.observe(Transition(obs, action, float(reward), next_obs, bool(term), bool(trunc), h, proposal))
        t.append(time.perf_counter_ns())
        agent.update()
        t.append(time.perf_counter_ns())
        for name, a, b in zip((*ACTING, "update"), t, t[1:], strict=False):
            totals[name] += b - a
        obs, k = next_obs, k + 1
        if term or trunc:
            agent.diagnostics()
            obs, _ = env.reset(seed=int(rng.integers(2**31)))
            agent.reset_episode()
            episode, k = episode + 1, 0
    us = {name: totals[name] / steps / 1e3 for name in (*ACTING, "update", *UPDATE)}
    us["update: rest (soft update, bookkeeping)"] = us["update"] - sum(us[n] for n in UPDATE)
    us["step"] = sum(us[n] for n in (*ACTING, "update"))
    return us


def table(us: dict[str, float]) -> str:
    rows = [f"| {name} | {us[name]:.0f} | {us[name] / us['step']:.0%} |"
            for name in (*ACTING, "update", *UPDATE, "update: rest (soft update, bookkeeping)", "step")]
    return "\n".join(["| phase | us / step | share |", "|---|---|---|", *rows])


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--agent", default="ppmp")
    p.add_argument("--env", default="Pendulum-v1")
    p.add_argument("--warmup", type=int, default=1000)
    p.add_argument("--steps", type=int, default=1500)
    p.add_argument("--json", type=Path, default=None, help="also write the figures as JSON here")
    args = p.parse_args(argv)
    us = profile_steps(args.agent, args.env, args.warmup, args.steps)
    sys.stdout.write(table(us) + "\n")
    if args.json is not None:
        args.json.write_text(json.dumps(us, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
