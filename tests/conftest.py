"""Shared fixtures: one torch thread (determinism, speed) and real stores in tmp_path."""

from __future__ import annotations

import contextlib
import io
import os
import shutil
import sqlite3
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import pytest
import torch

from harness.tracking import artifact_root, ensure_store

torch.set_num_threads(1)
os.environ.setdefault("MLFLOW_HTTP_REQUEST_MAX_RETRIES", "2")

ROOT = Path(__file__).resolve().parents[1]

#: Tiny networks keep the fast suite fast; learning quality is measured by benchmark scripts.
TINY = {"hidden": [16, 16], "batch_size": 8, "learning_starts": 8}


@pytest.fixture(scope="session")
def new_store(tmp_path_factory) -> Callable[[Path], str]:
    """``new_store(path)`` makes a real, empty SQLite MLflow store at ``path`` and returns its URI.

    Each one is a copy of a store this test worker created once with ``ensure_store``: MLflow spends
    seconds on a new store's schema migrations, in every test that starts from an empty store. The tests
    of creating a store (tests/test_store.py, the quickstart, a missing store's errors) start from none.
    """
    template = tmp_path_factory.mktemp("store-template") / "mlflow.db"
    ensure_store(f"sqlite:///{template}")
    with contextlib.closing(sqlite3.connect(template)) as conn:  # everything into the file, none in its WAL
        conn.execute("PRAGMA wal_checkpoint(TRUNCATE)")

    def make(path: Path) -> str:
        path.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(template, path)
        uri = f"sqlite:///{path}"
        # MLflow wrote the Default experiment's artifact folder beside the template; point it beside this copy
        with contextlib.closing(sqlite3.connect(path)) as conn, conn:
            conn.execute("UPDATE experiments SET artifact_location = ? WHERE experiment_id = 0",
                         (f"{artifact_root(uri)}/0",))
        return uri

    return make


@pytest.fixture
def store(tmp_path: Path, new_store) -> str:
    """A real, empty SQLite MLflow store in tmp_path (``new_store``)."""
    return new_store(tmp_path / "mlflow.db")


def run_cli(*args: str, cwd: Path | None = None, env: dict | None = None,
            timeout: float = 240) -> subprocess.CompletedProcess:
    """The real ``ppmp`` console entry point in a subprocess."""
    full_env = {**os.environ, **(env or {})}
    return subprocess.run([sys.executable, "-m", "ppmp.cli", *args], cwd=cwd or ROOT, env=full_env,
                          capture_output=True, text=True, timeout=timeout)


def run_main(*args: str, cwd: Path | None = None, env: dict | None = None) -> subprocess.CompletedProcess:
    """``ppmp`` in this process (``ppmp.cli.main``, argparse's exit included), as ``run_cli`` reports it.

    For the error paths, which end before any work: a new interpreter spends seconds importing torch
    and mlflow for a one-line message. ``run_cli`` keeps the console entry point itself under test.
    """
    from ppmp.cli import main

    out, err = io.StringIO(), io.StringIO()
    saved = dict(os.environ)
    os.environ.update(env or {})
    try:
        with contextlib.chdir(cwd or ROOT), contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            try:
                code = main(list(args))
            except SystemExit as exc:  # argparse's usage errors
                code = exc.code if isinstance(exc.code, int) else 1
    finally:
        os.environ.clear()
        os.environ.update(saved)
    return subprocess.CompletedProcess(["ppmp", *args], code, out.getvalue(), err.getvalue())


@pytest.fixture(autouse=True)
def _reset_mlflow_uri():
    """Tests that use mlflow's fluent API set its global URI; reset it after each test."""
    yield
    import mlflow

    mlflow.set_tracking_uri(None)


@pytest.fixture(scope="module")
def browser():
    """Headless Chromium for the web-page tests (tests.browser); required under CI, else skipped without it."""
    from tests.browser import Chromium, require

    require()
    with Chromium(width=1400, height=900) as b:
        yield b


@pytest.fixture(scope="module")
def screenshots(tmp_path_factory) -> Path:
    """Where the web-page tests save screenshots: $PPMP_UI_SCREENSHOTS (to refresh docs/), else a tmp folder."""
    target = os.environ.get("PPMP_UI_SCREENSHOTS")
    return Path(target) if target else tmp_path_factory.mktemp("screenshots")
