"""Learning benchmark: greedy-eval curves of agents on one env, seeds in parallel processes.

    python -m studies.bench.learning --agents ddpg --episodes 100 --seeds 0
    make bench-learning            # the default table (see Makefile)

Prints, per agent: greedy-eval return at chosen episodes (IQM over seeds),
the first episode whose greedy eval exceeds the threshold, the mean training
return, the feedback share, and the wall time. Learning quality is measured
here, not in the timed test suite.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from concurrent.futures import ProcessPoolExecutor

import numpy as np
from scipy.stats import trim_mean

from harness.threads import one_torch_thread


def _one(args: tuple[str, str, int, int, int]) -> dict:
    agent, env_id, seed, episodes, eval_every = args
    one_torch_thread()
    from harness.config import RunConfig  # in the worker, after one_torch_thread(): torch loads with one thread
    from harness.loop import train

    result = train(RunConfig(env_id, agent, seed=seed, episodes=episodes, eval_every=eval_every,
                             eval_episodes=3, checkpoint=False).resolve())
    steps = sum(r.steps for r in result.records)
    fed = sum(r.feedback_count for r in result.records)
    return {"agent": agent, "seed": seed, "train": result.train_returns, "eval": result.eval_returns,
            "feedback_share": fed / steps, "wall": result.wall_seconds, "steps": steps}


def _iqm(xs: list[float]) -> float:
    """The interquartile mean from 4 seeds on; the plain mean below that."""
    return float(trim_mean(xs, 0.25)) if len(xs) >= 4 else float(np.mean(xs))


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--agents", nargs="+", default=["ddpg"])
    p.add_argument("--env", default="Pendulum-v1")
    p.add_argument("--seeds", nargs="+", type=int, default=[0])
    p.add_argument("--episodes", type=int, default=100)
    p.add_argument("--eval-every", type=int, default=5)
    p.add_argument("--at", nargs="+", type=int, default=[10, 20, 30, 60, 100])
    p.add_argument("--threshold", type=float, default=-300.0)
    p.add_argument("-j", "--jobs", type=int, default=2)
    p.add_argument("--json", default=None, help="also write the raw curves here")
    a = p.parse_args(argv)

    jobs = [(ag, a.env, s, a.episodes, a.eval_every) for ag in a.agents for s in a.seeds]
    t0 = time.perf_counter()
    with ProcessPoolExecutor(max_workers=a.jobs) as pool:
        results = list(pool.map(_one, jobs))
    wall = time.perf_counter() - t0

    at = [e for e in a.at if e <= a.episodes and e % a.eval_every == 0]
    header = ["agent"] + [f"eval@{e}" for e in at] + [f"first>{a.threshold:g}", "train mean", "feedback", "s/run"]
    rows = []
    for agent in a.agents:
        mine = [r for r in results if r["agent"] == agent]
        evals = {e: [dict(r["eval"])[e] for r in mine] for e in at}
        firsts = [next((e for e, v in r["eval"] if v > a.threshold), None) for r in mine]
        first = "never" if all(f is None for f in firsts) else \
            "/".join("-" if f is None else str(f) for f in firsts)
        rows.append([agent] + [f"{_iqm(evals[e]):.0f}" for e in at] + [
            first, f"{np.mean([np.mean(r['train']) for r in mine]):.0f}",
            f"{np.mean([r['feedback_share'] for r in mine]):.1%}", f"{np.mean([r['wall'] for r in mine]):.0f}"])
    widths = [max(len(h), *(len(r[i]) for r in rows)) for i, h in enumerate(header)]

    def fmt(cells: list[str]) -> str:
        return "  ".join(c.rjust(w) for c, w in zip(cells, widths, strict=True))

    out = sys.stdout
    out.write(f"{a.env}, seeds {a.seeds}, {a.episodes} episodes, greedy eval every {a.eval_every} "
              f"(mean of seeds; IQM from 4 seeds)\n")
    out.write(fmt(header) + "\n")
    for r in rows:
        out.write(fmt(r) + "\n")
    out.write(f"wall time {wall:.0f}s for {len(jobs)} runs on {a.jobs} processes\n")
    if a.json:
        with open(a.json, "w") as f:
            json.dump(results, f)
    return 0


if __name__ == "__main__":
    sys.exit(main())
