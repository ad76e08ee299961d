"""MLflow runs -> one tidy DataFrame: one row per (run, episode).

``search_runs`` only holds each metric's last value, so the per-episode
curves come from ``MlflowClient.get_metric_history``, one call per run and
metric, spread over a thread pool (the calls are I/O: a SQLite query or an
HTTP request each). The result is cached as parquet, keyed by the set of run
ids and their end times, so a second report on the same runs reads one file.

Which runs count: training runs (they carry the tracking schema's ``agent``,
``env`` and ``seed`` tags; parent grid runs and report runs do not) that are
FINISHED. Where a cell (``cell_key``) was run more than once, the newest
finished run stands for it.
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import re
import tempfile
import threading
import time
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import yaml

from harness import names as N
from harness.tracking import get_client, search_all_runs, with_retry

log = logging.getLogger(__name__)

#: Per-episode metric (the loop's name) -> DataFrame column.
METRICS: dict[str, str] = {
    N.TRAIN_RETURN: "train_return",
    N.EVAL_RETURN: "eval_return",
    N.FEEDBACK_RATE: "feedback_rate",
    N.FEEDBACK_COUNT: "feedback_count",
    N.FEEDBACK_CUMULATIVE: "feedback_cumulative",
    N.FEEDBACK_ERRORS: "feedback_errors",
    N.ENV_STEPS: "env_steps",
    N.EPISODE_LENGTH: "episode_length",
    N.DEPLOYED_RETURN: "deployed_return",
    N.ACTOR_SATURATED: "actor_saturated",
    N.ACTOR_PRE_TANH_MAX: "actor_pre_tanh_max",
    N.ACTOR_SHARE: "actor_share",
    N.SELECTOR_COLLAPSED: "selector_collapsed",
}
#: Per-episode metrics that some runs lack (runs made before them; D-COACH has no critic, DDPG no Selector):
#: NaN in those runs' rows, which are kept.
LATER_METRICS = ("deployed_return", "actor_saturated", "actor_pre_tanh_max", "actor_share", "selector_collapsed")
#: The metric logged at every episode (it defines which episodes a run has).
EPISODE_METRIC = N.TRAIN_RETURN
#: Run-level columns, repeated on each of the run's rows.
RUN_COLUMNS = ["run_id", "parent_run_id", "agent", "env", "error_rate", "seed", "teacher", "cell_key",
               "participant", "variant", "teacher_model", "teacher_model_params", "episodes_planned",
               "max_episode_steps"]
#: Per-episode counts: integers wherever every episode has one.
COUNT_COLUMNS = ("feedback_count", "feedback_cumulative", "feedback_errors", "env_steps", "episode_length")
#: Bump when the frame's layout changes, so that old cache files are not read.
SCHEMA_VERSION = 4
#: The ``teacher_model`` of runs without the tag (every run before teacher models existed).
NO_MODEL = "none"
_MODEL_PARAM = N.PARAM_TEACHER_MODEL
#: The ``variant`` of runs without the tag (the ablation's baseline; every run before the ablation).
DEFAULT_VARIANT = "default"
#: The tags that make a run a training run.
REQUIRED_TAGS = (N.AGENT, N.ENV, N.SEED)


class ReportDataError(ValueError):
    """The runs cannot be turned into a frame; the message says which and what was expected."""


@dataclass(frozen=True)
class RunRecord:
    """What a training run contributes besides its metric histories."""

    run_id: str
    tags: dict[str, str]
    params: dict[str, str]
    status: str
    end_time: int | None
    start_time: int | None = None

    @classmethod
    def of(cls, run) -> RunRecord:
        """An MLflow run's record (``mlflow.entities.Run``)."""
        info = run.info
        return cls(info.run_id, dict(run.data.tags), dict(run.data.params), info.status, info.end_time,
                   info.start_time)

    def row(self) -> dict[str, Any]:
        t, p = self.tags, self.params
        return {
            "run_id": self.run_id,
            "parent_run_id": t.get(N.PARENT_RUN_ID, ""),
            "agent": t[N.AGENT],
            "env": t[N.ENV],
            "error_rate": float(t.get(N.ERROR_RATE, "0") or 0.0),
            "seed": int(t[N.SEED]),
            "teacher": t.get(N.TEACHER, ""),
            "cell_key": t.get(N.CELL_KEY, ""),
            "participant": t.get(N.PARTICIPANT, ""),
            "variant": t.get(N.VARIANT, "") or DEFAULT_VARIANT,
            "teacher_model": t.get(N.TEACHER_MODEL, "") or NO_MODEL,
            "teacher_model_params": model_params(p),
            "episodes_planned": _planned_episodes(t, p),
            "max_episode_steps": int(p[N.PARAM_MAX_EPISODE_STEPS]) if p.get(N.PARAM_MAX_EPISODE_STEPS, "").isdigit()
            else -1,
        }


def model_params(params: dict[str, str]) -> str:
    """The teacher-model settings among a run's params, ``delay.k_max=8,delay.k_min=8`` ("" without a model)."""
    items = sorted((k[len(_MODEL_PARAM):], v) for k, v in params.items() if k.startswith(_MODEL_PARAM))
    return ",".join(f"{k}={v}" for k, v in items)


def _planned_episodes(tags: dict[str, str], params: dict[str, str]) -> int:
    """The episodes a finished run must have: a session ended early on purpose says how many it did."""
    for value in (tags.get(N.EPISODES_FINISHED, ""), params.get(N.PARAM_EPISODES, "")):
        if value.isdigit():
            return int(value)
    return -1


@dataclass
class Selection:
    """The runs chosen from an experiment, and what was left out and why."""

    experiment: str
    experiment_id: str
    runs: list[RunRecord]
    skipped: dict[str, int] = field(default_factory=dict)
    """Reason -> number of runs left out (not finished, superseded by a newer run of the cell, ...)."""

    def key(self) -> str:
        """Cache key: the run ids with their end times (a rerun cell changes it) and the schema."""
        ident = sorted((r.run_id, r.end_time or 0) for r in self.runs)
        blob = json.dumps([SCHEMA_VERSION, sorted(METRICS), ident])
        return hashlib.sha256(blob.encode()).hexdigest()[:20]


@dataclass
class RunFrame:
    """The tidy frame and how it came to be."""

    frame: pd.DataFrame
    selection: Selection
    from_cache: bool
    fetch_seconds: float
    dropped: dict[str, str] = field(default_factory=dict)
    """run id -> why the run was dropped after its metrics were read (missing episodes, ...)."""


# -- choosing runs ---------------------------------------------------------------------------------

def experiment_names(client) -> list[str]:
    return sorted(e.name for e in client.search_experiments())


def get_experiment(client, name: str, uri: str):
    exp = with_retry(lambda: client.get_experiment_by_name(name), "get experiment")
    if exp is None or exp.lifecycle_stage == "deleted":
        known = ", ".join(experiment_names(client)) or "none"
        raise ReportDataError(f"experiment {name!r} does not exist in {uri} (experiments there: {known})")
    return exp


def is_training_run(run) -> bool:
    """Carries the run tags and is no report, study or trial run (``run_kind`` also reads the old
    ``kind`` tag, so studies stored before ``ppmp.kind`` read the same)."""
    tags = run.data.tags
    return all(t in tags for t in REQUIRED_TAGS) and N.run_kind(tags) not in N.NOT_TRAINING_KINDS


def select_runs(client, experiment: str, uri: str,
                where: Callable[[dict[str, str]], bool] | None = None, dedupe: bool = True) -> Selection:
    """The experiment's finished training runs, newest per cell; ``where`` filters on tags.

    ``dedupe=False`` keeps every run (human sessions repeat a cell on purpose).
    """
    exp = get_experiment(client, experiment, uri)
    skipped: dict[str, int] = {}

    def skip(reason: str) -> None:
        skipped[reason] = skipped.get(reason, 0) + 1

    by_cell: dict[str, RunRecord] = {}
    for run in search_all_runs(client, exp.experiment_id):
        if not is_training_run(run):
            continue
        if where is not None and not where(run.data.tags):
            continue
        if run.info.status != "FINISHED":
            skip(f"status {run.info.status}")
            continue
        rec = RunRecord.of(run)
        try:
            rec.row()
        except ValueError:  # e.g. a hand-made run tagged seed=abc
            skip("tags seed or error_rate that are not numbers")
            continue
        key = rec.tags.get(N.CELL_KEY) if dedupe else None
        # A variant changes the config (so the cell_key) anyway; keying on it too keeps hand-tagged runs apart.
        key = f"{key}|{rec.row()['variant']}" if key else rec.run_id
        old = by_cell.get(key)
        if old is not None:
            skip("superseded by a newer run of the same cell")
            if (old.end_time or 0) >= (rec.end_time or 0):
                continue
        by_cell[key] = rec
    runs = sorted(by_cell.values(), key=lambda r: (r.tags[N.ENV], r.tags[N.AGENT], r.tags.get(N.ERROR_RATE, ""),
                                                   int(r.tags[N.SEED]), r.run_id))
    return Selection(experiment, exp.experiment_id, runs, skipped)


# -- reading metric histories ----------------------------------------------------------------------

def fetch_histories(client, run_ids: Sequence[str], keys: Sequence[str] = tuple(METRICS),
                    workers: int = 8, on_done: Callable[[], None] | None = None) -> pd.DataFrame:
    """Long frame (run_id, key, step, value, timestamp) of every history, ``workers`` calls at a time."""
    def one(job: tuple[str, str]) -> list[tuple[str, str, int, float, int]]:
        run_id, key = job
        hist = with_retry(lambda: client.get_metric_history(run_id, key), "metric history")
        if on_done is not None:
            on_done()
        return [(run_id, key, int(m.step), float(m.value), int(m.timestamp)) for m in hist]

    jobs = [(r, k) for r in run_ids for k in keys]
    if workers <= 1:
        parts = [one(j) for j in jobs]
    else:
        with ThreadPoolExecutor(max_workers=workers) as pool:
            parts = list(pool.map(one, jobs))
    rows = [row for part in parts for row in part]
    return pd.DataFrame(rows, columns=["run_id", "key", "step", "value", "timestamp"])


def tidy(runs: Sequence[RunRecord], long: pd.DataFrame) -> tuple[pd.DataFrame, dict[str, str]]:
    """One row per (run, episode); runs whose episodes are incomplete are dropped (and said why)."""
    dropped: dict[str, str] = {}
    long = long.sort_values(["run_id", "key", "step", "timestamp"]).drop_duplicates(
        ["run_id", "key", "step"], keep="last")
    wide = long.pivot(index=["run_id", "step"], columns="key", values="value")
    wide = wide.reindex(columns=list(METRICS)).rename(columns=METRICS)
    frames = []
    present = set(wide.index.get_level_values(0))
    for rec in runs:
        meta = rec.row()
        if rec.run_id not in present:
            dropped[rec.run_id] = "no per-episode metrics"
            continue
        part = wide.loc[rec.run_id]
        episodes = part.index[part["train_return"].notna()]
        n = meta["episodes_planned"] if meta["episodes_planned"] > 0 else int(episodes.max())
        expected = pd.RangeIndex(1, n + 1)
        missing = expected.difference(episodes)
        if len(missing):
            dropped[rec.run_id] = (f"{len(missing)} of {n} episodes have no {EPISODE_METRIC} "
                                   f"(first missing: {int(missing[0])})")
            continue
        part = part.reindex(expected).rename_axis("episode").reset_index()
        for col, value in meta.items():
            part[col] = value
        frames.append(part)
    columns = RUN_COLUMNS + ["episode"] + list(METRICS.values())
    if not frames:
        return pd.DataFrame(columns=columns), dropped
    frame = pd.concat(frames, ignore_index=True)[columns]
    frame.columns.name = None
    for col in COUNT_COLUMNS:
        if frame[col].notna().all():
            frame[col] = frame[col].astype(np.int64)
    frame["episode"] = frame["episode"].astype(np.int64)
    return frame, dropped


# -- the cache -------------------------------------------------------------------------------------

def _cache_file(cache_dir: Path, selection: Selection) -> Path:
    safe = re.sub(r"[^A-Za-z0-9_.-]+", "_", selection.experiment) or "experiment"
    return cache_dir / f"{safe}-{selection.key()}.parquet"


def _write_cache(path: Path, frame: pd.DataFrame, dropped: dict[str, str]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    stem = path.name.rsplit("-", 1)[0]
    for old in path.parent.glob(f"{stem}-*.parquet"):  # one cache file per experiment is enough
        if old != path and re.fullmatch(rf"{re.escape(stem)}-[0-9a-f]{{20}}\.parquet", old.name):
            old.unlink(missing_ok=True)
    tmp = path.with_suffix(f".tmp{os.getpid()}")
    frame.attrs = {"dropped": json.dumps(dropped)}
    frame.to_parquet(tmp, index=False)
    tmp.replace(path)  # atomic: a concurrent report never reads half a file


def _read_cache(path: Path) -> tuple[pd.DataFrame, dict[str, str]] | None:
    if not path.is_file():
        return None
    try:
        frame = pd.read_parquet(path)
    except Exception as exc:  # a damaged cache is rebuilt, never trusted
        log.warning("ignoring unreadable cache %s: %s", path, exc)
        return None
    dropped = json.loads(frame.attrs.get("dropped", "{}")) if frame.attrs else {}
    return frame, dropped


# -- the entry point -------------------------------------------------------------------------------

def load_frame(uri: str, experiment: str, cache_dir: Path | None = None, workers: int = 8,
               where: Callable[[dict[str, str]], bool] | None = None,
               progress: Callable[[int, int], None] | None = None, dedupe: bool = True) -> RunFrame:
    """The experiment's finished training runs as a tidy frame (cached under ``cache_dir``).

    ``progress(done, total)`` is called as metric histories arrive.
    """
    client = get_client(uri)
    selection = select_runs(client, experiment, uri, where, dedupe)
    path = _cache_file(cache_dir, selection) if cache_dir is not None else None
    if path is not None and (hit := _read_cache(path)) is not None:
        log.info("read %d rows from cache %s", len(hit[0]), path)
        return RunFrame(hit[0], selection, True, 0.0, hit[1])
    total = len(selection.runs) * len(METRICS)
    done = 0
    lock = threading.Lock()

    def tick() -> None:
        nonlocal done
        with lock:
            done += 1
            if progress is not None:
                progress(done, total)

    start = time.perf_counter()
    long = fetch_histories(client, [r.run_id for r in selection.runs], workers=workers, on_done=tick)
    frame, dropped = tidy(selection.runs, long)
    seconds = time.perf_counter() - start
    log.info("read %d runs' histories in %.2fs", len(selection.runs), seconds)
    if path is not None and selection.runs:
        _write_cache(path, frame, dropped)
    return RunFrame(frame, selection, False, seconds, dropped)


def run_configs(uri: str, run_ids: Sequence[str], workers: int = 8) -> dict[str, dict[str, Any]]:
    """Each run's resolved settings (its ``config.yaml`` artifact); runs without one are left out."""
    client = get_client(uri)
    os.environ.setdefault("MLFLOW_ENABLE_ARTIFACTS_PROGRESS_BAR", "false")

    def one(run_id: str) -> tuple[str, dict[str, Any] | None]:
        with tempfile.TemporaryDirectory() as tmp:
            try:
                path = client.download_artifacts(run_id, "config.yaml", tmp)
            except Exception as exc:  # a run without the artifact (or a store hiccup): no config
                log.info("run %s: no config.yaml (%s)", run_id, exc)
                return run_id, None
            return run_id, yaml.safe_load(Path(path).read_text())

    with ThreadPoolExecutor(max_workers=max(1, workers)) as pool:
        pairs = list(pool.map(one, run_ids))
    return {run_id: config for run_id, config in pairs if config is not None}


def load_runs(uri: str, experiment: str, run_ids: Sequence[str], workers: int = 8) -> RunFrame:
    """These finished training runs of ``experiment`` as a tidy frame (no cache): a grid's cells as they end."""
    client = get_client(uri)
    exp = get_experiment(client, experiment, uri)
    runs = [RunRecord.of(with_retry(partial(client.get_run, run_id), "get run")) for run_id in run_ids]
    frame, dropped = tidy(runs, fetch_histories(client, list(run_ids), workers=workers))
    return RunFrame(frame, Selection(experiment, exp.experiment_id, runs), False, 0.0, dropped)


# -- the other experiment: the human sessions ------------------------------------------------------

def load_human(uri: str, experiment: str = "human", cache_dir: Path | None = None,
               workers: int = 8) -> pd.DataFrame | None:
    """The human sessions as a tidy frame; None when there are none.

    Schema (harness/human/teach.py): runs tagged teacher=human and participant, phase
    ``recorded``; a session the participant ended early is FINISHED with the
    tag episodes_finished. Replays of a session (tag replay_of) are not sessions.
    """
    client = get_client(uri)
    exp = client.get_experiment_by_name(experiment)
    if exp is None or exp.lifecycle_stage == "deleted":
        return None
    def is_session(tags: dict[str, str]) -> bool:
        return (tags.get(N.TEACHER) == "human" and not tags.get(N.REPLAY_OF)
                and tags.get(N.PHASE, "recorded") == "recorded")

    loaded = load_frame(uri, experiment, cache_dir, workers, where=is_session, dedupe=False)
    return loaded.frame if len(loaded.frame) else None
