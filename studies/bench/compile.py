"""Does torch.compile (inductor, CPU) speed up the hand-written update? The fused actor-critic step eager against
compiled, one torch thread, interleaved rounds, on a PPMP learner whose buffer holds random transitions.

    python -m studies.bench.compile [--env Pendulum-v1] [--steps 300] [--rounds 3]

Prints one JSON line: the compile time and microseconds per step of each, or the error that stopped the
compile (docs/guide/throughput.md, "Where a step's time goes").
"""

from __future__ import annotations

import argparse
import json
import time
from collections.abc import Callable, Sequence
from typing import Any

import gymnasium as gym
import numpy as np
import torch

from agents import make_agent
from agents.base import Transition


def _per_step(fn: Callable[[Any], Any], batches: list[dict[str, torch.Tensor]], steps: int) -> float:
    t = time.perf_counter()
    for i in range(steps):
        fn(batches[i % len(batches)])
    return (time.perf_counter() - t) / steps * 1e6


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--env", default="Pendulum-v1")
    ap.add_argument("--steps", type=int, default=300)
    ap.add_argument("--rounds", type=int, default=3)
    args = ap.parse_args(argv)
    torch.set_num_threads(1)
    env = gym.make(args.env)
    agent = make_agent("ppmp", env.observation_space, env.action_space, seed=0)
    obs, _ = env.reset(seed=0)
    env.action_space.seed(0)
    for _ in range(2000):  # random transitions through observe, as the buffer holds them
        proposal = agent.propose(obs)
        action = env.action_space.sample()
        nxt, r, term, trunc, _ = env.step(action)
        agent.observe(Transition(obs, action, float(r), nxt, bool(term), bool(trunc), None, proposal))
        obs = nxt if not (term or trunc) else env.reset()[0]
    learner = agent.learner  # type: ignore[attr-defined]  # every actor-critic agent has one
    rng = np.random.default_rng(0)
    batches = [agent.buffer.sample(agent.config.batch_size, rng, "cpu") for _ in range(50)]  # type: ignore[attr-defined]
    out: dict[str, Any] = {"env": args.env, "torch": torch.__version__}
    t0 = time.perf_counter()
    compiled = torch.compile(learner.step)
    try:
        compiled(batches[0])
        compiled(batches[1])
    except Exception as exc:  # what stopped inductor, in one line
        out["compile_error"] = f"{type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''}"[:300]
        print(json.dumps(out))
        return 1
    out["compile_s"] = time.perf_counter() - t0
    rounds: dict[str, list[float]] = {"eager": [], "compiled": []}
    for _ in range(args.rounds):
        rounds["eager"].append(_per_step(learner.step, batches, args.steps))
        rounds["compiled"].append(_per_step(compiled, batches, args.steps))
    out["us_per_step"] = rounds
    out["eager_over_compiled"] = float(np.median(rounds["eager"]) / np.median(rounds["compiled"]))
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
