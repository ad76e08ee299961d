"""``ppmp study``: the Optuna sensitivity study (by default PPMP's N_Q x N_P on Pendulum)."""

from __future__ import annotations

import argparse
import functools
import shlex
import sys
from pathlib import Path

from ppmp.cli.commands import COMMANDS
from ppmp.cli.common import CliError, StopFlag, add_store_options, port_number, positive_int, progress_bar

DEFAULT_OUT = Path("reports/figures/sensitivity")


def register(sub: argparse._SubParsersAction) -> None:
    from harness.study.options import SAMPLERS  # startup time: not harness.study.config (Optuna, torch)

    p = sub.add_parser("study", help=COMMANDS["study"].help,
                       description="Run (or join) an Optuna study whose trials train an agent over several "
                       "seeds; several processes on one --storage share the study and its trial cap.")
    p.add_argument("file", nargs="?", type=Path, default=None,
                   help="study YAML: search space, budget, seeds (default: studies/sensitivity.yaml)")
    p.add_argument("--config", type=Path, default=None, help=argparse.SUPPRESS)  # the old spelling of FILE
    p.add_argument("--set", action="append", default=[], metavar="KEY.PATH=VALUE",
                   help="edit the study file before it is validated, with the file's key paths and a YAML value, "
                        "e.g. --set search_space.n_q=[1000,4000] --set run.teacher.error_rate=0.1 "
                        "--set study.pruner=none; repeatable (the options below apply after it)")
    p.add_argument("--trials", type=positive_int, default=None,
                   help="global trial cap over all processes (default: the config's; grid: at most its size)")
    p.add_argument("--storage", default=None,
                   help="Optuna RDB storage URL (default: sqlite:///./optuna.db; any SQLAlchemy URL)")
    p.add_argument("--study-name", default=None, help="Optuna study name (default: the config's)")
    p.add_argument("--sampler", choices=SAMPLERS, default=None, help="default: the config's")
    p.add_argument("--seeds", type=positive_int, default=None, help="seeds per trial: 0..S-1 (default: the config's)")
    p.add_argument("--budget-steps", type=positive_int, default=None,
                   help="env steps the objective averages over (default: the config's; the paper: 15000)")
    p.add_argument("-j", "--jobs", type=positive_int, default=None,
                   help="workers training this process's trials (default: the CPU count, at most the trial cap; "
                        "ray: the cluster's CPUs); more processes can join from anywhere with the same --storage")
    p.add_argument("--executor", choices=["local", "ray"], default="local",
                   help="where the seeds train, as for ppmp grid: local worker processes, or Ray tasks "
                        "(pip install '.[ray]'); this process alone writes the store")
    p.add_argument("--ray-address", default=None,
                   help="Ray cluster to use, e.g. ray://head:10001 or auto (default: start a local Ray)")
    p.add_argument("--out", type=Path, default=None,
                   help=f"folder for trials.csv and the figures (default: {DEFAULT_OUT})")
    p.add_argument("--record", type=Path, default=None, metavar="DIR",
                   help="keep the study in DIR, resumable from DIR alone: the storage (a consistent copy, optuna.db, "
                        "after every trial; the live one optuna-live.db is not to commit), trials.csv and the "
                        "figures; instead of --storage and --out")
    p.add_argument("--report-only", action="store_true", help="run no trial; write the outputs of the stored study")
    p.add_argument("--dashboard", action="store_true",
                   help="run no trial; serve optuna-dashboard on the stored study and print its URL (Ctrl-C stops it)")
    p.add_argument("--host", default="127.0.0.1", help="--dashboard: interface to listen on (default: 127.0.0.1)")
    p.add_argument("--port", type=port_number, default=8080, help="--dashboard: port (default: 8080)")
    add_store_options(p, "sensitivity")
    p.set_defaults(handler=handle)


def config_file(args: argparse.Namespace) -> Path:
    """FILE, or the deprecated --config FILE (with a note on stderr), or the default study."""
    from harness.study.options import DEFAULT_CONFIG  # as register()'s import of harness.study.options

    if args.config is not None:
        if args.file is not None:
            raise CliError(f"give the study file once: {args.file} or --config {args.config}, not both")
        print(f"ppmp study: --config is deprecated; pass the file as the first argument: ppmp study {args.config}",
              file=sys.stderr)
        return args.config
    return args.file if args.file is not None else DEFAULT_CONFIG


def worker_count(jobs: int | None, trial_cap: int) -> int:
    """-j, or as ``ppmp grid`` does the CPU count; never more workers than trials."""
    from harness.grid.executors import default_workers  # startup time: numpy, pydantic (via harness.grid.spec)

    return max(1, min(jobs or default_workers(), trial_cap))


def handle(args: argparse.Namespace) -> int:
    from harness.study.config import load_config  # startup time: not for --help (Optuna, torch)
    from harness.study.storage import check_storage_url, default_storage_url, join_study, load_study

    if args.ray_address and args.executor != "ray":
        raise CliError("--ray-address needs --executor ray")
    args.file, args.config = config_file(args), None  # the note once, and _finish names the file again
    config = load_config(args.file, args.set, trials=args.trials, study_name=args.study_name, sampler=args.sampler,
                           seeds=args.seeds, budget_steps=args.budget_steps)
    if args.record is not None:
        if args.storage or args.out:
            raise CliError(f"--record {args.record} keeps the storage and the outputs there; give it without "
                           "--storage and --out")
        from harness.study import record  # with the command's other imports (above)

        storage_url, args.out = record.storage_url(args.record), args.record
    else:
        storage_url, args.out = args.storage or default_storage_url(), args.out or DEFAULT_OUT
    check_storage_url(storage_url)
    from harness.tracking import MlflowTracker  # with the command's other imports (above)

    if args.dashboard:
        return _dashboard(args, load_study(config, storage_url), storage_url)
    if args.report_only:
        study = load_study(config, storage_url)
        tracker = MlflowTracker(args.tracking_uri, args.experiment)
        return _finish(args, config, study, storage_url, tracker, errors=[])

    from harness.grid.executors import make_executor  # with the command's other imports (above)
    from harness.study.engine import run_study

    shared = join_study(config, storage_url)  # a different configuration: refused here
    with shared.lock():  # processes started together must not both create the MLflow store's tables
        tracker = MlflowTracker(args.tracking_uri, args.experiment)
    study = shared.study
    jobs = worker_count(args.jobs, config.trial_cap) if args.executor == "local" else args.jobs
    executor = make_executor(args.executor, jobs, args.ray_address)
    with progress_bar() as bar:
        rows = _Bars(bar, study, config, executor.workers)
        progress = rows if args.record is None else _Recording(rows, study, config, args.record)
        report = run_study(config, storage_url, tracker, executor, progress, stop_requested=StopFlag(),
                           shared=shared)
    return _finish(args, config, study, storage_url, tracker, report.errors)


def _dashboard(args: argparse.Namespace, study, storage_url: str) -> int:
    """Serve optuna-dashboard on the study's storage until Ctrl-C or SIGTERM; exit 0, no traceback."""
    import signal  # with the dashboard's own imports, for SIGTERM

    # startup time: only for --dashboard
    from harness.study.storage import redact
    from harness.tools.dashboard import DashboardConfig, make_dashboard, serve
    from harness.tools.ui import UiError

    config = DashboardConfig(args.host, args.port)
    try:
        server = make_dashboard(storage_url, config)
    except UiError as exc:
        raise CliError(str(exc)) from None
    from harness.study.storage import open_storage  # as handle's imports of harness.study.storage

    study_id = open_storage(storage_url).get_study_id_from_name(study.study_name)

    def ready() -> None:
        print(f"optuna-dashboard for study {study.study_name!r} in {redact(storage_url)}: "
              f"{config.study_url(study_id)}", flush=True)
        print(f"  trials: {config.study_url(study_id, 'trials')}", flush=True)
        print(f"  all studies: {config.base_url}/dashboard", flush=True)
        print("Ctrl-C stops it.", file=sys.stderr, flush=True)

    def interrupt(signum, frame) -> None:
        raise KeyboardInterrupt

    previous = {sig: signal.signal(sig, interrupt) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        serve(server, ready)
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    print("optuna-dashboard stopped.", file=sys.stderr)
    return 0


def _done(study) -> int:
    from optuna.trial import TrialState  # startup time: Optuna, not for --help

    return len(study.get_trials(deepcopy=False, states=(TrialState.COMPLETE, TrialState.PRUNED)))


class _Bars:
    """Rich progress: the study's trials, and a row per trial this process has open (its seed's episodes)."""

    def __init__(self, bar, study, config, workers: int) -> None:
        self.bar, self.study, self.config = bar, study, config
        self.trials = bar.add_task(f"trials ({workers} worker{'s' * (workers != 1)})", total=config.trial_cap,
                                   completed=_done(study), status="")
        self.rows: dict[int, tuple[int, str]] = {}
        """trial number -> its row and its params' label."""

    def trial_started(self, number, params) -> None:
        from harness.study.engine import params_label  # loaded already: handle() runs the study with it

        label = params_label(params)
        self.rows[number] = (self.bar.add_task("", total=self.config.episodes, status=label), label)
        self._seed_row(number, 0)

    def _seed_row(self, number: int, index: int) -> None:
        row, label = self.rows[number]
        self.bar.reset(row, total=self.config.episodes,
                       description=f"trial {number} seed {index + 1}/{len(self.config.seeds)}")
        self.bar.update(row, status=label)

    def episode(self, number, seed_index, train_return) -> None:
        row, label = self.rows[number]
        self.bar.update(row, advance=1, status=f"{label}  return {train_return:8.1f}")

    def seed_finished(self, number, index, value) -> None:
        if index + 1 < len(self.config.seeds):
            self._seed_row(number, index + 1)

    def trial_finished(self, number, state, value) -> None:
        row, _ = self.rows.pop(number)
        self.bar.remove_task(row)
        shown = "" if value is None else f" {value:.1f}"
        self.bar.update(self.trials, completed=_done(self.study), status=f"last: #{number} {state}{shown}")


class _Recording:
    """The progress rows, and the record folder's committed files written after every finished trial."""

    def __init__(self, rows: _Bars, study, config, folder: Path) -> None:
        self.rows, self.study, self.config, self.folder = rows, study, config, folder

    def trial_started(self, number, params) -> None:
        self.rows.trial_started(number, params)

    def episode(self, number, seed_index, train_return) -> None:
        self.rows.episode(number, seed_index, train_return)

    def seed_finished(self, number, index, value) -> None:
        self.rows.seed_finished(number, index, value)

    def trial_finished(self, number, state, value) -> None:
        from harness.study import record  # loaded already: handle() chose the storage with it

        self.rows.trial_finished(number, state, value)
        record.save(self.folder, self.study, self.config)


def _finish(args, config, study, storage_url, tracker, errors: list[str]) -> int:
    from harness.study.storage import redact  # as handle's imports
    from harness.study.tables import seed_frame, trials_frame  # pandas: for the outputs only
    from reports.sensitivity import write_outputs  # startup time: matplotlib, pandas, not for --help

    trials = trials_frame(study, config)
    seeds = seed_frame(trials, config)
    outputs = write_outputs(study, trials, seeds, config.param_names, args.out, agent=config.agent,
                            env=config.env_id, budget_steps=config.budget_steps,
                            log_params=config.log_params, discrete=config.discrete_params)
    run_id = study.user_attrs.get(f"mlflow_run_id:{tracker.uri}#{tracker.experiment}")
    if run_id:
        from harness.tracking import with_retry  # with the command's other imports (handle())

        for path in [out.path for out in outputs if out.path is not None]:
            with_retry(functools.partial(tracker.client.log_artifact, run_id, str(path), "study"), "log output")
    err = sys.stderr
    counts = trials["state"].value_counts().to_dict() if len(trials) else {}
    summary = ", ".join(f"{counts[s]} {s.lower()}" for s in ("COMPLETE", "PRUNED", "FAIL", "RUNNING", "WAITING")
                        if counts.get(s))
    print(f"study {config.name!r} in {redact(storage_url)}: {len(trials)} trial{'s' * (len(trials) != 1)} "
          f"({summary or 'none'})",
          file=err)
    complete = trials[trials["state"] == "COMPLETE"]
    if len(complete):
        from harness.study.engine import params_label  # as handle's imports of the study engine

        best = complete.loc[complete["value"].idxmax()]
        label = params_label({p: best[p] for p in config.param_names})
        print(f"best objective {best['value']:.1f} at {label} (trial {int(best['number'])})", file=err)
    for out in outputs:
        print(f"  {out.name}: {out.path}" if out.path else f"  {out.name}: {out.note}", file=err)
    again = f"ppmp study {args.file}" + "".join(f" --set {shlex.quote(s)}" for s in args.set) \
        + (f" --study-name {args.study_name}" if args.study_name else "") \
        + (f" --storage {redact(storage_url)}" if args.storage else "")
    print(f"open the study in optuna-dashboard: {again} --dashboard  (or: make dashboard)", file=err)
    print(f"MLflow: experiment {tracker.experiment!r} in {tracker.uri} (ppmp ui --tracking-uri {tracker.uri})",
          file=err)
    if errors:
        raise CliError(f"{len(errors)} trial(s) failed, no new trial claimed after the first: {errors[0]} "
                       "(its traceback.txt is on the trial's MLflow run)", status=1)
    return 0
