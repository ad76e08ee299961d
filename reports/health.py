"""The actor's health beside its returns: how often the actor saturated, and the three returns of a run.

PPMP's actor can saturate (every head at a tanh bound, its gradient exactly 0) while the predictor acts,
so the training return looks healthy and the actor-alone greedy return does not (docs/guide/results.md, "PPMP's actor
saturates"). Per (env, agent, teacher, variant, error rate), over the runs (seeds):

- ``saturated_runs``: runs whose actor was saturated at the end (``final_saturated`` >= HEALTH_MAJORITY);
- ``saturated_episodes``: the mean over runs of the share of saturated episodes (metrics.share_of_episodes);
- ``collapsed_episodes``: the same for G collapsed (agents with a Selector only);
- the IQM [95% CI] of the final greedy (actor alone), deployed (PPMP: its Q-filter) and training return.
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from agents.actor_critic import SATURATION_THRESHOLD
from reports import metrics as M
from reports.figures import PANEL_W, ordered_envs
from reports.style import agent_color, agent_label, format_estimate, percent, sort_agents

#: The teacher too: one agent's runs under the oracle and under the partial oracle are different rows.
GROUP = ["env", "agent", "teacher", "variant", "error_rate"]
#: The three returns, as (summary column, label, marker).
RETURNS = (("final_eval_return", "greedy (actor)", "o"), ("final_deployed_return", "deployed", "s"),
           ("final_train_return", "training", "^"))
COLUMNS = GROUP + ["runs", "saturated_runs", "saturated_episodes", "collapsed_episodes"] + [
    f"{c}_{s}" for c, _, _ in RETURNS for s in ("iqm", "ci_low", "ci_high")]


def has_health(summaries: pd.DataFrame) -> bool:
    """Whether any run logged the actor's saturation (runs made before the diagnostics did not)."""
    return "saturated_episodes" in summaries and bool(np.isfinite(
        summaries["saturated_episodes"].to_numpy(np.float64)).any())


def health_table(summaries: pd.DataFrame, reps: int = 2000, seed: int = 0) -> pd.DataFrame:
    """One row per (env, agent, teacher, variant, error rate) with a saturation measure; see the module
    docstring."""
    rows = []
    runs_with = summaries[np.isfinite(summaries["saturated_episodes"].to_numpy(np.float64))]
    for key, runs in runs_with.groupby(GROUP, sort=True):
        rng = np.random.default_rng(seed)  # per row, so a row does not depend on which others exist
        final = runs["final_saturated"].to_numpy(np.float64)
        row = dict(zip(GROUP, key, strict=True))
        row.update(runs=len(runs), saturated_runs=int(np.sum(final >= M.HEALTH_MAJORITY)),
                   saturated_episodes=float(runs["saturated_episodes"].mean()),
                   collapsed_episodes=float(runs["collapsed_episodes"].mean()))
        for column, _, _ in RETURNS:
            values = runs[column].to_numpy(np.float64)
            values = values[np.isfinite(values)]
            est = M.interval([values], reps=reps, rng=rng) if values.size else None
            row[f"{column}_iqm"] = est.value if est else math.nan
            row[f"{column}_ci_low"] = est.low if est else math.nan
            row[f"{column}_ci_high"] = est.high if est else math.nan
        rows.append(row)
    return pd.DataFrame(rows, columns=COLUMNS)


def health_markdown(table: pd.DataFrame) -> pd.DataFrame:
    def est(r: pd.Series, column: str) -> str:
        v = r[f"{column}_iqm"]
        return "-" if math.isnan(v) else format_estimate(v, r[f"{column}_ci_low"], r[f"{column}_ci_high"])

    def share(v: float) -> str:
        return "-" if math.isnan(v) else f"{v:.2f}"

    out = pd.DataFrame({
        "env": table["env"], "agent": table["agent"].map(agent_label), "teacher": table["teacher"],
        "variant": table["variant"],
        "error rate": table["error_rate"].map(percent),
        "saturated at the end": [f"{r.saturated_runs} of {r.runs}" for r in table.itertuples()],
        "saturated episodes": table["saturated_episodes"].map(share),
        "G collapsed": table["collapsed_episodes"].map(share),
    })
    for column, label, _ in RETURNS:
        out[f"{label} return"] = [est(r, column) for _, r in table.iterrows()]
    return out


def health_figure(table: pd.DataFrame) -> Figure:
    """Per env: the share of saturated episodes (top) and the three final returns (bottom), one row per
    (agent, variant, error rate, and teacher where an env has runs under several) in the agent's colour."""
    envs = ordered_envs(table)
    n_rows = int(table.groupby("env").size().max())
    height = max(2.0, 0.3 * n_rows + 1.0)
    fig = Figure(figsize=(PANEL_W * 1.25 * len(envs) + 1.8, 2 * height + 1.0), layout="constrained")
    axes = fig.subplots(2, len(envs), squeeze=False)
    for j, env in enumerate(envs):
        rows = table[table["env"] == env].copy()
        order = {a: i for i, a in enumerate(sort_agents(rows["agent"].unique()))}
        rows["_o"] = rows["agent"].map(order)
        rows = rows.sort_values(["_o", "teacher", "variant", "error_rate"]).reset_index(drop=True)
        taught = rows.loc[rows["teacher"] != "none", "teacher"].nunique() > 1
        labels = [f"{agent_label(r.agent)} · {r.variant} · {percent(r.error_rate)}"
                  + (f" · {r.teacher}" if taught and r.teacher != "none" else "") for r in rows.itertuples()]
        top, bottom = axes[0, j], axes[1, j]
        top.barh(range(len(rows)), rows["saturated_episodes"], color=[agent_color(a) for a in rows["agent"]])
        top.set_xlim(0, 1)
        top.set_xlabel("share of episodes with a saturated actor")
        for y, r in rows.iterrows():
            color = agent_color(r["agent"])
            for k, (column, _, marker) in enumerate(RETURNS):
                v = r[f"{column}_iqm"]
                if math.isnan(v):
                    continue
                lo, hi = r[f"{column}_ci_low"], r[f"{column}_ci_high"]
                bottom.errorbar([v], [y + (k - 1) * 0.22], xerr=[[v - lo], [hi - v]], color=color, marker=marker,
                                mfc="white" if k == 1 else color, ms=5, capsize=2, ls="none")
        bottom.set_xlabel(f"final return (last {M.FINAL_FRACTION:.0%} of episodes)")
        for ax in (top, bottom):
            ax.set_yticks(range(len(rows)), labels)
            ax.set_ylim(-0.6, len(rows) - 0.4)
            ax.invert_yaxis()
        top.set_title(env)
    handles = [Line2D([], [], color="0.35", marker=m, mfc="white" if k == 1 else "0.35", ls="none", label=label)
               for k, (_, label, m) in enumerate(RETURNS)]
    axes[1, 0].legend(handles=handles, loc="best", fontsize="small", frameon=True)
    fig.suptitle("The actor's health: saturation, and the greedy, deployed and training returns")
    fig.text(0.5, -0.01, "points: IQM over runs (seeds); bars: 95% bootstrap CI\ntop: an episode counts as saturated "
             "when at least half of the probe states are (some head's |pre-tanh| > "
             f"{SATURATION_THRESHOLD:g})", ha="center", va="top", fontsize="small")
    return fig


__all__ = ["GROUP", "COLUMNS", "has_health", "health_table", "health_markdown", "health_figure"]
