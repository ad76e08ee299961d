"""The grid's cell order against its makespan: a recorded part's real cell times, scheduled on N workers in the
grid file's order and longest first by the dry run's estimate (harness/rates.py ``longest_first``).

    python -m studies.bench.makespan [--part results-lunarlander-500] [--workers 2]

Each cell's time is its run's wall time in the record (provenance.json: start and end per run); the schedule is
the executor's: every worker takes the next cell in order when it is free. Prints both makespans and their ratio.
"""

from __future__ import annotations

import argparse
import heapq
import json
from collections.abc import Sequence
from pathlib import Path

from harness.grid.spec import load_grid
from harness.rates import longest_first, steps_per_s
from reports.record import read_record


def makespan(seconds: Sequence[float], workers: int) -> float:
    """When the last of ``seconds`` (cells, in the order taken) ends, each taken by the first free worker."""
    free = [0.0] * workers
    for s in seconds:
        heapq.heappush(free, heapq.heappop(free) + s)
    return max(free)


def cell_seconds(part: Path, grid_file: Path) -> tuple[list[float], list[float]]:
    """(real wall seconds, dry-run estimate) per cell of the grid, in the grid file's order."""
    record = read_record(part)
    tags = record.provenance["run_tags"]
    runs = record.frame.groupby("run_id").first()
    took = {}
    for run_id, row in runs.iterrows():
        t = tags.get(run_id, {})
        took[(row["agent"], row["env"], row["teacher"], float(row["error_rate"]), int(row["seed"]))] = \
            (t["end_time"] - t["start_time"]) / 1000.0
    real, estimate = [], []
    for cell in load_grid(grid_file).cells:
        t = cell.run.teacher
        key = (cell.config.agent, cell.config.env_id, t.kind, float(t.error_rate), int(cell.config.seed))
        real.append(took[key])
        estimate.append(cell.budget_steps / steps_per_s(cell.config.agent))
    return real, estimate


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--part", default="results-lunarlander-500")
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args(argv)
    real, estimate = cell_seconds(Path("docs/results") / args.part, Path("studies") / f"{args.part}.yaml")
    in_order = makespan(real, args.workers)
    ranked = longest_first(real, estimate)
    first = makespan(ranked, args.workers)
    best_bound = max(sum(real) / args.workers, max(real))
    print(json.dumps({"part": args.part, "cells": len(real), "workers": args.workers,
                      "grid_order_s": round(in_order), "longest_first_s": round(first),
                      "ratio": round(in_order / first, 3), "lower_bound_s": round(best_bound)}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
