"""Pieces shared by the subcommands: one-line argument errors, store options, progress bars."""

from __future__ import annotations

import argparse
import signal
import sys
from typing import NoReturn

from harness.threads import one_torch_thread as one_torch_thread  # re-exported for the subcommands


class CliError(Exception):
    """A user-fixable problem; printed as one line, exit ``status``."""

    def __init__(self, message: str, status: int = 2) -> None:
        super().__init__(message)
        self.status = status


class OneLineParser(argparse.ArgumentParser):
    """argparse, but a bad argument is one line (no usage dump) and exit 2."""

    def error(self, message: str) -> NoReturn:
        print(f"{self.prog}: error: {message} (see {self.prog} --help)", file=sys.stderr)
        sys.exit(2)


def add_store_options(p: argparse.ArgumentParser, experiment: str | None) -> None:
    """--experiment (unless ``experiment`` is None: commands that read the whole store) and --tracking-uri."""
    if experiment is not None:
        p.add_argument("--experiment", default=experiment, help=f"MLflow experiment (default: {experiment})")
    p.add_argument("--tracking-uri", default=None,
                   help="MLflow tracking URI (default: $MLFLOW_TRACKING_URI, else sqlite:///./mlflow.db)")


def check_compute(device: str, precision: str) -> None:
    """A one-line CliError where this machine cannot compute on ``device`` in ``precision``."""
    from agents.compute import capability_error  # startup time: torch (the agents package loads it)

    error = capability_error(device, precision)
    if error is not None:
        raise CliError(error)


def existing_store(tracking_uri: str | None, hint: str) -> str:
    """``harness.tracking.existing_store``, its error a one-line CliError (commands that read runs)."""
    from harness.tracking import TrackingError  # startup time: MLflow loads with it
    from harness.tracking import existing_store as store

    try:
        return store(tracking_uri, hint)
    except TrackingError as exc:
        raise CliError(str(exc)) from None


def bounded(cast: type, low: float | None, high: float | None, expected: str):
    """An argparse type: ``cast(text)`` within [low, high], else "expected <expected>, got ..."."""

    def convert(text: str):
        try:
            value = cast(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected {expected}, got {text!r}") from None
        if (low is not None and value < low) or (high is not None and value > high):
            raise argparse.ArgumentTypeError(f"expected {expected}, got {value}")
        return value

    return convert


positive_int = bounded(int, 1, None, "a positive integer")
port_number = bounded(int, 1, 65535, "a port number in 1-65535")


def progress_bar(transient: bool = False):
    # startup time: every command's --help imports this module, and no rich
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TextColumn,
        TimeElapsedColumn,
        TimeRemainingColumn,
    )

    return Progress(TextColumn("[bold]{task.description}"), BarColumn(), MofNCompleteColumn(),
                    TimeElapsedColumn(), TextColumn("eta"), TimeRemainingColumn(),
                    TextColumn("{task.fields[status]}"), transient=transient,
                    console=_stderr_console())


def _stderr_console():
    from rich.console import Console  # startup time: as progress_bar()

    return Console(stderr=True)


class StopFlag:
    """Ctrl-C or a polite `kill` asks a grid or a study to stop at its next safe point (never inside a store
    write): open cells and trials end KILLED and their parent runs say so. A second Ctrl-C interrupts at once."""

    def __init__(self) -> None:
        self.requested = False
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, self._handle)

    def _handle(self, signum, frame) -> None:
        if self.requested:
            raise KeyboardInterrupt
        self.requested = True

    def __call__(self) -> bool:
        return self.requested
