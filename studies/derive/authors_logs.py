"""The authors' logged oracle runs -> the compact reference table that ships in reports/authors/.

    python -m studies.derive.authors_logs /path/to/janscholten/ppmp/analysis_batch/csv/oracledata.csv

What the source file is (checked against the raw per-session logs of the same
repository, human_analysis/csv/, whose averaged copy is analysis_batch/csv/humandata.csv):

- ``Episode`` is the authors' loop counter ``i`` (0-based); the file keeps
  i = 1 .. n-2 of each run (the first and the last logged episode are not in it).
  Our episodes count from 1, so their i is our episode i + 1.
- ``Reward`` and ``Feedback`` are already the trailing 5-episode mean of the
  per-episode value, padded at the start with the run's first episode
  (i = 1 averages 4 x episode 0 and episode 1). From our episode 5 on this is
  exactly our training curve's smoothing (reports.metrics.trailing_mean); at our
  episodes 2-4 ours averages the episodes there are instead of padding.
  They are therefore not smoothed again here.
- ``Gain`` is the per-episode value, not averaged.
- ``Algorithm`` oracle (``Seed`` -1) rows hold two constant returns per env at
  the first and last episode; they are recorded in the provenance, not in the table.

The table: per (env, algorithm, error rate, episode) the pointwise IQM over the
seeds of the smoothed training return with a 95% bootstrap band
(reports.metrics.curve, the function our figures use, with a fixed seed), the
mean, the number of seeds, and the seed means of the feedback share and the gain.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pandas as pd

from reports import metrics as M

#: Where the derived table and its provenance live (package data of ``reports``).
OUT_DIR = Path(__file__).resolve().parents[2] / "reports" / "authors"
TABLE_NAME = "oracle_logs.csv.gz"
PROVENANCE_NAME = "PROVENANCE.json"

REPOSITORY = "janscholten/ppmp"
COMMIT = "a5a94b827ce89fd54fd0892a79f48b0d68f7d6c2"
SOURCE_PATH = "analysis_batch/csv/oracledata.csv"

#: Their algorithm names -> our agent names. Their DDPG baseline (csvddpg.py's defaults: actor lr 1e-4,
#: critic lr 1e-3, tau 1e-3, minibatch 64, gamma 0.99) is our ``ddpg-authors``.
ALGORITHMS: dict[str, str] = {"PPMP": "ppmp", "PMP": "pmp", "DCOACH": "dcoach", "DDPG": "ddpg-authors"}
#: Their gym ids -> our gymnasium ids (the same tasks and episode limits; later versions of them).
ENVS: dict[str, str] = {
    "Pendulum-v0": "Pendulum-v1",
    "MountainCarContinuous-v0": "MountainCarContinuous-v0",
    "LunarLanderContinuous-v2": "LunarLanderContinuous-v3",
}
REQUIRED = ("Algorithm", "Environment", "Episode", "Error", "Feedback", "Gain", "Reward", "Seed")
#: Bootstrap of the reference band: replicates and seed (fixed, so the table is reproducible).
REPS = 2000
SEED = 0

COLUMNS = ["env", "agent", "error_rate", "episode", "n_seeds", "return_iqm", "return_ci_low", "return_ci_high",
           "return_mean", "feedback_mean", "gain_mean", "env_authors", "algorithm_authors", "episode_authors"]


class AuthorsLogError(ValueError):
    """The source file is not what this transform expects; the message says what differs."""


def read_source(path: Path) -> pd.DataFrame:
    """oracledata.csv as a frame (its first, unnamed column is a row index)."""
    try:
        raw = pd.read_csv(path, index_col=0)
    except (OSError, pd.errors.ParserError, UnicodeDecodeError) as exc:
        raise AuthorsLogError(f"{path}: cannot read it as CSV ({exc})") from None
    missing = [c for c in REQUIRED if c not in raw.columns]
    if missing:
        raise AuthorsLogError(f"{path}: missing columns {', '.join(missing)}; expected the authors' "
                              f"oracledata.csv with columns {', '.join(REQUIRED)}")
    return raw


def oracle_rows(raw: pd.DataFrame) -> dict[str, list[float]]:
    """The oracles' own returns (Seed -1 rows): env -> the distinct values."""
    rows = raw[raw["Algorithm"] == "oracle"]
    return {ENVS.get(env, env): sorted(float(v) for v in part["Reward"].unique())
            for env, part in rows.groupby("Environment")}


def derive(raw: pd.DataFrame, reps: int = REPS, seed: int = SEED) -> pd.DataFrame:
    """The reference table (COLUMNS) from the authors' per-seed, per-episode rows.

    Every (env, algorithm, error rate) group is one curve; its bootstrap uses
    ``seed`` afresh, so a group's numbers do not depend on which other groups exist.
    """
    runs = raw[raw["Algorithm"].isin(list(ALGORITHMS))]
    unknown = sorted(set(runs["Environment"]) - set(ENVS))
    if unknown:
        raise AuthorsLogError(f"unknown environments {unknown}; expected {', '.join(ENVS)}")
    parts = []
    for (env, algo, err), group in runs.groupby(["Environment", "Algorithm", "Error"], sort=True):
        frame = group.rename(columns={"Seed": "run_id", "Episode": "episode"})
        cur = M.curve(frame, "Reward", reps=reps, seed=seed)  # already the 5-episode trailing mean
        means = frame.groupby("episode")[["Reward", "Feedback", "Gain"]].mean()
        out = pd.DataFrame({
            "env": ENVS[env], "agent": ALGORITHMS[algo], "error_rate": float(err),
            "episode": cur["episode"].to_numpy(np.int64) + 1,  # their i counts from 0, our episodes from 1
            "n_seeds": cur["n"].to_numpy(np.int64),
            "return_iqm": cur["iqm"].to_numpy(), "return_ci_low": cur["ci_low"].to_numpy(),
            "return_ci_high": cur["ci_high"].to_numpy(),
            "return_mean": means.loc[cur["episode"], "Reward"].to_numpy(),
            "feedback_mean": means.loc[cur["episode"], "Feedback"].to_numpy(),
            "gain_mean": means.loc[cur["episode"], "Gain"].to_numpy(),
            "env_authors": env, "algorithm_authors": algo, "episode_authors": cur["episode"].to_numpy(np.int64),
        })
        parts.append(out)
    if not parts:
        raise AuthorsLogError(f"no rows of the algorithms {', '.join(ALGORITHMS)}")
    table = pd.concat(parts, ignore_index=True)[COLUMNS]
    return round_table(table)


def round_table(table: pd.DataFrame) -> pd.DataFrame:
    """Returns to 0.01, shares and gains to 1e-5: below the source's own precision, and a small file."""
    table = table.copy()
    for col in ("return_iqm", "return_ci_low", "return_ci_high", "return_mean"):
        table[col] = table[col].round(2)
    for col in ("feedback_mean", "gain_mean"):
        table[col] = table[col].round(5)
    return table


def facts(raw: pd.DataFrame) -> list[dict[str, object]]:
    """Per (env, algorithm, error rate): seeds and the range of their Episode column, as found."""
    runs = raw[raw["Algorithm"].isin(list(ALGORITHMS))]
    out = []
    for (env, algo, err), g in runs.groupby(["Environment", "Algorithm", "Error"], sort=True):
        out.append({"env_authors": env, "algorithm_authors": algo, "error_rate": float(err),
                    "seeds": int(g["Seed"].nunique()), "episode_authors_min": int(g["Episode"].min()),
                    "episode_authors_max": int(g["Episode"].max()),
                    "gain_logged": bool(g["Gain"].notna().any()),
                    "feedback_logged": bool(g["Feedback"].notna().any())})
    return out


def provenance(raw: pd.DataFrame, source: Path, reps: int, seed: int) -> dict[str, object]:
    return {
        "repository": f"https://github.com/{REPOSITORY}",
        "commit": COMMIT,
        "file": SOURCE_PATH,
        "file_sha256": hashlib.sha256(source.read_bytes()).hexdigest(),
        "derived_by": f"python -m studies.derive.authors_logs {SOURCE_PATH}",
        "transform": [
            "Rows with Algorithm in PPMP, PMP, DCOACH, DDPG; names mapped to ours: "
            + ", ".join(f"{k} -> {v}" for k, v in ALGORITHMS.items())
            + " (their DDPG baseline ran with csvddpg.py's defaults: actor lr 1e-4, critic lr 1e-3, tau 1e-3, "
              "minibatch 64, gamma 0.99, which is our ddpg-authors).",
            "Envs mapped: " + ", ".join(f"{k} -> {v}" for k, v in ENVS.items())
            + "; theirs are older gym versions of the same tasks with the same episode limits (200, 999, "
              "1000 steps); the versions may differ in details (gym/gymnasium changelogs).",
            "episode = Episode + 1: their Episode is ppmp.py's 0-based loop counter i; ours count from 1. "
            "The file holds i = 1 .. n-2 of each run (the first and last logged episode are missing), "
            "so ours 2..199 (LunarLander 2..499).",
            "Reward and Feedback in the file are already the trailing 5-episode mean, padded at the start with "
            "the run's first episode (checked against the raw human logs in human_analysis/csv/ and their "
            "averaged copy analysis_batch/csv/humandata.csv; 5 x Reward is an integer in every row, the "
            "returns being logged as integers). From our episode 5 on that is our training curve's smoothing; "
            "at our episodes 2-4 ours averages the episodes there are. They are not smoothed again.",
            f"Per (env, agent, error rate, episode): IQM over the seeds of Reward with a 95% percentile bootstrap "
            f"band (reports.metrics.curve, {reps} replicates, seed {seed}, one resample of seeds shared by all "
            f"episodes of a curve), the mean, the seed count, and the seed means of Feedback and Gain.",
            "Returns rounded to 0.01, Feedback and Gain to 1e-5.",
        ],
        "columns": {
            "env": "our gymnasium id", "agent": "our agent name", "error_rate": "their Error (share of "
            "corrections with the sign flipped); DDPG has no teacher and is logged at 0",
            "episode": "our episode number (theirs + 1)",
            "n_seeds": "seeds in the point",
            "return_iqm": "IQM over seeds of the 5-episode trailing mean of the training return (noisy: "
                          "exploration noise and the teacher's corrections in it)",
            "return_ci_low": "95% bootstrap band, low", "return_ci_high": "95% bootstrap band, high",
            "return_mean": "mean over seeds of the same",
            "feedback_mean": "mean over seeds of their Feedback: count_nonzero(h) / act_dim / steps of the "
                             "episode, trailing 5-episode mean (0 for DDPG; not logged for DDPG on LunarLander)",
            "gain_mean": "mean over seeds of their Gain: the episode mean over every step of diag(G) with "
                         "G = selector gain x c_s + c_o (c_s = 0.5 x range, c_o = 0.25 x range); PPMP and PMP only",
            "env_authors": "their env id", "algorithm_authors": "their algorithm name",
            "episode_authors": "their Episode column",
        },
        "source_facts": facts(raw),
        "oracle_rows": {"meaning": "Algorithm 'oracle', Seed -1: two constant returns per env, at the first and "
                                   "the last episode (the oracles' own returns; the file does not say which "
                                   "value is which); not in the table",
                        "values": oracle_rows(raw)},
    }


def write(table: pd.DataFrame, prov: dict[str, object], out_dir: Path) -> list[Path]:
    out_dir.mkdir(parents=True, exist_ok=True)
    table_path, prov_path = out_dir / TABLE_NAME, out_dir / PROVENANCE_NAME
    # mtime=0 in the gzip header: the same table gives the same bytes.
    import gzip
    import io

    buf = io.StringIO()
    table.to_csv(buf, index=False)
    with open(table_path, "wb") as fh, gzip.GzipFile(fileobj=fh, mode="wb", mtime=0, filename="") as gz:
        gz.write(buf.getvalue().encode())
    prov_path.write_text(json.dumps(prov, indent=2) + "\n")
    return [table_path, prov_path]


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("source", type=Path, help=f"the authors' {SOURCE_PATH}")
    p.add_argument("--out", type=Path, default=OUT_DIR, help=f"output folder (default: {OUT_DIR})")
    p.add_argument("--reps", type=int, default=REPS)
    p.add_argument("--seed", type=int, default=SEED)
    a = p.parse_args(argv)
    if not a.source.is_file():
        print(f"error: {a.source} is not a file; expected the authors' {SOURCE_PATH}", file=sys.stderr)
        return 2
    try:
        raw = read_source(a.source)
        table = derive(raw, a.reps, a.seed)
    except AuthorsLogError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    for path in write(table, provenance(raw, a.source, a.reps, a.seed), a.out):
        print(f"wrote {path} ({path.stat().st_size / 1024:.0f} KiB)")
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
