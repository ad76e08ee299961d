"""``ppmp ui``: serve the MLflow UI on the project's store until Ctrl-C."""

from __future__ import annotations

import argparse
import shutil
import signal
import sys
import tempfile
from pathlib import Path

from ppmp.cli.commands import COMMANDS
from ppmp.cli.common import CliError, add_store_options, port_number


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("ui", help=COMMANDS["ui"].help,
                       description="Serve the MLflow UI (a full `mlflow server`) on the store that ppmp run, "
                                   "grid, study and the reports use, print its URLs, and stop cleanly on Ctrl-C.")
    p.add_argument("--host", default="127.0.0.1", help="interface to listen on (default: 127.0.0.1)")
    p.add_argument("--port", type=port_number, default=5000, help="port to listen on (default: 5000)")
    p.add_argument("--workers", type=int, default=1, help=argparse.SUPPRESS)
    p.add_argument("--ready-timeout", type=float, default=120.0, help=argparse.SUPPRESS)
    add_store_options(p, None)
    p.set_defaults(handler=handle)


def handle(args: argparse.Namespace) -> int:
    from rich.console import Console  # startup time: `ppmp ui --help` loads no rich

    # with the command's other imports
    from harness.tools.ui import UiConfig, UiError, UiServer, check_port, check_store, list_experiments, share_runs_view
    from harness.tracking import resolve_tracking_uri

    config = UiConfig(tracking_uri=resolve_tracking_uri(args.tracking_uri), host=args.host, port=args.port,
                      workers=args.workers)
    try:
        check_store(config.tracking_uri)
        check_port(config.host, config.port)
    except UiError as exc:
        raise CliError(str(exc)) from None

    err = Console(stderr=True)
    log_dir = Path(tempfile.mkdtemp(prefix="ppmp-ui-"))
    server = UiServer(config, log_dir / "mlflow-server.log")
    # Ctrl-C stops it even where SIGINT came in ignored (a background job of a script), and SIGTERM
    # (kill, systemd, a test) takes the same way out.
    previous = {sig: signal.signal(sig, _raise_interrupt) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        server.start()  # before the spinner's thread exists: the child runs a hook between fork and exec
        with err.status(f"starting the MLflow UI on {config.tracking_uri} ..."):
            server.wait_ready(args.ready_timeout)
        experiments = list_experiments(config)
        share_runs_view(config, experiments)
        _print_urls(config, experiments)
        err.print(f"[dim]server log: {server.log_path}[/dim]\nCtrl-C stops it.")
        status = server.wait()
        raise CliError(f"mlflow server exited with status {status}: {server.last_log_line()} "
                       f"(log: {server.log_path})")
    except UiError as exc:
        raise CliError(str(exc)) from None
    except KeyboardInterrupt:
        pass
    finally:
        for sig in previous:  # a second Ctrl-C must not cut the shutdown short
            signal.signal(sig, signal.SIG_IGN)
        server.stop()
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    shutil.rmtree(log_dir, ignore_errors=True)  # kept above, where something went wrong
    err.print("MLflow UI stopped.")
    return 0


def _raise_interrupt(signum, frame) -> None:
    raise KeyboardInterrupt


def _print_urls(config, experiments: list[dict]) -> None:
    """The URLs on stdout (one per line, flushed: scripts and tests read them)."""
    out = sys.stdout
    print(f"MLflow UI for {config.tracking_uri}: {config.url()}", file=out)
    shown = experiments  # "Default" too: ppmp run logs there (harness.tracking.DEFAULT_EXPERIMENT)
    width = max((len(e["name"]) for e in shown), default=0)
    for exp in shown[:20]:
        print(f"  {exp['name']:<{width}}  {config.url(exp['experiment_id'], view=True)}", file=out)
    if len(shown) > 20:
        print(f"  ... and {len(shown) - 20} more experiments on the home page", file=out)
    out.flush()
