"""A study kept in a record folder, resumable from that folder alone (``ppmp study FILE --record DIR``), as a
grid resumes from its ``--record`` folder.

The live storage is ``DIR/optuna-live.db``, which every heartbeat writes, so it is not the file to commit: a
copy taken mid-write would be torn. After every finished trial ``save`` writes a consistent copy,
``DIR/optuna.db`` (SQLite's online backup), and ``DIR/trials.csv``. On a machine that has only the committed
folder, ``storage_url`` restores the live storage from the copy; the trials the copy holds as RUNNING (open when
it was taken) go stale there and their grid points are run again, as a killed worker's are
(harness/study/storage.py).
"""

from __future__ import annotations

import os
import sqlite3
from contextlib import closing
from pathlib import Path

from harness.study.config import StudyConfig
from harness.study.tables import trials_frame

LIVE, SNAPSHOT, TRIALS = "optuna-live.db", "optuna.db", "trials.csv"


def copy_database(src: Path, dst: Path) -> None:
    """A consistent copy of the SQLite database ``src`` at ``dst``, replacing it in one step."""
    tmp = dst.with_name(f".{dst.name}.{os.getpid()}.tmp")
    with closing(sqlite3.connect(src)) as source, closing(sqlite3.connect(tmp)) as target:
        source.backup(target)
    os.replace(tmp, dst)


def storage_url(record: Path) -> str:
    """The live storage of the study kept in ``record`` (made, or restored from its committed copy)."""
    record.mkdir(parents=True, exist_ok=True)
    live = record / LIVE
    if not live.exists() and (record / SNAPSHOT).is_file():
        copy_database(record / SNAPSHOT, live)
    return f"sqlite:///{live.resolve()}"


def save(record: Path, study, config: StudyConfig) -> None:
    """The folder's committed files after a trial finished: the storage's copy and the trials table."""
    copy_database(record / LIVE, record / SNAPSHOT)
    table = record / TRIALS
    tmp = table.with_name(f".{table.name}.{os.getpid()}.tmp")
    trials_frame(study, config).to_csv(tmp, index=False)
    os.replace(tmp, table)
