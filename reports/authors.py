"""The authors' logged oracle runs (reports/authors/oracle_logs.csv.gz) beside ours.

The table is derived once by ``studies.derive.authors_logs`` from janscholten/ppmp's
analysis_batch/csv/oracledata.csv (reports/authors/PROVENANCE.json says how).
Their returns are *training* returns (exploration noise and corrections in
them) on the older gym envs (Pendulum-v0, LunarLanderContinuous-v2), already
the 5-episode trailing mean, so they are compared with our smoothed training
curve, never with greedy evaluations.
"""

from __future__ import annotations

import functools
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from reports import metrics as M
from reports.data import ReportDataError

TABLE = Path(__file__).resolve().parent / "authors" / "oracle_logs.csv.gz"
LABEL = "authors' logged runs"
#: The label of their DDPG where our runs have only our ``ddpg`` (other learning rate and tau).
SUBSTITUTE_LABEL = "authors' DDPG (lr_c 0.001, tau 0.001)"
LINESTYLE = ":"
LINEWIDTH = 1.1
NOTE = ("dotted: authors' logged runs (their gym -v0/-v2 envs; noisy training returns, "
        f"{M.SMOOTHING_WINDOW}-episode trailing mean)")
#: The authors' LunarLander (harness.envs.AUTHORS_LANDER, spelled here so that the reports load no env library).
AUTHORS_LANDER = "LunarLanderContinuousAuthors-v2"
#: Our env id -> the env id their logged runs carry in the table: their LunarLander runs ran in their own
#: LunarLander, which the table (made before it was an env here) labels with today's id.
THEIR_ENV: dict[str, str] = {AUTHORS_LANDER: "LunarLanderContinuous-v3"}
#: The teacher of their taught runs, per env of ours. Their one LunarLander teacher was their network, which in
#: their env flies but seldom lands (docs/guide/fidelity.md, "The authors' teachers"): in v3 our ``partial`` stands
#: in for it; in their env our ``oracle`` (the parts there are taught by their network, ``expert: authors``; the
#: frame does not carry the expert). Elsewhere the full oracle. Their DDPG had none and matches any of ours.
TEACHERS: dict[str, str] = {"LunarLanderContinuous-v3": "partial", AUTHORS_LANDER: "oracle"}
#: Episodes of the "ours vs the authors'" table (those both sets have; 499 is the last of their 500-episode
#: LunarLander runs that their logs keep, studies/derive/authors_logs.py).
COMPARE_EPISODES = (10, 20, 30, 50, 100, 200, 300, 499)


@functools.lru_cache(maxsize=4)
def load_table(path: Path = TABLE) -> pd.DataFrame:
    """The reference table (one row per env, agent, error rate, episode)."""
    try:
        table = pd.read_csv(path)
    except (OSError, EOFError, ValueError) as exc:  # missing file, bad gzip, bad CSV
        raise ReportDataError(f"cannot read the authors' table {path} ({exc}); rebuild it with python -m "
                              "studies.derive.authors_logs PATH/oracledata.csv, or pass --no-authors") from None
    missing = {"env", "agent", "error_rate", "episode", "return_iqm", "n_seeds"} - set(table.columns)
    if missing:
        raise ReportDataError(f"the authors' table {path} lacks columns {', '.join(sorted(missing))}; rebuild it "
                              "with python -m studies.derive.authors_logs PATH/oracledata.csv, or pass --no-authors")
    return table


@dataclass(frozen=True)
class Reference:
    """Their curve for one of our (env, agent, error rate) cells."""

    curve: pd.DataFrame
    """episode, iqm, ci_low, ci_high, n (their seeds), like reports.metrics.curve."""
    agent: str
    """Their algorithm, in our names (ddpg-authors for their DDPG)."""
    label: str
    substitute: bool
    """True when their DDPG stands in for our ``ddpg`` (different settings)."""


def env_limit(env_id: str) -> int | None:
    """The env's own episode limit (gymnasium's registry), or None when it has none."""
    import gymnasium as gym  # only here: the reports load no env library otherwise

    try:
        return gym.spec(env_id).max_episode_steps
    except gym.error.Error:
        return None


def full_length(runs: pd.DataFrame) -> bool:
    """Our runs ran to the env's own limit (as theirs did): only then are the returns comparable."""
    limit = env_limit(str(runs["env"].iloc[0])) if len(runs) else None
    caps = runs["max_episode_steps"].to_numpy()
    return bool(len(runs)) and all(c <= 0 or (limit is not None and c >= limit) for c in caps)


def reference(table: pd.DataFrame | None, env: str, agent: str, error_rate: float, teacher: str,
              agents_in_env: Iterable[str], last_episode: int | None = None) -> Reference | None:
    """Their curve for our ``agent`` taught by ``teacher`` at ``error_rate`` on ``env``, up to ``last_episode``.

    None where they have none. Our ``ddpg-authors`` is their DDPG; our ``ddpg`` gets it too
    (labelled as theirs) when our runs on the env have no ``ddpg-authors``. Their DDPG has no
    teacher: any error rate and teacher match it.
    """
    if table is None:
        return None
    theirs, substitute = agent, False
    if agent == "ddpg" and "ddpg-authors" not in set(agents_in_env):
        theirs, substitute = "ddpg-authors", True
    rows = table[(table["env"] == THEIR_ENV.get(env, env)) & (table["agent"] == theirs)]
    if theirs != "ddpg-authors":
        if teacher != TEACHERS.get(env, "oracle"):
            return None
        rows = rows[np.isclose(rows["error_rate"].to_numpy(np.float64), error_rate)]
    if last_episode is not None:
        rows = rows[rows["episode"] <= last_episode]
    if rows.empty:
        return None
    curve = rows.rename(columns={"return_iqm": "iqm", "return_ci_low": "ci_low", "return_ci_high": "ci_high",
                                 "n_seeds": "n"})[["episode", "iqm", "ci_low", "ci_high", "n"]]
    return Reference(curve.sort_values("episode").reset_index(drop=True), theirs,
                     SUBSTITUTE_LABEL if substitute else LABEL, substitute)


def draw(ax, ref: Reference, color: str) -> None:
    """A thin dotted line of their IQM (no band: it would hide ours); the CI is in summary.md."""
    ax.plot(ref.curve["episode"], ref.curve["iqm"], color=color, ls=LINESTYLE, lw=LINEWIDTH,
            label=f"{ref.label}: {ref.agent}", gid="authors")


def comparison(frame: pd.DataFrame, table: pd.DataFrame, reps: int = 2000, seed: int = 0,
               episodes: Sequence[int] = COMPARE_EPISODES) -> pd.DataFrame:
    """Ours vs theirs at fixed episodes: IQM [95% CI] of the 5-episode trailing training return, n each.

    ``frame``: our tidy frame (one variant); envs whose runs were cut short are left out. Cells
    are (env, teacher, error rate, agent) as in the headline table.
    """
    rows = []
    for env, in_env in frame.groupby("env", sort=True):
        if not full_length(in_env):
            continue
        agents = set(in_env["agent"])
        for (teacher, err, agent), runs in in_env.groupby(["teacher", "error_rate", "agent"], sort=True):
            ref = reference(table, env, agent, float(err), str(teacher), agents)
            if ref is None:
                continue
            ours = M.curve(runs, "train_return", reps=reps, seed=seed, smooth=M.SMOOTHING_WINDOW)
            both = ours.merge(ref.curve, on="episode", suffixes=("", "_authors"))
            for ep in episodes:
                hit = both[both["episode"] == ep]
                if hit.empty:
                    continue
                r = hit.iloc[0]
                rows.append({"env": env, "teacher": teacher, "error_rate": float(err), "agent": agent,
                             "authors": ref.label if not ref.substitute else SUBSTITUTE_LABEL,
                             "episode": int(ep), "iqm": r["iqm"], "ci_low": r["ci_low"], "ci_high": r["ci_high"],
                             "n": int(r["n"]), "iqm_authors": r["iqm_authors"],
                             "ci_low_authors": r["ci_low_authors"], "ci_high_authors": r["ci_high_authors"],
                             "n_authors": int(r["n_authors"])})
    return pd.DataFrame(rows, columns=["env", "teacher", "error_rate", "agent", "authors", "episode", "iqm",
                                       "ci_low", "ci_high", "n", "iqm_authors", "ci_low_authors",
                                       "ci_high_authors", "n_authors"])


def capped_envs(frame: pd.DataFrame) -> list[str]:
    """Envs whose runs were cut below the env's limit: no authors' overlay there."""
    return sorted(env for env, runs in frame.groupby("env") if not full_length(runs)
                  and THEIR_ENV.get(env, env) in set(load_table()["env"]))
