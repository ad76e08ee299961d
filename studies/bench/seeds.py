"""Aggregate env steps/s with S seeds per process (``train_seeds``), P processes side by side.

    python -m studies.bench.seeds --agent ppmp --seeds-per-process 1 2 5 10 --processes 2

Each process trains S seeds of one cell in lockstep; the timed window is the
second episode (after the replay buffers have a batch), so start-up and
warm-up are left out. Quote ratios to the S = 1 row, measured in one run.
"""

from __future__ import annotations

import argparse
import sys
import time
from concurrent.futures import ProcessPoolExecutor

from harness.threads import one_torch_thread


def _one(args: tuple[str, str, int, int, int]) -> float:
    agent, env_id, seeds, offset, episode_steps = args
    one_torch_thread()
    from harness.config import RunConfig  # in the worker, after one_torch_thread(): torch loads with one thread
    from harness.loop import train_seeds

    marks: dict[int, list[float]] = {}

    def on_episode(i: int, record) -> None:
        marks.setdefault(record.episode, []).append(time.perf_counter())

    configs = [RunConfig(env_id, agent, seed=offset + s, episodes=3, eval_every=0, checkpoint=False,
                         max_episode_steps=episode_steps) for s in range(seeds)]
    train_seeds([c.resolve() for c in configs], on_episode=on_episode)
    # lockstep on fixed-length episodes: all seeds end episode e together
    return seeds * 2 * episode_steps / (max(marks[3]) - max(marks[1]))


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--agent", default="ppmp")
    p.add_argument("--env", default="Pendulum-v1")
    p.add_argument("--seeds-per-process", nargs="+", type=int, default=[1, 2, 5, 10])
    p.add_argument("--processes", type=int, default=2)
    p.add_argument("--episode-steps", type=int, default=200)
    a = p.parse_args(argv)
    rows = []
    for s in a.seeds_per_process:
        with ProcessPoolExecutor(max_workers=a.processes) as pool:
            rates = list(pool.map(_one, [(a.agent, a.env, s, 100 * k, a.episode_steps)
                                         for k in range(a.processes)]))
        rows.append((s, sum(rates)))
        base = rows[0][1]
        sys.stdout.write(f"{a.agent} {a.env}: {s:2d} seeds/process x {a.processes} processes: "
                         f"{sum(rates):7.1f} env steps/s aggregate ({sum(rates) / base:.2f}x the first row)\n")
        sys.stdout.flush()
    return 0


if __name__ == "__main__":
    sys.exit(main())
