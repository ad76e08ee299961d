"""``ppmp report``: figures and tables from an experiment's runs, without training again."""

from __future__ import annotations

import argparse
import sys
from functools import partial
from pathlib import Path

from harness import names
from ppmp.cli.commands import COMMANDS
from ppmp.cli.common import CliError, add_store_options, existing_store, positive_int, progress_bar


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("report", help=COMMANDS["report"].help,
                       description="Read an experiment's finished runs from MLflow and write the paper's "
                                   "figures (PNG + PDF), summary.md and CSV tables to --out; the figures are "
                                   "also logged on a report run in the experiment.")
    p.add_argument("--experiment", action="append", default=None, metavar="NAME",
                   help="MLflow experiment to report on; repeat it to report on several at once (default: the "
                        "one experiment with finished training runs, unless --from is given)")
    add_store_options(p, None)
    p.add_argument("--from", dest="records", action="append", default=[], type=Path, metavar="RECORD",
                   help="a results record (docs/results/<profile>/ or its episodes.csv.gz) to report on, "
                        "without MLflow; repeatable, and combined with any --experiment (overlaid runs of "
                        "the same agent and cell are labelled 'agent (source)')")
    p.add_argument("--record", action="store_true",
                   help="also write the experiment's runs as a results record in --out: episodes.csv.gz "
                        "(every run's per-episode metrics) and provenance.json")
    p.add_argument("--out", type=Path, default=Path("reports/figures"), help="output folder (default: reports/figures)")
    p.add_argument("--reference", default="ppmp",
                   help="agent whose probability of improvement over each baseline is reported (default: ppmp)")
    p.add_argument("--threshold", action="append", default=[], metavar="ENV=RETURN",
                   help="return threshold for 'episodes/feedback to threshold', e.g. Pendulum-v1=-200; repeatable")
    p.add_argument("--reps", type=positive_int, default=2000, help="bootstrap replicates for the tables")
    p.add_argument("--seed", type=int, default=0, help="seed of the bootstrap")
    p.add_argument("--formats", default="png,pdf", help="comma-separated figure formats (default: png,pdf)")
    p.add_argument("--no-cache", action="store_true", help="read every metric history from the store again")
    p.add_argument("--no-log", action="store_true", help="do not log the figures on a report run in MLflow")
    p.add_argument("--workers", type=positive_int, default=8, help="threads reading metric histories")
    p.add_argument("--baseline-variant", default="default", metavar="NAME",
                   help="the variant (grid `variants:`) the figures show and the others are compared with "
                        "(default: default, the name of untagged runs)")
    p.add_argument("--no-authors", action="store_true",
                   help="do not overlay the authors' logged runs or compare with them in summary.md")
    p.set_defaults(handler=handle, experiment=None)


#: Experiments a report reads beside the main one (its sensitivity and human figures), never the main one itself.
SIDE_EXPERIMENTS = ("sensitivity", "human")


def default_experiment(uri: str) -> str:
    """The experiment to report on when --experiment is not given, among those (sensitivity and human aside)
    with a finished training run (a run with a ``cell_key``): the only one, as after ``ppmp grid
    studies/quick.yaml``; else the one the last ``ppmp grid`` wrote (its parent run started last); else a
    one-line CliError naming the experiments there."""
    from harness.tracking import get_client, with_retry  # with the command's other imports (handle())

    client = get_client(uri)
    experiments = with_retry(lambda: client.search_experiments(), "search experiments")
    candidates = {}
    for exp in experiments:
        if exp.name in SIDE_EXPERIMENTS:
            continue
        found = with_retry(partial(client.search_runs, [exp.experiment_id],
                                   f"attributes.status = 'FINISHED' and tags.{names.CELL_KEY} LIKE '%'", max_results=1),
                           "search runs")
        if found:
            candidates[exp.experiment_id] = exp.name
    if len(candidates) == 1:
        return next(iter(candidates.values()))
    if candidates:
        last = with_retry(lambda: client.search_runs(
            list(candidates), f"tags.{names.GRID_FILE} LIKE '%'", order_by=["attributes.start_time DESC"],
            max_results=1),
            "search runs")
        if last:
            name = candidates[last[0].info.experiment_id]
            others = ", ".join(sorted(n for n in candidates.values() if n != name))
            print(f"ppmp report: experiment {name!r}, the last grid's (also with runs: {others}; "
                  "--experiment NAME picks another)", file=sys.stderr)
            return name
        raise CliError(f"{len(candidates)} experiments in {uri} have finished training runs "
                       f"({', '.join(sorted(candidates.values()))}) and none was written by ppmp grid; pick one "
                       "with --experiment NAME")
    known = ", ".join(sorted(e.name for e in experiments)) or "none"
    raise CliError(f"no experiment in {uri} has finished training runs (experiments there: {known}); "
                   "run a grid first (ppmp grid studies/quick.yaml) or pass --experiment NAME")


def parse_thresholds(items: list[str]) -> dict[str, float]:
    out = {}
    for item in items:
        env, sep, value = item.partition("=")
        try:
            if not sep or not env:
                raise ValueError
            out[env.strip()] = float(value)
        except ValueError:
            raise CliError(f"--threshold expects ENV=RETURN (a number), got {item!r}") from None
    return out


def handle(args: argparse.Namespace) -> int:
    from reports.data import ReportDataError  # startup time: `ppmp report --help` loads no pandas or matplotlib
    from reports.report import ReportConfig, build_report

    formats = tuple(f.strip().lower() for f in args.formats.split(",") if f.strip())
    bad = [f for f in formats if f not in ("png", "pdf", "svg")]
    if bad or not formats:
        raise CliError(f"--formats expects a comma-separated list of png, pdf, svg; got {args.formats!r}")
    thresholds = parse_thresholds(args.threshold)
    experiments = tuple(args.experiment or ())
    uri = None
    if experiments or not args.records:
        uri = existing_store(args.tracking_uri,
                             "run a grid into it first, or name an existing store with --tracking-uri")
        experiments = experiments or (default_experiment(uri),)
    if args.record and (args.records or len(experiments) != 1):
        raise CliError("--record writes one experiment's runs; expected exactly one --experiment and no --from")
    cfg = ReportConfig(experiments=experiments, records=tuple(args.records), write_record=args.record,
                       out=args.out, tracking_uri=uri, use_cache=not args.no_cache,
                       reference=args.reference, thresholds=thresholds, reps=args.reps,
                       seed=args.seed, formats=formats, log_to_mlflow=not args.no_log, workers=args.workers,
                       authors=not args.no_authors, baseline_variant=args.baseline_variant)
    with progress_bar(transient=True) as bar:
        task = bar.add_task("report", total=1, status="")

        def progress(what: str, done: int, total: int) -> None:
            bar.update(task, description=what, completed=done, total=max(total, 1))

        try:
            result = build_report(cfg, progress)
        except ReportDataError as exc:
            raise CliError(str(exc)) from None
    err = sys.stderr
    loaded = result.loaded
    source = "cache" if loaded.from_cache else f"store in {loaded.fetch_seconds:.1f}s"
    if not experiments:
        source = "records"
    sources = ", ".join([str(r) for r in cfg.records] + [repr(e) for e in cfg.experiments])
    print(f"report on {len(loaded.selection.runs)} runs of {sources} (read from {source}): "
          f"{len(result.files)} files in {args.out}", file=err)
    for stem, why in result.skipped.items():
        print(f"  skipped {stem}: {why}", file=err)
    if result.report_run_id:
        print(f"  logged on run {result.report_run_id}", file=err)
    print(f"  summary: {args.out / 'summary.md'}", file=err)
    return 0
