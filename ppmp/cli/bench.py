"""``ppmp bench``: loop throughput beside the update limit, and against SB3's DDPG."""

from __future__ import annotations

import argparse
import json
import sys

from ppmp.cli.commands import COMMANDS
from ppmp.cli.common import one_torch_thread, positive_int


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("bench", help=COMMANDS["bench"].help,
                       description="For each agent and env: steps/s of the real training loop (one torch "
                       "thread), the update step alone in a tight loop, and their ratio; plus SB3's DDPG "
                       "with the same sizes on Pendulum-v1, measured in the same run. Beside the limit: the "
                       "fp32 matmul floor (the update's big matrix products alone) and, on CPUs with bf16 "
                       "matrix units, the bf16 update limit.")
    p.add_argument("--agents", nargs="+", default=["ppmp", "pmp", "ddpg", "dcoach"])
    p.add_argument("--envs", nargs="+",
                   default=["Pendulum-v1", "MountainCarContinuous-v0", "LunarLanderContinuous-v3"])
    p.add_argument("--steps", type=positive_int, default=2000, help="timed loop steps per agent x env")
    p.add_argument("--warmup", type=positive_int, default=800)
    p.add_argument("--updates", type=positive_int, default=300,
                   help="update() calls per timing of the limit (and of the floor and the bf16 limit)")
    p.add_argument("--rounds", type=positive_int, default=3, help="interleaved timings of each; medians are reported")
    p.add_argument("--no-sb3", action="store_true", help="skip the Stable-Baselines3 comparison")
    p.add_argument("--json", default=None, metavar="FILE", help="write the figures as JSON")
    p.set_defaults(handler=handle)


def handle(args: argparse.Namespace) -> int:
    from rich.console import Console  # startup time: `ppmp bench --help` loads no rich (ppmp/cli/commands.py)
    from rich.table import Table

    from agents.registry import get_entry  # startup time: torch, gymnasium, SB3 (ppmp/cli/commands.py)
    from harness.envs import check_env_id
    from harness.tools.bench import as_dict, bench_agent, bench_sb3_ddpg
    from ppmp.cli.common import progress_bar

    for name in args.agents:
        get_entry(name)
    for env_id in args.envs:
        check_env_id(env_id)
    one_torch_thread()
    results = []
    pairs = [(a, e) for e in args.envs for a in args.agents]
    with progress_bar(transient=True) as bar:
        task = bar.add_task("bench", total=len(pairs) + (0 if args.no_sb3 else 1), status="")
        for agent, env_id in pairs:
            bar.update(task, status=f"{agent} on {env_id}")
            results.append(bench_agent(agent, env_id, args.steps, args.warmup, args.updates, args.rounds))
            bar.advance(task)
        sb3 = None
        if not args.no_sb3:
            bar.update(task, status="SB3 DDPG on Pendulum-v1")
            sb3 = bench_sb3_ddpg(steps=args.steps, warmup=args.warmup)
            bar.advance(task)
    table = Table(title="training loop vs update limit vs fp32 matmul floor (one torch thread)")
    for col in ("agent", "env", "loop steps/s", "update limit /s", "loop / limit", "matmul floor /s",
                "limit / floor", "loop / floor", "bf16 / fp32 limit"):
        table.add_column(col, justify="right")

    def fmt(v: float | None, spec: str) -> str:
        return "-" if v is None else format(v, spec)
    for r in results:
        table.add_row(r.agent, r.env, f"{r.loop_steps_per_s:.1f}", fmt(r.update_limit_per_s, ".1f"),
                      fmt(r.ratio, ".2f"), fmt(r.floor_per_s, ".1f"), fmt(r.share_of_floor, ".2f"),
                      fmt(r.loop_share_of_floor, ".2f"), fmt(r.bf16_speedup, ".2f"))
    console = Console(stderr=True)
    console.print(table)
    data = as_dict(results, sb3)
    if data["sb3_ddpg"] is not None:
        s = data["sb3_ddpg"]
        ratio = "" if s["ppmp_over_sb3"] is None else f"; ppmp / sb3 = {s['ppmp_over_sb3']:.2f}"
        console.print(f"SB3 DDPG (400, 300), batch 64, Pendulum-v1: {s['steps_per_s']:.1f} steps/s{ratio}")
    elif not args.no_sb3:
        console.print("SB3 not installed (pip install .[bench]): comparison skipped")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(data, f, indent=2)
    else:
        json.dump(data, sys.stdout, indent=2)
        sys.stdout.write("\n")
    return 0
