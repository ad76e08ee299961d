"""Aggregate env steps/s of S lockstep cells in one process, on a GPU (or, for a smoke test, the CPU).

    python -m studies.bench.gpu --device cuda --seeds 1 10 40 --steps 1500 --json bench_gpu.json
    python -m studies.bench.gpu --device cpu --seeds 1 2 --steps 200          # smoke test, no GPU needed

For each S it trains S seeds of one cell (agent x env) in lockstep with ``harness.loop.train_seeds``
(``--vectorize-seeds S`` of a grid: each seed its own env, teacher, buffers; their updates batched
through ``torch.func.vmap``) and reports S x steps / wall time after the warm-up, in fp32 and, with
``--precision bf16``, in bf16 too. ``--compile`` wraps the batched loss functions in ``torch.compile``
(its warm-up, compile time included, is reported apart). Nothing here is needed by the harness; a
machine without CUDA runs it with ``--device cpu``.
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import torch

from agents.compute import capability_error
from agents.vectorized import BatchedActorCritic
from harness.config import RunConfig
from harness.loop import train_seeds


def cells(agent: str, env_id: str, seeds: int, steps: int, device: str, precision: str) -> list[RunConfig]:
    # Episodes of 100 steps, no evaluations: the clock measures training steps only.
    episodes = max(2, -(-steps // 100))
    over = {"n_p": 300, "n_q": 700} if agent == "ppmp" else {}
    return [RunConfig(env_id, agent, seed=s, episodes=episodes, eval_every=0, max_episode_steps=100,
                      agent_overrides=over, checkpoint=False, device=device, precision=precision)
            for s in range(seeds)]


def measure(agent: str, env_id: str, seeds: int, steps: int, warmup: int, device: str, precision: str,
            compile_losses: bool) -> dict:
    """Aggregate steps/s over the episodes after ``warmup`` steps (per seed)."""
    marks: list[tuple[int, float]] = []

    def on_episode(i: int, rec) -> None:
        if i == 0:
            if device.startswith("cuda"):
                torch.cuda.synchronize()
            marks.append((rec.env_steps, time.perf_counter()))

    configs = cells(agent, env_id, seeds, warmup + steps, device, precision)
    if compile_losses:
        _compile_batched()
    t0 = time.perf_counter()
    train_seeds([c.resolve() for c in configs], on_episode=on_episode)
    start = next(i for i, (s, _) in enumerate(marks) if s >= warmup)
    (s0, m0), (s1, m1) = marks[start], marks[-1]
    return {"agent": agent, "env": env_id, "seeds": seeds, "device": device, "precision": precision,
            "compile": compile_losses, "steps_per_seed": s1 - s0,
            "aggregate_steps_per_s": seeds * (s1 - s0) / (m1 - m0), "warmup_s": m0 - t0}


def _compile_batched() -> None:
    """torch.compile the vmapped objectives of every BatchedActorCritic built from now on."""
    BatchedActorCritic.compile_objectives = True


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--agent", default="ppmp")
    p.add_argument("--env", default="Pendulum-v1")
    p.add_argument("--seeds", type=int, nargs="+", default=[1, 10, 40], help="lockstep cells S per process")
    p.add_argument("--steps", type=int, default=1500, help="timed env steps per seed")
    p.add_argument("--warmup", type=int, default=300, help="untimed env steps per seed first")
    p.add_argument("--device", default="cuda")
    p.add_argument("--precision", nargs="+", default=["fp32"], choices=["fp32", "bf16"])
    p.add_argument("--compile", action="store_true", help="also measure with torch.compile'd batched losses")
    p.add_argument("--json", default=None, metavar="FILE")
    args = p.parse_args(argv)
    for precision in args.precision:
        error = capability_error(args.device, precision)
        if error is not None:
            print(f"bench_gpu: error: {error}", file=sys.stderr)
            return 2
    torch.set_num_threads(1)
    rows = []
    for compile_losses in ([False, True] if args.compile else [False]):
        for precision in args.precision:
            for s in args.seeds:
                row = measure(args.agent, args.env, s, args.steps, args.warmup, args.device, precision, compile_losses)
                rows.append(row)
                print(json.dumps(row), flush=True)
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"device_name": torch.cuda.get_device_name() if args.device.startswith("cuda") else "cpu",
                       "rows": rows}, f, indent=2)
    return 0


if __name__ == "__main__":
    sys.exit(main())
