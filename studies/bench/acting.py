"""What one acting forward costs, and whether TorchScript or torch.compile make it cheaper: PPMP's actor at one
state (all K heads), one torch thread, warm caches, interleaved rounds (medians of
the thread's CPU time per call).

    python -m studies.bench.acting [--env Pendulum-v1] [--calls 5000] [--rounds 3] [--json F]

Rows: the learner's ``policy`` as the loop calls it (eager, under inference mode); the same ops as a TorchScript
function; ``torch.compile(policy)`` (inductor, CPU; its compile time is reported); the layer-2 product (1 x 400
by 400 x 300) alone; one tiny op (``add`` of two 1-element tensors: the dispatch cost every op pays); and
entering ``torch.inference_mode``. Each alternative is checked against eager for the same bits on 200 random
states (docs/guide/throughput.md, "Why the loop stays below 0.9 of the update limit").
"""

from __future__ import annotations

import argparse
import json
import time
import warnings
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch

from agents import make_agent
from agents.fused import _linear_modules


@torch.jit.script
def _scripted(x: torch.Tensor, w1: torch.Tensor, b1: torch.Tensor, w2: torch.Tensor, b2: torch.Tensor,
              w3: torch.Tensor, b3: torch.Tensor, center: torch.Tensor, half: torch.Tensor, k: int,
              a: int) -> torch.Tensor:
    """ActorCriticLearner.policy's ops for a two-hidden-layer actor, op for op."""
    x = torch.addmm(b1, x, w1.t()).relu_()
    x = torch.addmm(b2, x, w2.t()).relu_()
    x = torch.addmm(b3, x, w3.t())
    return center + half * torch.tanh(x.view(x.shape[0], k, a))


def _inference_mode_only() -> None:
    with torch.inference_mode():
        pass


def _per_call(fn: Callable[[], Any], calls: int) -> float:
    for _ in range(200):  # warm: caches, allocator, the compiled graph's guards
        fn()
    t = time.thread_time()  # this thread's CPU time: a busy machine's time slicing does not count
    for _ in range(calls):
        fn()
    return (time.thread_time() - t) / calls * 1e6


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--env", default="Pendulum-v1")
    ap.add_argument("--calls", type=int, default=5000)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args(argv)
    torch.set_num_threads(1)
    env = gym.make(args.env)
    agent: Any = make_agent("ppmp", env.observation_space, env.action_space, seed=0)
    learner = agent.learner
    k, a = agent.config.heads, agent.act_dim
    weights = [t for lin in _linear_modules(agent.actor) for t in (lin.weight.detach(), lin.bias.detach())]
    if len(weights) != 6:
        raise SystemExit("bench_acting times a two-hidden-layer actor (the paper's (400, 300))")
    bound = agent.actor.bound
    obs = torch.randn(1, agent.obs_dim, generator=torch.Generator().manual_seed(0))

    def eager(x: torch.Tensor = obs) -> torch.Tensor:
        with torch.inference_mode():
            return learner.policy(x)

    def scripted(x: torch.Tensor = obs) -> torch.Tensor:
        with torch.inference_mode():
            return _scripted(x, *weights, bound.center, bound.half_range, k, a)

    t0 = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        policy_compiled = torch.compile(learner.policy, dynamic=False)
        with torch.inference_mode():
            policy_compiled(obs)
    compile_seconds = time.perf_counter() - t0

    def compiled(x: torch.Tensor = obs) -> torch.Tensor:
        with torch.inference_mode():
            return policy_compiled(x)

    hidden = torch.randn(1, weights[2].shape[1], generator=torch.Generator().manual_seed(2))
    w2t, b2 = weights[2].t(), weights[3]
    one = torch.zeros(1)
    rows: dict[str, Callable[[], Any]] = {
        "policy, eager (the loop's)": eager, "policy, TorchScript": scripted, "policy, torch.compile": compiled,
        "the 1x400 by 400x300 product alone": lambda: torch.addmm(b2, hidden, w2t),
        "one tiny op (add)": lambda: torch.add(one, one),
        "entering and leaving inference_mode": _inference_mode_only,
    }
    times: dict[str, list[float]] = {name: [] for name in rows}
    for _ in range(args.rounds):  # interleaved: load on the machine hits every row alike
        for name, fn in rows.items():
            times[name].append(_per_call(fn, args.calls))
    gen = torch.Generator().manual_seed(1)
    states = [torch.randn(1, agent.obs_dim, generator=gen) for _ in range(200)]
    same = {name: sum(torch.equal(eager(s), fn(s)) for s in states)
            for name, fn in (("TorchScript", scripted), ("torch.compile", compiled))}
    out = {"env": args.env, "heads": k, "compile_seconds": compile_seconds,
           "us_per_call": {name: float(np.median(v)) for name, v in times.items()},
           "same_bits_of_200": same}
    print("| call | us (median of rounds) |\n|---|---|")
    for name, us in out["us_per_call"].items():
        print(f"| {name} | {us:.1f} |")
    print(f"\ntorch.compile took {compile_seconds:.1f} s; the same bits as eager on 200 random states: "
          + ", ".join(f"{n} {c}/200" for n, c in same.items()))
    if args.json is not None:
        args.json.write_text(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
