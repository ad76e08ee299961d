"""``ppmp bench`` of this checkout beside another (a ``git worktree`` of an earlier commit), interleaved.

    git worktree add /tmp/base COMMIT
    python -m studies.bench.versus /tmp/base [--agents ppmp pmp ddpg dcoach] [--envs ...] [--rounds 2]
           [--steps 1000] [--json bench/versus.json]

Each round runs, for every env and agent, ``ppmp bench`` (one agent, one env, one timing round, no SB3) once in
the other tree and once in this one, in alternating order, each in a fresh process started in its own tree, so
the machine's load hits both alike. Prints per agent and env the medians over rounds of the loop rate, the
update limit and the matmul floor of each tree, and this tree's speed-up over the other.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parents[2]
ENVS = ("Pendulum-v1", "MountainCarContinuous-v0", "LunarLanderContinuous-v3")
FIGURES = ("loop_steps_per_s", "update_limit_per_s", "floor_per_s")


def bench_once(tree: Path, agent: str, env_id: str, steps: int, warmup: int, updates: int) -> dict:
    """One ``ppmp bench`` of ``agent`` on ``env_id`` with ``tree``'s code (a process started in it)."""
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "bench.json"
        subprocess.run([sys.executable, "-m", "ppmp.cli", "bench", "--agents", agent, "--envs", env_id,
                        "--steps", str(steps), "--warmup", str(warmup), "--updates", str(updates), "--rounds", "1",
                        "--no-sb3", "--json", str(out)], cwd=tree, check=True, capture_output=True, text=True,
                       env={"PYTHONPATH": str(tree), "PATH": "/usr/bin:/bin"})
        return json.loads(out.read_text())["results"][0]


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("other", type=Path, help="the other checkout (a git worktree of the commit to compare with)")
    p.add_argument("--agents", nargs="+", default=["ppmp", "pmp", "ddpg", "dcoach"])
    p.add_argument("--envs", nargs="+", default=list(ENVS))
    p.add_argument("--rounds", type=int, default=2)
    p.add_argument("--steps", type=int, default=1000)
    p.add_argument("--warmup", type=int, default=800)
    p.add_argument("--updates", type=int, default=200)
    p.add_argument("--json", type=Path, default=None)
    args = p.parse_args(argv)
    trees = {"before": args.other.resolve(), "after": HERE}
    runs: dict[tuple[str, str, str], list[dict]] = {}
    cells = [(a, e) for e in args.envs for a in args.agents]
    for r in range(args.rounds):
        for i, (agent, env_id) in enumerate(cells):
            order = ("before", "after") if (r + i) % 2 == 0 else ("after", "before")
            for side in order:
                runs.setdefault((side, agent, env_id), []).append(
                    bench_once(trees[side], agent, env_id, args.steps, args.warmup, args.updates))
                print(f"round {r + 1}/{args.rounds}: {agent} on {env_id} ({side}) done", file=sys.stderr, flush=True)
    rows = []
    for agent, env_id in cells:
        row: dict = {"agent": agent, "env": env_id}
        for side in trees:
            for fig in FIGURES:
                vals = [x[fig] for x in runs[(side, agent, env_id)] if x[fig] is not None]
                row[f"{fig}/{side}"] = statistics.median(vals) if vals else None
        rows.append(row)
    print("| agent | env | loop before | loop after | speed-up | limit before | limit after | floor after "
          "| loop / limit after | limit / floor after | loop / floor after |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for row in rows:
        lb, la = row["loop_steps_per_s/before"], row["loop_steps_per_s/after"]
        ub, ua, fa = row["update_limit_per_s/before"], row["update_limit_per_s/after"], row["floor_per_s/after"]

        def f(v: float | None, spec: str = ".1f") -> str:
            return "-" if v is None else format(v, spec)
        print(f"| {row['agent']} | {row['env']} | {f(lb)} | {f(la)} | {f(la / lb, '.2f')}x | {f(ub)} | {f(ua)} "
              f"| {f(fa)} | {f(la / ua if ua else None, '.2f')} | {f(ua / fa if ua and fa else None, '.2f')} "
              f"| {f(la / fa if fa else None, '.2f')} |")
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps({"trees": {k: str(v) for k, v in trees.items()}, "rounds": args.rounds,
                                         "steps": args.steps, "rows": rows, "runs": [
                                             {"side": s, "agent": a, "env": e, "results": v}
                                             for (s, a, e), v in runs.items()]}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
