"""A results record: an experiment's tidy per-episode frame and its provenance, as committed files.

``ppmp report --record`` writes, beside the report's figures and summary.md:

- ``episodes.csv.gz``: the frame ``reports.data`` builds, one row per (run, episode), columns
  ``RECORD_COLUMNS``; floats written in full (repr) precision, so reading it back gives the same
  numbers bit for bit and ``ppmp report --from`` the same summary;
- ``provenance.json``: which code, libraries and machine made the runs (the runs' ``ppmp.*`` tags),
  the grids that ran them (file, command, executor, wall time) and the per-run commit.

``ppmp report --from RECORD`` reads them back (no MLflow needed); several records and experiments
combine into one report (``combine``), so a user's own runs overlay the committed ones.
"""

from __future__ import annotations

import gzip
import io
import json
import os
import time
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from harness import names as N
from harness import provenance as P
from harness.tracking import with_retry
from reports.data import (
    COUNT_COLUMNS,
    LATER_METRICS,
    METRICS,
    NO_MODEL,
    RUN_COLUMNS,
    ReportDataError,
    RunFrame,
    RunRecord,
    Selection,
    run_configs,
)

TABLE = "episodes.csv.gz"
PROVENANCE = "provenance.json"
CONFIGS = "configs.json.gz"
"""Each run's resolved settings (its config.yaml), by run id: what ``ppmp record verify`` reruns."""
FORMAT = 1
"""Version of the record's layout (``provenance.json``'s ``format``)."""

RECORD_COLUMNS: list[str] = RUN_COLUMNS + ["episode"] + list(METRICS.values())
INT_COLUMNS = ("seed", "episodes_planned", "max_episode_steps", "episode")
STRING_COLUMNS = tuple(c for c in RUN_COLUMNS if c not in INT_COLUMNS + ("error_rate",))
#: Columns added to the frame after records were first written, with the value they mean in an older
#: record (one made before teacher models existed has no model): such a record still reads.
LATER_COLUMNS: dict[str, Any] = {"teacher_model": NO_MODEL, "teacher_model_params": "",
                                 **{c: np.nan for c in LATER_METRICS}}
#: Provenance tags kept per run (the rest are the same for a grid's runs and kept once).
PER_RUN_TAGS = (P.GIT_COMMIT, P.GIT_DIRTY, P.HOST)


@dataclass(frozen=True)
class Grid:
    """A grid parent run: what ran the record's cells."""

    grid_file: str
    command: str
    executor: str
    workers: str
    wall_seconds: float | None
    started: str
    ended: str


def _iso(ms: int | None) -> str:
    return time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime(ms / 1000)) if ms else ""


def grids_of(client, experiment_id: str, parent_ids: set[str]) -> list[Grid]:
    """The grid parent runs among ``parent_ids`` (runs made by ``ppmp run`` have none)."""
    out = []
    for run_id in sorted(p for p in parent_ids if p):
        run = with_retry(partial(client.get_run, run_id), "get run")
        tags, metrics = run.data.tags, run.data.metrics
        if N.GRID_FILE not in tags:
            continue
        command = tags.get(N.GRID_COMMAND) or (f"ppmp grid {tags[N.GRID_FILE]} -j {tags.get(N.WORKERS, '?')} "
                                               f"(reconstructed: the grid predates the {N.GRID_COMMAND} tag)")
        out.append(Grid(tags[N.GRID_FILE], command, tags.get(N.EXECUTOR, ""), tags.get(N.WORKERS, ""),
                        metrics.get(N.GRID_WALL_SECONDS), _iso(run.info.start_time), _iso(run.info.end_time)))
    return out


def provenance(loaded: RunFrame, grids: Sequence[Grid], store: str) -> dict[str, Any]:
    """provenance.json's content for the runs of ``loaded`` (JSON-ready)."""
    runs = loaded.selection.runs
    kept = set(loaded.frame["run_id"])
    runs = [r for r in runs if r.run_id in kept]

    def common(tag: str) -> dict[str, int]:
        return dict(Counter(r.tags.get(tag, P.NOT_A_CHECKOUT if tag == P.GIT_COMMIT else "not recorded")
                            for r in runs).most_common())

    versions = {lib: common(P.VERSION + lib) for lib in P.LIBRARIES}
    seconds = [(r.end_time - r.start_time) / 1000 for r in runs if r.end_time and r.start_time]
    walls = [g.wall_seconds for g in grids if g.wall_seconds is not None]
    return {
        "format": FORMAT,
        "experiment": loaded.selection.experiment,
        "store": store,
        "runs": len(runs),
        "episodes": int(len(loaded.frame)),
        "env_steps": int(loaded.frame.groupby("run_id")["env_steps"].max().sum()),
        "git_commits": common(P.GIT_COMMIT),
        "git_dirty_runs": sum(r.tags.get(P.GIT_DIRTY) == "true" for r in runs),
        "versions": {lib: (next(iter(v)) if len(v) == 1 else v) for lib, v in versions.items()},
        "python": common(P.PYTHON),
        "cpu": common(P.CPU),
        "hosts": common(P.HOST),
        "grids": [g.__dict__ for g in grids],
        "wall_seconds": round(sum(walls), 1) if walls else None,
        "run_seconds": round(sum(seconds), 1),
        "written": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        "run_tags": {r.run_id: {**{t: r.tags[t] for t in PER_RUN_TAGS if t in r.tags},
                                "start_time": r.start_time, "end_time": r.end_time} for r in runs},
    }


def write_record(out: Path, loaded: RunFrame, grids: Sequence[Grid], store: str) -> list[Path]:
    """episodes.csv.gz (byte-stable for the same runs: gzip mtime 0), provenance.json and configs.json.gz
    in ``out``."""
    out.mkdir(parents=True, exist_ok=True)
    table, prov = out / TABLE, out / PROVENANCE
    _replace(table, _table_bytes(loaded.frame))
    _replace(prov, _provenance_bytes(provenance(loaded, grids, store)))
    _replace(out / CONFIGS, _gzipped(json.dumps(run_configs(store, sorted(set(loaded.frame["run_id"]))),
                                                 sort_keys=True) + "\n"))
    return [table, prov, out / CONFIGS]


def _gzipped(text: str) -> bytes:
    """``text`` gzipped with mtime 0 and no file name, so the same text gives the same bytes."""
    buf = io.BytesIO()
    with gzip.GzipFile(fileobj=buf, mode="wb", mtime=0) as f:
        f.write(text.encode())
    return buf.getvalue()


def _provenance_bytes(prov: dict[str, Any]) -> bytes:
    return (json.dumps(prov, indent=1, sort_keys=False) + "\n").encode()


def read_configs(out: Path) -> dict[str, Any]:
    """The record's per-run resolved settings ({} for a record made before it kept them)."""
    path = out / CONFIGS
    if not path.is_file():
        return {}
    try:
        with gzip.open(path, "rt") as f:
            return json.load(f)
    except (OSError, ValueError, EOFError) as exc:
        raise ReportDataError(f"{path}: not the configs a record keeps ({type(exc).__name__})") from None


def _replace(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically: a temporary file beside it, flushed, then renamed over it
    (a kill at any moment leaves the old file or the new one, never part of either)."""
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    with open(tmp, "wb") as f:
        f.write(data)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def _table_bytes(frame: pd.DataFrame) -> bytes:
    frame = frame[RECORD_COLUMNS].sort_values(["env", "agent", "error_rate", "seed", "run_id", "episode"])
    return _gzipped(frame.to_csv(index=False, lineterminator="\n"))


def recorded_keys(out: Path) -> set[str]:
    """The cell keys whose runs the record at ``out`` holds (none when there is no record yet)."""
    if not (out / TABLE).is_file():
        return set()
    return set(read_record(out).frame["cell_key"]) - {""}


def _merged_counts(old: Any, new: Any) -> Any:
    """Two provenance counts (``{value: runs}``, or a single value standing for all runs) as one."""
    if old == new or not old:
        return new
    if not new:  # nothing new to count (a provenance refresh without new runs)
        return old
    counts: Counter[str] = Counter()
    for part in (old, new):
        if isinstance(part, dict):
            counts.update(part)
        elif part is not None:
            counts[str(part)] += 0  # a single value whose run count is not kept: still named
    return dict(counts.most_common())


def append_record(out: Path, loaded: RunFrame, grids: Sequence[Grid], store: str) -> list[Path]:
    """Add ``loaded``'s runs to the record at ``out`` (made if missing); runs it already holds stay as they are.

    Each file is replaced atomically (``_replace``); provenance.json goes first, so a kill between the two
    leaves a table without the new runs (they run again) beside a provenance that names them, which
    nothing reads as holding them. The table is what says which cells are recorded.
    """
    out.mkdir(parents=True, exist_ok=True)
    table, prov_file = out / TABLE, out / PROVENANCE
    old = read_record(out) if table.is_file() else None
    new_frame = loaded.frame if old is None else loaded.frame[~loaded.frame["run_id"].isin(set(old.frame["run_id"]))]
    frame = new_frame if old is None else pd.concat([old.frame, new_frame], ignore_index=True)
    prov = provenance(loaded, grids, store)
    if old is not None and old.provenance:
        prov = _merged_provenance(old.provenance, prov, frame)
    _replace(prov_file, _provenance_bytes(prov))
    if len(new_frame):
        configs = {**read_configs(out), **run_configs(store, sorted(set(new_frame["run_id"])))}
        _replace(out / CONFIGS, _gzipped(json.dumps(configs, sort_keys=True) + "\n"))
    _replace(table, _table_bytes(frame))
    return [table, prov_file, out / CONFIGS]


def _merged_provenance(old: dict[str, Any], new: dict[str, Any], frame: pd.DataFrame) -> dict[str, Any]:
    """provenance.json of a record that grew: the runs of both, the grids of both (each once)."""
    kept = set(frame["run_id"])
    run_tags = {r: t for r, t in {**old.get("run_tags", {}), **new["run_tags"]}.items() if r in kept}
    by_start = {(g.get("grid_file"), g.get("started")): g for g in [*old.get("grids", []), *new["grids"]]}
    grids = list(by_start.values())  # a grid seen again (it ended since) keeps its newest entry
    walls = [g["wall_seconds"] for g in grids if g.get("wall_seconds") is not None]
    seconds = [(t["end_time"] - t["start_time"]) / 1000 for t in run_tags.values()
               if t.get("end_time") and t.get("start_time")]
    merged = dict(new)
    merged.update(
        runs=len(run_tags), episodes=int(len(frame)),
        env_steps=int(frame.groupby("run_id")["env_steps"].max().sum()),
        git_commits=dict(Counter(t.get(P.GIT_COMMIT, P.NOT_A_CHECKOUT) for t in run_tags.values()).most_common()),
        git_dirty_runs=sum(t.get(P.GIT_DIRTY) == "true" for t in run_tags.values()),
        versions={lib: _merged_counts(old.get("versions", {}).get(lib), v) for lib, v in new["versions"].items()},
        python=_merged_counts(old.get("python"), new["python"]), cpu=_merged_counts(old.get("cpu"), new["cpu"]),
        hosts=_merged_counts(old.get("hosts"), new["hosts"]), grids=grids,
        wall_seconds=round(sum(walls), 1) if walls else None,
        run_seconds=round(sum(seconds), 1),
        run_tags=run_tags)
    return merged


@dataclass(frozen=True)
class Record:
    """A record read back: its frame, provenance and where it came from."""

    path: Path
    """The record's folder (the table's folder when a table path was given)."""
    frame: pd.DataFrame
    provenance: dict[str, Any]

    @property
    def name(self) -> str:
        return str(self.provenance.get("experiment") or self.path.name)

    def run_frame(self) -> RunFrame:
        """As if read from a store: RunRecords carry the per-run provenance tags (for the code-versions
        section) and the frame's run columns."""
        by_run = self.provenance.get("run_tags", {})
        runs = []
        for run_id, first in self.frame.groupby("run_id", sort=True).first().iterrows():
            known = by_run.get(run_id, {})
            tags = {**{t: str(known[t]) for t in PER_RUN_TAGS if t in known}, N.AGENT: first["agent"],
                    N.ENV: first["env"], N.SEED: str(first["seed"]), N.ERROR_RATE: str(first["error_rate"])}
            # The run's times keep the run set key (summary.md's notes) the one the store gave.
            runs.append(RunRecord(str(run_id), tags, {}, "FINISHED", known.get("end_time"), known.get("start_time")))
        selection = Selection(f"record {self.path}", "", runs)
        return RunFrame(self.frame, selection, False, 0.0)


def read_record(path: Path) -> Record:
    """The record at ``path`` (its folder, or its episodes table); ReportDataError, one line, if it is none."""
    table = path / TABLE if path.is_dir() else path
    if not table.is_file():
        what = f"{path} has no {TABLE}" if path.is_dir() else f"{path} does not exist"
        raise ReportDataError(f"{what}; expected a results record folder "
                              f"(docs/results/<profile>/) or its {TABLE}")
    frame = _read_episodes(table, _record_header(table))
    if frame.empty:
        raise ReportDataError(f"{table}: the record has no episodes")
    return Record(table.parent, frame.reset_index(drop=True), _read_provenance(table.parent / PROVENANCE))


def _record_header(table: Path) -> pd.Index:
    """The columns of a record's episodes table, checked to be a record's."""
    try:
        head = pd.read_csv(table, nrows=0)
    except (OSError, ValueError, UnicodeDecodeError, EOFError) as exc:
        raise ReportDataError(f"{table}: not a results record ({type(exc).__name__}: "
                              f"{str(exc).splitlines()[0] if str(exc) else 'unreadable'}); expected the "
                              f"{TABLE} that `ppmp report --record` writes") from None
    missing = [c for c in RECORD_COLUMNS if c not in head.columns and c not in LATER_COLUMNS]
    if missing:
        raise ReportDataError(f"{table}: not a results record: missing columns {', '.join(missing)}; "
                              f"expected the {TABLE} that `ppmp report --record` writes")
    return head.columns


def _read_episodes(table: Path, columns: pd.Index) -> pd.DataFrame:
    """A record's episodes with RECORD_COLUMNS' types (columns added later filled in for older records)."""
    numeric = [c for c in RECORD_COLUMNS if c not in STRING_COLUMNS]
    try:
        frame = pd.read_csv(table, dtype={c: str for c in STRING_COLUMNS if c in columns},
                            keep_default_na=False, na_values={c: [""] for c in numeric if c in columns},
                            float_precision="round_trip")
        for col, value in LATER_COLUMNS.items():
            if col not in frame:
                frame[col] = value
        frame = frame[RECORD_COLUMNS]
        for col in numeric:
            frame[col] = pd.to_numeric(frame[col], errors="raise")
        for col in INT_COLUMNS:
            frame[col] = frame[col].astype(np.int64)
    except (ValueError, TypeError) as exc:
        raise ReportDataError(f"{table}: a value is not what a results record holds "
                              f"({str(exc).splitlines()[0]})") from None
    for col in COUNT_COLUMNS:
        if frame[col].notna().all():
            frame[col] = frame[col].astype(np.int64)
    return frame


def _read_provenance(prov_file: Path) -> dict[str, Any]:
    """A record's provenance.json ({} for a record without one)."""
    try:
        return json.loads(prov_file.read_text()) if prov_file.is_file() else {}
    except json.JSONDecodeError as exc:
        raise ReportDataError(f"{prov_file}: not JSON ({exc.msg} at line {exc.lineno})") from None


#: A run's cell as far as overlaying is concerned: two sources with the same one are told apart.
CELL = ["agent", "env", "teacher", "error_rate", "variant"]


def combine(sources: Sequence[tuple[str, RunFrame]]) -> RunFrame:
    """Several record/experiment frames as one.

    A run (by id) already given by an earlier source is left out of a later one: a record and the
    experiment it was made from report their runs once. Where a later source repeats an agent's cell
    (same env, teacher, error rate, variant) with other runs, that source's runs of the agent are
    relabelled ``agent (source)``, so both show side by side; otherwise frames are simply joined.
    """
    if len(sources) == 1:
        return sources[0][1]
    frames: list[pd.DataFrame] = []
    runs: list[RunRecord] = []
    skipped: Counter[str] = Counter()
    dropped: dict[str, Any] = {}
    seen_cells: set[tuple] = set()
    seen_runs: set[str] = set()
    for name, loaded in sources:
        frame = loaded.frame[~loaded.frame["run_id"].isin(seen_runs)].copy()
        cells = {tuple(row) for row in frame[CELL].drop_duplicates().itertuples(index=False)}
        clash = sorted({c[0] for c in cells if c in seen_cells})
        if clash:
            frame["agent"] = frame["agent"].where(~frame["agent"].isin(clash), frame["agent"] + f" ({name})")
        seen_cells |= {tuple(row) for row in frame[CELL].drop_duplicates().itertuples(index=False)}
        kept = set(frame["run_id"])
        seen_runs |= kept
        frames.append(frame)
        runs += [r for r in loaded.selection.runs if r.run_id in kept]
        skipped.update(loaded.selection.skipped)
        dropped.update(loaded.dropped)
    selection = Selection(" + ".join(n for n, _ in sources), "", runs, dict(skipped))
    return RunFrame(pd.concat(frames, ignore_index=True), selection, all(s[1].from_cache for s in sources),
                    sum(s[1].fetch_seconds for s in sources), dropped)
