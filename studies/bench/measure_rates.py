"""Measure each agent's training-loop rate as a grid runs it, and write harness/measured_rates.json.

    python -m studies.bench.measure_rates [--agents ppmp pmp ...] [--steps 1500] [--workers 2]   # every agent
    python -m studies.bench.measure_rates --agents dcoach-authors --add     # one more agent, the others kept

``ppmp grid --dry-run`` estimates a grid's time from these rates (harness/rates.py ``estimated_seconds``). Each
agent trains on each of the paper's three envs for about ``--steps`` env steps with its paper defaults (PPMP's
stages shortened as in ``ppmp bench`` so that the timed steps run predictor and Q-filter, as most of a long run
does), no greedy evaluations and no store, ``--workers`` runs at a time in separate processes with one torch
thread each, as ``ppmp grid -j 2`` runs cells on a 2-core machine. An agent's rate is its env steps over its
runs' wall seconds, all envs together. The file records the commit and machine it was measured on (``--add``:
those of each added agent under ``added``).
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import platform
import subprocess
import sys
from pathlib import Path

from harness.rates import MEASURED_RATES_FILE
from harness.tools.bench import BENCH_OVERRIDES

ENVS = ("Pendulum-v1", "MountainCarContinuous-v0", "LunarLanderContinuous-v3")
AGENTS = ("ppmp", "pmp", "ddpg", "ddpg-authors", "dcoach", "dcoach-authors")
EPISODE_STEPS = {"Pendulum-v1": 200, "MountainCarContinuous-v0": 999, "LunarLanderContinuous-v3": 1000}


def timed_run(job: tuple[str, str, int]) -> tuple[str, str, int, float]:
    """(agent, env, env steps, wall seconds) of one run of about ``steps`` steps (a worker process)."""
    from harness.config import RunConfig  # in the worker: each process loads torch once, with one thread
    from harness.loop import train
    from harness.threads import one_torch_thread

    agent, env_id, steps = job
    one_torch_thread()
    episodes = max(2, -(-steps // EPISODE_STEPS[env_id]))
    result = train(RunConfig(env_id, agent, seed=0, episodes=episodes, eval_every=0, checkpoint=False,
                             agent_overrides=BENCH_OVERRIDES.get(agent, {})).resolve())
    last = result.records[-1]  # wall_seconds counts from the run's start: building the env and agent too
    return agent, env_id, last.env_steps, last.wall_seconds


def cpu_model() -> str:
    try:
        lines = Path("/proc/cpuinfo").read_text().splitlines()
        return next(ln.split(":", 1)[1].strip() for ln in lines if ln.startswith("model name"))
    except (OSError, StopIteration):
        return platform.machine()


def commit() -> str:
    try:
        return subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True, check=True,
                              cwd=Path(__file__).parent).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--agents", nargs="+", default=list(AGENTS))
    p.add_argument("--envs", nargs="+", default=list(ENVS))
    p.add_argument("--steps", type=int, default=1500, help="about this many env steps per agent and env")
    p.add_argument("--workers", type=int, default=2, help="runs at a time (as ppmp grid -j N)")
    p.add_argument("--out", type=Path, default=MEASURED_RATES_FILE)
    p.add_argument("--add", action="store_true",
                   help="keep the other agents' rates in --out and add (or replace) these agents', each with the "
                        "commit, machine and command it was measured with, under 'added'")
    args = p.parse_args(argv)
    jobs = [(a, e, args.steps) for a in args.agents for e in args.envs]
    done: dict[str, list[tuple[str, int, float]]] = {}
    with mp.get_context("spawn").Pool(args.workers) as pool:
        for i, (agent, env_id, steps, seconds) in enumerate(pool.imap_unordered(timed_run, jobs), 1):
            done.setdefault(agent, []).append((env_id, steps, seconds))
            print(f"[{i}/{len(jobs)}] {agent} on {env_id}: {steps / seconds:.1f} steps/s", file=sys.stderr, flush=True)
    rates = {a: round(sum(s for _, s, _ in runs) / sum(t for _, _, t in runs), 1) for a, runs in done.items()}
    per_env = {a: {e: round(s / t, 1) for e, s, t in sorted(runs)} for a, runs in done.items()}
    command = ["python -m studies.bench.measure_rates", *(argv if argv is not None else sys.argv[1:])]
    made = {"commit": commit(), "machine": f"{cpu_model()}, {mp.cpu_count()} cores", "command": " ".join(command)}
    if args.add:  # the file's own commit, machine and command stay those of the agents measured with them
        table = json.loads(args.out.read_text())
        table["steps_per_s"].update(rates)
        table["per_env"].update(per_env)
        table.setdefault("added", {}).update({a: made for a in rates})
    else:
        table = {"steps_per_s": rates, "per_env": per_env, "workers": args.workers, "steps": args.steps, **made}
    args.out.write_text(json.dumps(table, indent=1) + "\n")
    print(json.dumps(rates), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
