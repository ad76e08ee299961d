"""How fast ``reports.data`` reads an experiment's metric histories: sequential vs a thread pool.

    python -m studies.bench.report_read --tracking-uri sqlite:///bench/fetch50/mlflow.db --experiment fetch50

Prints the wall time of reading every run's per-episode histories for each
worker count (no cache), and the time of a cached second read.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--tracking-uri", required=True)
    p.add_argument("--experiment", required=True)
    p.add_argument("--workers", nargs="+", type=int, default=[1, 4, 8, 16])
    p.add_argument("--repeat", type=int, default=2)
    a = p.parse_args(argv)

    from reports.data import load_frame  # after parse_args: --help and a usage error load no pandas

    for workers in a.workers:
        times = []
        for _ in range(a.repeat):
            t0 = time.perf_counter()
            loaded = load_frame(a.tracking_uri, a.experiment, cache_dir=None, workers=workers)
            times.append(time.perf_counter() - t0)
        print(f"workers={workers:2d}: {len(loaded.selection.runs)} runs, {len(loaded.frame)} rows, "
              f"best {min(times):.2f}s of {a.repeat} (histories alone {loaded.fetch_seconds:.2f}s)")
    with tempfile.TemporaryDirectory() as tmp:
        load_frame(a.tracking_uri, a.experiment, cache_dir=Path(tmp))
        t0 = time.perf_counter()
        cached = load_frame(a.tracking_uri, a.experiment, cache_dir=Path(tmp))
        print(f"cached: {time.perf_counter() - t0:.2f}s (from_cache={cached.from_cache})")
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
