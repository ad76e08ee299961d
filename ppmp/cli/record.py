"""``ppmp record verify DIR``: rerun sampled cells of a results record at this commit, episode for episode."""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys
from pathlib import Path

from ppmp.cli.commands import COMMANDS
from ppmp.cli.common import CliError, one_torch_thread, positive_int


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("record", help=COMMANDS["record"].help,
                       description="Results records (docs/results/<part>/, made by ppmp report --record or "
                                   "ppmp grid --record).")
    actions = p.add_subparsers(dest="action", metavar="ACTION", required=True)
    v = actions.add_parser("verify", help="rerun sampled cells at this commit: bit-identical, or from which "
                                          "episode they differ",
                           description="Rerun N cells of the record, drawn at random (--seed), from the settings "
                                       "the record keeps (configs.json.gz), and compare every per-episode "
                                       "number with the recorded one (of the first --episodes only, a "
                                       "prefix: nothing in a run depends on its episode budget). Exit 0 when "
                                       "every cell is bit-identical, 1 when one differs, 2 on bad input.")
    v.add_argument("record", type=Path, metavar="DIR", help="the record's folder")
    v.add_argument("--cells", type=positive_int, default=3, help="cells to rerun (default 3)")
    v.add_argument("--seed", type=int, default=0, help="seed of the draw of cells (default 0)")
    v.add_argument("--episodes", type=positive_int, default=None, metavar="N",
                   help="rerun each cell's first N episodes only (default: all; a 500-episode LunarLander cell "
                        "takes half an hour)")
    v.set_defaults(handler=handle, command="record verify")  # errors name the action: "ppmp record verify: error: ..."


def handle(args: argparse.Namespace) -> int:
    # the heavy imports wait for the command to run (ppmp/cli/commands.py: start-up time)
    import numpy as np

    from harness.config import ConfigError, RunConfig  # the heavy imports, as numpy above
    from harness.loop import train
    from reports.data import METRICS, ReportDataError
    from reports.record import read_configs, read_record

    try:
        rec = read_record(args.record)
        configs = read_configs(rec.path)
    except ReportDataError as exc:
        raise CliError(str(exc)) from None
    if not configs:
        raise CliError(f"{rec.path} keeps no run settings (configs.json.gz); expected a record written by "
                       "ppmp report --record or ppmp grid --record since record verify exists")
    runs = sorted(set(rec.frame["run_id"]) & set(configs))
    picked = np.random.default_rng(args.seed).choice(runs, size=min(args.cells, len(runs)), replace=False)
    one_torch_thread()
    columns = dict(METRICS)
    differ = 0
    for i, run_id in enumerate(sorted(picked), 1):
        recorded = rec.frame[rec.frame["run_id"] == run_id].sort_values("episode")
        first = recorded.iloc[0]
        # the teacher too: a part can hold one agent's cells under two teachers at the same error rate and seed
        expert = (configs[run_id].get("teacher") or {}).get("expert")
        label = (f"{first['agent']} {first['env']} teacher={first['teacher']}"
                 f"{f' expert={expert}' if expert not in (None, 'analytic') else ''} err={first['error_rate']:g} "
                 f"seed={first['seed']}")
        try:
            run = RunConfig.from_resolved(configs[run_id]).resolve()
        except (ConfigError, TypeError, KeyError) as exc:
            raise CliError(f"run {run_id}: its settings do not resolve here ({exc})") from None
        if run.key != first["cell_key"]:
            print(f"{i}/{len(picked)} {label}: cannot rerun: its settings give cell {run.key}, the record says "
                  f"{first['cell_key']} (this version reads them differently)")
            differ += 1
            continue
        whole = len(recorded)
        if args.episodes is not None and args.episodes < whole:
            # the loop stops at its episode count and nothing before depends on it: the run's prefix
            run = dataclasses.replace(run.config, episodes=args.episodes).resolve()
            recorded = recorded.iloc[:args.episodes]
        of = "" if len(recorded) == whole else f" (the first {len(recorded)} of {whole})"
        print(f"{i}/{len(picked)} {label}: rerunning {len(recorded)} episodes{of} ...", file=sys.stderr, flush=True)
        result = train(run)
        verdict = _compare(recorded, [r.metrics() for r in result.records], columns)
        differ += verdict != "bit-identical"
        print(f"{i}/{len(picked)} {label} (run {run_id}): {verdict}{of}", flush=True)
    print(f"{len(picked) - differ} of {len(picked)} cells bit-identical at this commit", file=sys.stderr)
    return 1 if differ else 0


def _compare(recorded, rerun: list[dict[str, float]], columns: dict[str, str]) -> str:
    """``bit-identical``, or where the rerun first departs from the record (episode, column, both values)."""
    for k, (row, got) in enumerate(zip(recorded.itertuples(index=False), rerun, strict=False), 1):
        for metric, col in columns.items():
            want = getattr(row, col)
            if isinstance(want, float) and math.isnan(want):
                continue  # the record has no value here (no evaluation; a metric from before it was logged)
            have = got.get(metric, math.nan)
            if float(have) != float(want):
                return f"differs from episode {k} ({col}: recorded {want!r}, now {have!r})"
    if len(rerun) != len(recorded):
        return f"differs in length: {len(recorded)} episodes recorded, {len(rerun)} now"
    return "bit-identical"
