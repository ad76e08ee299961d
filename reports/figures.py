"""The paper's figures from the tidy frame: seaborn's look, one colour per agent, IQM + 95% CI bands.

Every figure function takes a ``FigureData`` bundle and returns a matplotlib
``Figure`` (built without pyplot, so nothing global changes), or raises
``Skipped`` with the reason when its data is not there. Curves are the
pointwise IQM over a cell's runs (seeds) with a 95% bootstrap band; a legend
sits below the panels so it never covers a curve.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

import matplotlib as mpl
import numpy as np
import pandas as pd
import seaborn as sns
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.ticker import MaxNLocator

from reports import authors as A
from reports import metrics as M
from reports.aggregate import describe_condition
from reports.style import agent_color, agent_label, percent, sort_agents
from reports.teacher_returns import cached_expert_returns

PANEL_W, PANEL_H = 4.4, 2.9
BAND_ALPHA = 0.2
STATS_NOTE = "lines: IQM over runs (seeds); bands and bars: 95% bootstrap CI"


class Skipped(Exception):
    """The figure's data does not exist; the message says what is missing."""


@dataclass
class FigureData:
    """Everything the figures draw from."""

    frame: pd.DataFrame
    """Tidy run x episode frame of the training experiment (reports.data)."""
    summaries: pd.DataFrame
    """One row per run (reports.metrics.run_summaries)."""
    thresholds: Mapping[str, float] = field(default_factory=lambda: dict(M.DEFAULT_THRESHOLDS))
    reps: int = 500
    """Bootstrap replicates per curve point."""
    seed: int = 0
    """Seed of the bootstrap's random stream."""
    cache_dir: Path | None = None
    teacher_episodes: int = 10
    """Rollouts of the partial teacher (and the full oracle) for their reference lines."""
    human: pd.DataFrame | None = None
    """Tidy frame of the human sessions, or None."""
    authors: pd.DataFrame | None = None
    """The authors' logged runs (reports.authors.load_table) to overlay, or None for no overlay."""


@contextmanager
def theme():
    """seaborn's whitegrid paper theme, for this block only."""
    rc = {**sns.axes_style("whitegrid"), **sns.plotting_context("paper", font_scale=1.2),
          "legend.frameon": False, "savefig.dpi": 150, "figure.dpi": 100, "lines.linewidth": 1.6,
          "pdf.fonttype": 42}
    with mpl.rc_context(rc):
        yield


# -- helpers ---------------------------------------------------------------------------------------

def ordered_envs(frame: pd.DataFrame) -> list[str]:
    from harness.envs import PAPER_ENVS  # gymnasium: the reports load no env library otherwise

    present = set(frame["env"])
    return [e for e in PAPER_ENVS if e in present] + sorted(present - set(PAPER_ENVS))


def feedback_free(runs: pd.DataFrame) -> bool:
    """Runs without a teacher: their curves do not depend on the error rate."""
    return bool((runs["teacher"] == "none").all())


def base_error_rate(data: pd.DataFrame) -> float:
    """The lowest error rate among runs with a teacher (normally 0: perfect feedback)."""
    taught = data[data["teacher"] != "none"]
    return float(taught["error_rate"].min()) if len(taught) else 0.0


def main_runs(frame: pd.DataFrame) -> pd.DataFrame:
    """The grid's ordinary cells: everything but the partial-teacher ones."""
    return frame[frame["teacher"] != "partial"]


def _band(ax, cur: pd.DataFrame, color: str, x: str = "episode", scale: float = 1.0, ls: str = "-",
          lw: float | None = None, marker: str | None = None) -> None:
    if cur.empty:
        return
    xs = cur[x].to_numpy()
    ax.plot(xs, cur["iqm"] * scale, color=color, ls=ls, lw=lw, marker=marker, ms=3)
    if len(cur) > 1:
        ax.fill_between(xs, cur["ci_low"] * scale, cur["ci_high"] * scale, color=color, alpha=BAND_ALPHA, lw=0)
    else:
        ax.errorbar(xs, cur["iqm"] * scale, yerr=[(cur["iqm"] - cur["ci_low"]) * scale,
                                                  (cur["ci_high"] - cur["iqm"]) * scale],
                    color=color, capsize=3, ls="none")


class Overlay:
    """The authors' curves drawn on one figure, for its legend."""

    def __init__(self, data: FigureData) -> None:
        self.table = data.authors
        self.labels: dict[str, str] = {}
        """legend label -> colour of its handle."""

    def draw(self, ax, in_env: pd.DataFrame, agent: str, error_rate: float, runs: pd.DataFrame) -> None:
        """Their curve for ``agent`` beside our ``runs`` (training return axes only; full-length runs only)."""
        if self.table is None or runs.empty or not A.full_length(in_env):
            return
        ref = A.reference(self.table, str(in_env["env"].iloc[0]), agent, error_rate, str(runs["teacher"].iloc[0]),
                          set(in_env["agent"]), last_episode=int(runs["episode"].max()))
        if ref is None:
            return
        color = agent_color(ref.agent if ref.substitute else agent)
        A.draw(ax, ref, color)
        self.labels[ref.label] = color if ref.substitute else "0.25"

    def handles(self) -> list[Line2D]:
        return [Line2D([], [], color=c, ls=A.LINESTYLE, lw=A.LINEWIDTH * 1.4,
                       label=label if label != A.LABEL else f"{label} (in the agent's colour)")
                for label, c in self.labels.items()]

    def note(self, note: str) -> str:
        return note + ("\n" + A.NOTE if self.labels else "")


def cap_note(frame: pd.DataFrame) -> str:
    """' (episodes cut at N steps)' when the runs were capped below the env's own limit, else ''."""
    caps = sorted(set(int(c) for c in frame["max_episode_steps"].unique() if int(c) > 0))
    if not caps:
        return ""
    return f" (episodes cut at {caps[0]} steps)" if len(caps) == 1 else \
        f" (episodes cut at {caps[0]}-{caps[-1]} steps)"


def _episode_axis(ax, label: bool = True) -> None:
    ax.xaxis.set_major_locator(MaxNLocator(integer=True, steps=[1, 2, 5, 10]))  # lands on eval_every = 5
    if label:
        ax.set_xlabel("episode")


def _n_label(counts: set[int], unit: str = "run") -> str:
    lo, hi = min(counts), max(counts)
    units = unit if hi == 1 else unit + "s"
    return f"{lo} {units}" if lo == hi else f"{lo}-{hi} {units}"


def _legend(fig: Figure, counts: dict[str, set[int]], extra: list | None = None, note: str = STATS_NOTE,
            free: set[str] | None = None, unit: str = "run") -> None:
    """One legend for the whole figure, below the panels."""
    handles = [Line2D([], [], color=agent_color(a), ls="--" if a in (free or set()) else "-",
                      label=f"{agent_label(a)} ({_n_label(counts[a], unit)})") for a in sort_agents(counts)]
    handles += extra or []
    fig.legend(handles=handles, loc="outside lower center", ncol=min(len(handles), 4), title=note,
               title_fontsize="small", fontsize="small")


def _count(counts: dict[str, set[int]], agent: str, runs: pd.DataFrame) -> None:
    counts.setdefault(agent, set()).add(int(runs["run_id"].nunique()))


def _new_figure(rows: int, cols: int, height_ratios=None, sharex="col", sharey=False,
                extra_height: float = 1.1) -> tuple[Figure, np.ndarray]:
    h = PANEL_H * (sum(height_ratios) / max(height_ratios) if height_ratios else rows) + extra_height
    fig = Figure(figsize=(PANEL_W * cols + 0.4, h), layout="constrained")
    axes = fig.subplots(rows, cols, squeeze=False, sharex=sharex, sharey=sharey,
                        gridspec_kw={"height_ratios": height_ratios} if height_ratios else None)
    return fig, axes


def _no_data(ax, text: str) -> None:
    ax.text(0.5, 0.5, text, transform=ax.transAxes, ha="center", va="center", fontsize="small", color="0.4")


def return_curve(frame: pd.DataFrame) -> tuple[str, int | None, str]:
    """(column, smoothing, y label): the greedy-eval return, or the smoothed training return without evals."""
    if frame["eval_return"].notna().any():
        return "eval_return", None, "greedy eval return"
    return "train_return", M.SMOOTHING_WINDOW, f"training return\n({M.SMOOTHING_WINDOW}-episode moving avg.)"


def _eval_metric(summaries: pd.DataFrame) -> tuple[str, str]:
    if np.isfinite(summaries["final_eval_return"].to_numpy(np.float64)).any():
        return "final_eval_return", "final greedy eval return"
    return "final_train_return", "final training return"


# -- 1. sample efficiency ----------------------------------------------------------------------------

def sample_efficiency(data: FigureData) -> Figure:
    """Per env: training return (5-episode trailing mean), greedy eval return, feedback rate (paper Fig. 3)."""
    main = main_runs(data.frame)
    if main.empty:
        raise Skipped("no runs with the oracle or without a teacher")
    envs = ordered_envs(main)
    fig, axes = _new_figure(3, len(envs), height_ratios=[3, 3, 1.4])
    counts: dict[str, set[int]] = {}
    free: set[str] = set()
    overlay = Overlay(data)
    for j, env in enumerate(envs):
        in_env = main[main["env"] == env]
        err = base_error_rate(in_env)
        in_env = in_env[(in_env["error_rate"] == err) | (in_env["teacher"] == "none")]
        any_feedback = False
        for agent in sort_agents(in_env["agent"].unique()):
            runs = in_env[in_env["agent"] == agent]
            _count(counts, agent, runs)
            color = agent_color(agent)
            ls = "--" if feedback_free(runs) else "-"
            if ls == "--":
                free.add(agent)
            _band(axes[0, j], M.curve(runs, "train_return", data.reps, data.seed, smooth=M.SMOOTHING_WINDOW),
                  color, ls=ls)
            overlay.draw(axes[0, j], in_env, agent, err, runs)
            _band(axes[1, j], M.curve(runs, "eval_return", data.reps, data.seed), color, ls=ls, marker=".")
            if runs["feedback_count"].sum() > 0:
                any_feedback = True
                _band(axes[2, j], M.curve(runs, "feedback_rate", data.reps, data.seed), color, scale=100.0)
        if in_env["eval_return"].isna().all():
            _no_data(axes[1, j], "no greedy evaluations\n(eval_every = 0, or runs shorter than eval_every)")
        axes[0, j].set_title(f"{env} · error rate {percent(err)}")
        _episode_axis(axes[2, j])
        axes[2, j].set_ylim(bottom=0)
        if not any_feedback:
            _no_data(axes[2, j], "no feedback given")
    axes[0, 0].set_ylabel(f"training return\n({M.SMOOTHING_WINDOW}-episode moving avg.)")
    axes[1, 0].set_ylabel("greedy eval return\n(no noise, no feedback)")
    axes[2, 0].set_ylabel("feedback\n(% of steps)")
    fig.suptitle("Sample efficiency" + cap_note(main))
    _legend(fig, counts, extra=overlay.handles(), free=free, note=overlay.note(STATS_NOTE + "; dashed: no teacher"))
    return fig


# -- 2. robustness -----------------------------------------------------------------------------------

def robustness_curves(data: FigureData) -> Figure:
    """Per env and error rate: greedy eval return vs episode and the training return (paper Fig. 4).

    An env with greedy evaluations gets two rows, eval above and training return below (the
    authors' logged training returns are drawn there); one without, only the training row.
    """
    main = main_runs(data.frame)
    taught = main[main["teacher"] != "none"]
    if taught.empty:
        raise Skipped("no runs with a teacher, so no error rates to compare")
    envs = ordered_envs(taught)
    rates = sorted(taught["error_rate"].unique())
    training = ("train_return", M.SMOOTHING_WINDOW, f"training return\n({M.SMOOTHING_WINDOW}-episode moving avg.)")
    panels_of = {env: ([("eval_return", None, "greedy eval return")]
                       if main.loc[main["env"] == env, "eval_return"].notna().any() else []) + [training]
                 for env in envs}
    first_row = dict(zip(envs, np.cumsum([0] + [len(panels_of[e]) for e in envs])[:-1].tolist(), strict=True))
    n_rows = sum(len(p) for p in panels_of.values())
    fig, axes = _new_figure(n_rows, len(rates), sharex="all", sharey="row")
    counts: dict[str, set[int]] = {}
    free: set[str] = set()
    overlay = Overlay(data)
    for env in envs:
        in_env = main[main["env"] == env]
        for j, err in enumerate(rates):
            cell = in_env[(in_env["error_rate"] == err) & (in_env["teacher"] != "none")]
            refs = in_env[in_env["teacher"] == "none"]
            for k, (col, smooth, label) in enumerate(panels_of[env]):
                row = first_row[env] + k
                ax = axes[row, j]
                if cell.empty:
                    _no_data(ax, f"no runs at error rate {percent(err)}")
                for agent in sort_agents(set(cell["agent"]) | set(refs["agent"])):
                    runs = cell[cell["agent"] == agent]
                    ls = "-"
                    if runs.empty:
                        runs, ls = refs[refs["agent"] == agent], "--"
                        free.add(agent)
                    if k == 0:
                        _count(counts, agent, runs)
                    _band(ax, M.curve(runs, col, data.reps, data.seed, smooth=smooth), agent_color(agent), ls=ls,
                          marker="." if smooth is None else None)
                    if col == "train_return":
                        overlay.draw(ax, in_env, agent, float(err), runs)
                ax.set_title(f"{env} · error rate {percent(err)}")
                _episode_axis(ax, label=row == n_rows - 1)
                if j == 0:
                    ax.set_ylabel(label)
    fig.suptitle("Robustness to erroneous feedback: learning curves" + cap_note(main))
    _legend(fig, counts, extra=overlay.handles(), free=free,
            note=overlay.note(STATS_NOTE + "; dashed: no teacher (same in every column)"))
    return fig


def robustness_final(data: FigureData) -> Figure:
    """Per env: final return vs error rate, IQM with 95% CI per agent; no-teacher agents as a band."""
    summaries = main_runs(data.summaries)
    if (summaries["teacher"] != "none").sum() == 0:
        raise Skipped("no runs with a teacher, so no error rates to compare")
    metric, label = _eval_metric(summaries)
    agg = M.aggregate(summaries, [metric], reps=max(data.reps, 2000), seed=data.seed)
    envs = ordered_envs(summaries)
    fig, axes = _new_figure(1, len(envs), sharex=False)
    counts: dict[str, set[int]] = {}
    free: set[str] = set()
    rates = sorted(summaries.loc[summaries["teacher"] != "none", "error_rate"].unique())
    xs = np.array(rates) * 100
    step = (xs[1] - xs[0]) if len(xs) > 1 else 10.0
    for j, env in enumerate(envs):
        ax = axes[0, j]
        in_env = agg[agg["env"] == env]
        agents = sort_agents(in_env["agent"].unique())
        taught = [a for a in agents if (in_env[in_env["agent"] == a]["teacher"] != "none").any()]
        for agent in agents:
            rows = in_env[in_env["agent"] == agent].sort_values("error_rate")
            color = agent_color(agent)
            if agent not in taught:
                free.add(agent)
                counts.setdefault(agent, set()).add(int(rows["n"].iloc[0]))
                r = rows.iloc[0]
                ax.axhline(r["iqm"], color=color, ls="--")
                ax.axhspan(r["ci_low"], r["ci_high"], color=color, alpha=0.12, lw=0)
                continue
            rows = rows[rows["teacher"] != "none"]
            for n in rows["n"]:
                counts.setdefault(agent, set()).add(int(n))
            offset = (taught.index(agent) - (len(taught) - 1) / 2) * step * 0.08
            x = rows["error_rate"].to_numpy() * 100 + offset
            ax.errorbar(x, rows["iqm"], yerr=[rows["iqm"] - rows["ci_low"], rows["ci_high"] - rows["iqm"]],
                        color=color, marker="o", ms=4, capsize=3, lw=1.4)
        ax.set_xticks(xs, [percent(r) for r in rates])
        ax.set_xlim(xs[0] - step * 0.4, xs[-1] + step * 0.4)
        ax.set_title(f"{env} · final return vs error rate")
        ax.set_xlabel("erroneous feedback (% of signals)")
    axes[0, 0].set_ylabel(f"{label}\n(last {M.FINAL_FRACTION:.0%} of episodes)")
    fig.suptitle("Robustness to erroneous feedback: final performance" + cap_note(main_runs(data.frame)))
    _legend(fig, counts, free=free, note=STATS_NOTE + "; dashed line and band: no teacher")
    return fig


# -- 3. feedback efficiency --------------------------------------------------------------------------

def feedback_efficiency(data: FigureData) -> Figure:
    """Return vs cumulative feedback, and the feedback needed to reach the env's threshold."""
    main = main_runs(data.frame)
    taught = main[(main["teacher"] != "none") & (main["feedback_cumulative"] > 0)]
    if taught.empty:
        raise Skipped("no runs in which a teacher gave feedback")
    envs = ordered_envs(taught)
    column, smooth, ylabel = return_curve(main)
    fig, axes = _new_figure(2, len(envs), height_ratios=[3, 2], sharex=False)
    counts: dict[str, set[int]] = {}
    summaries = main_runs(data.summaries)
    for j, env in enumerate(envs):
        in_env = main[(main["env"] == env) & (main["teacher"] != "none")]
        err = base_error_rate(in_env)
        cell = in_env[in_env["error_rate"] == err]
        agents = sort_agents(cell["agent"].unique())
        ax = axes[0, j]
        for agent in agents:
            runs = cell[cell["agent"] == agent]
            _count(counts, agent, runs)
            ret = M.curve(runs, column, data.reps, data.seed, smooth=smooth)
            fed = M.curve(runs, "feedback_cumulative", data.reps, data.seed)[["episode", "iqm"]]
            joined = ret.merge(fed.rename(columns={"iqm": "feedback"}), on="episode")
            _band(ax, joined, agent_color(agent), x="feedback", marker=".")
        ax.set_title(f"{env} · error rate {percent(err)}")
        ax.set_xlabel("cumulative feedback (steps with h ≠ 0)")
        ax.set_ylabel(ylabel if j == 0 else "")
        # The feedback needed to reach the threshold, per agent.
        ax = axes[1, j]
        threshold = data.thresholds.get(env)
        s = summaries[(summaries["env"] == env) & (summaries["teacher"] != "none")
                      & (summaries["error_rate"] == err)]
        if threshold is None or s.empty:
            _no_data(ax, "no return threshold for this env")
            continue
        agg = M.aggregate(s, ["feedback_to_threshold"], reps=max(data.reps, 2000), seed=data.seed)
        agg = agg.set_index("agent").reindex(agents).dropna(subset=["iqm"])
        ys = np.arange(len(agg))
        for y, (agent, r) in zip(ys, agg.iterrows(), strict=True):
            color = agent_color(agent)
            censored = r["reached"] < r["runs"]  # hollow: some runs never got there (a lower bound)
            ax.errorbar([r["iqm"]], [y], xerr=[[r["iqm"] - r["ci_low"]], [r["ci_high"] - r["iqm"]]],
                        color=color, marker="o", capsize=3, ls="none", mfc="white" if censored else color)
            ax.annotate(f"{int(r['reached'])}/{int(r['runs'])} reached", (r["ci_high"], y), xytext=(6, 0),
                        textcoords="offset points", va="center", fontsize="x-small")
        ax.set_yticks(ys, [agent_label(a) for a in agg.index])
        ax.set_ylim(-0.6, len(agg) - 0.4)
        ax.invert_yaxis()
        ax.margins(x=0.25)
        signal = "greedy return" if (s["threshold_signal"] == "eval").all() else "return"
        ax.set_xlabel(f"feedback until {signal} ≥ {threshold:g}\n(hollow: not every run got there; "
                      "those count all their feedback)")
    fig.suptitle("Feedback efficiency" + cap_note(main))
    _legend(fig, counts)
    return fig


# -- 4. partial oracle -------------------------------------------------------------------------------

def partial_oracle(data: FigureData) -> Figure:
    """LunarLander with the can-fly-cannot-land teacher: the agents' return against the teacher's own."""
    part = data.frame[data.frame["teacher"] == "partial"]
    if part.empty:
        raise Skipped("no runs with the partial teacher (teacher=partial)")
    envs = ordered_envs(part)
    fig, axes = _new_figure(len(envs), 2, sharex="row", sharey="row")
    counts: dict[str, set[int]] = {}
    extra = []
    overlay = Overlay(data)
    for i, env in enumerate(envs):
        runs_env = part[part["env"] == env]
        caps = runs_env["max_episode_steps"]
        cap = int(caps.max()) if (caps > 0).all() else None
        refs = {}
        for kind, who in (("partial", "teacher"), ("oracle", "oracle")):
            try:
                refs[who] = cached_expert_returns(data.cache_dir, env, kind, data.teacher_episodes, cap)
            except ValueError:
                continue
        for agent in sort_agents(runs_env["agent"].unique()):
            runs = runs_env[runs_env["agent"] == agent]
            _count(counts, agent, runs)
            color = agent_color(agent)
            _band(axes[i, 0], M.curve(runs, "train_return", data.reps, data.seed, smooth=M.SMOOTHING_WINDOW), color)
            _band(axes[i, 1], M.curve(runs, "eval_return", data.reps, data.seed), color, marker=".")
            # Their LunarLander runs are the paper's partial-oracle experiment.
            overlay.draw(axes[i, 0], runs_env, agent, float(runs["error_rate"].iloc[0]), runs)
        for who, values in refs.items():
            est = M.interval(values, reps=2000, rng=np.random.default_rng(data.seed))
            for ax in axes[i]:
                ax.axhline(est.value, color=agent_color(who), ls=":" if who == "oracle" else "--", lw=1.6)
                ax.axhspan(est.low, est.high, color=agent_color(who), alpha=0.08, lw=0)
        err = float(runs_env["error_rate"].min())
        axes[i, 0].set_title(f"training return ({M.SMOOTHING_WINDOW}-episode moving avg.)")
        axes[i, 1].set_title("greedy eval return")
        axes[i, 0].set_ylabel(f"{env}\nerror rate {percent(err)}\nreturn" if len(envs) > 1 else "return")
        for ax in axes[i]:
            _episode_axis(ax)
        if i == 0:
            for who in refs:
                extra.append(Line2D([], [], color=agent_color(who), ls=":" if who == "oracle" else "--",
                                    label=f"{agent_label(who)}, {len(refs[who])} rollouts"))
    where = f"{envs[0]} · error rate {percent(float(part['error_rate'].min()))}" if len(envs) == 1 else ""
    fig.suptitle(f"Partial oracle: the teacher can fly but cannot land\n{where}{cap_note(part)}")
    _legend(fig, counts, extra=extra + overlay.handles(), note=overlay.note(STATS_NOTE))
    return fig


# -- 5. human sessions -------------------------------------------------------------------------------

def human_sessions(data: FigureData) -> Figure:
    """Per env: the training return and feedback rate of runs taught by people (paper Fig. 5 left)."""
    frame = data.human
    if frame is None or frame.empty:
        raise Skipped("no finished runs with teacher=human in the human experiment")
    envs = ordered_envs(frame)
    fig, axes = _new_figure(2, len(envs), height_ratios=[3, 1.4])
    counts: dict[str, set[int]] = {}
    for j, env in enumerate(envs):
        in_env = frame[frame["env"] == env]
        for agent in sort_agents(in_env["agent"].unique()):
            runs = in_env[in_env["agent"] == agent]
            _count(counts, agent, runs)
            color = agent_color(agent)
            _band(axes[0, j], M.curve(runs, "train_return", data.reps, data.seed, smooth=M.SMOOTHING_WINDOW), color)
            _band(axes[1, j], M.curve(runs, "feedback_rate", data.reps, data.seed), color, scale=100.0, lw=1.0)
        people = in_env["participant"].replace("", np.nan).dropna().nunique()
        who = f"{people} participant{'s' if people != 1 else ''}" if people else "participants not tagged"
        axes[0, j].set_title(f"{env} · human teachers ({who})")
        _episode_axis(axes[1, j])
        axes[1, j].set_ylim(bottom=0)
    axes[0, 0].set_ylabel(f"training return\n({M.SMOOTHING_WINDOW}-episode moving avg.)")
    axes[1, 0].set_ylabel("feedback\n(% of steps)")
    fig.suptitle("Learning from human feedback" + cap_note(frame))
    _legend(fig, counts, note=STATS_NOTE.replace("runs (seeds)", "sessions"), unit="session")
    return fig


# -- 6. aggregate over envs (rliable) ----------------------------------------------------------------

AGGREGATE_NOTE = ("score 0: random actions, 1: the oracle expert; bars: 95% stratified bootstrap CI "
                  "(runs resampled within each env)")


def _aggregate_title(agg, what: str) -> str:
    return f"{what} over {len(agg.envs)} envs ({', '.join(agg.envs)})\n{describe_condition(agg.base)}"


def _interval_rows(ax, rows: list[tuple[str, float, float, float, str]]) -> None:
    """One horizontal CI bar per row (label, value, low, high, colour), a dark tick at the value, top to bottom."""
    for y, (_, value, low, high, color) in enumerate(rows):
        ax.barh(y, high - low, left=low, height=0.6, color=color, alpha=0.75, lw=0)
        ax.vlines(value, y - 0.34, y + 0.34, color="0.1", lw=1.8)
    ax.set_yticks(range(len(rows)), [r[0] for r in rows])
    ax.set_ylim(len(rows) - 0.4, -0.6)
    ax.use_sticky_edges = False  # bars stick to their left end otherwise, and touch the frame
    ax.margins(x=0.06)
    ax.grid(axis="y", visible=False)


def aggregate_intervals_figure(agg) -> Figure:
    """rliable's interval-estimate plot: median, IQM, mean and optimality gap per agent, with CIs.

    ``agg``: a reports.aggregate.Aggregate; its table's base-condition rows are drawn.
    """
    base = agg.table[(agg.table["teacher"] == agg.base[0])
                     & ((agg.table["error_rate"] == agg.base[1]) | pd.isna(agg.base[1]))]
    if base.empty:
        raise Skipped("no agent has runs on every env with a normalised score")
    agents = sort_agents(base["agent"].unique())
    metrics = list(M.AGGREGATE_METRICS)
    fig = Figure(figsize=(3.1 * len(metrics) + 1.2, 0.55 * len(agents) + 2.0), layout="constrained")
    axes = fig.subplots(1, len(metrics), sharey=True, squeeze=False)[0]
    for ax, metric in zip(axes, metrics, strict=True):
        rows = []
        for agent in agents:
            r = base[(base["agent"] == agent) & (base["metric"] == metric)].iloc[0]
            rows.append((f"{agent_label(agent)} ({int(r['runs'])} runs)", r["value"], r["ci_low"], r["ci_high"],
                         agent_color(agent)))
        _interval_rows(ax, rows)
        ax.set_title(metric)
        ax.set_xlabel("normalised score" + (" (lower is better)" if metric == "optimality gap" else ""))
        ax.xaxis.set_major_locator(MaxNLocator(4))
    fig.suptitle(_aggregate_title(agg, f"Normalised {M.SCORE_LABELS.get(agg.metric, agg.metric)}: aggregates"))
    fig.text(0.5, 0, AGGREGATE_NOTE + "; tick: point estimate", ha="center", va="top", fontsize="small")
    return fig


def performance_profile_figure(agg) -> Figure:
    """rliable's performance profile: per agent, the fraction of runs whose normalised score exceeds tau."""
    if not agg.profiles:
        raise Skipped("no agent has runs on every env with a normalised score")
    fig = Figure(figsize=(6.4, 4.6), layout="constrained")
    ax = fig.subplots()
    counts: dict[str, set[int]] = {}
    for agent in sort_agents(agg.profiles):
        prof = agg.profiles[agent]
        color = agent_color(agent)
        ax.plot(prof.taus, prof.fraction, color=color, drawstyle="steps-post")
        ax.fill_between(prof.taus, prof.low, prof.high, color=color, alpha=BAND_ALPHA, lw=0, step="post")
        counts[agent] = {prof.n}
    for tau, who in ((0.0, "random"), (1.0, "oracle")):
        ax.axvline(tau, color="0.35", ls=":", lw=1.2)
        ax.annotate(who, (tau, 1.0), xytext=(3, -2), textcoords="offset points", fontsize="x-small",
                    color="0.35", va="top")
    ax.set_ylim(-0.02, 1.04)
    ax.set_xlabel("normalised score τ")
    ax.set_ylabel("fraction of runs with score > τ")
    ax.set_title(_aggregate_title(agg, "Performance profile"), fontsize="medium")
    _legend(fig, counts, note="lines: fraction of runs (all envs pooled); bands: 95% stratified bootstrap CI")
    return fig


def poi_figure(agg) -> Figure:
    """rliable's probability-of-improvement plot: P(reference > baseline) over the envs, with CIs."""
    if agg.poi.empty:
        raise Skipped(f"no runs of the reference agent {agg.reference!r} on every env")
    ref = agg.reference
    rows = [(f"P({agent_label(ref)} > {agent_label(r.baseline)})", r.poi, r.ci_low, r.ci_high,
             agent_color(r.baseline)) for r in agg.poi.itertuples()]
    fig = Figure(figsize=(6.4, 0.55 * len(rows) + 2.0), layout="constrained")
    ax = fig.subplots()
    _interval_rows(ax, rows)
    ax.axvline(0.5, color="0.35", ls="--", lw=1.2)
    ax.set_xlim(0, 1)
    ax.set_xlabel("probability of improvement")
    ax.set_title(_aggregate_title(agg, "Probability of improvement"), fontsize="medium")
    fig.text(0.5, 0, "per env: share of run pairs where the first scores higher (ties half), averaged over envs;"
                     "\nbars: 95% CI, each agent's runs resampled within each env; tick: point estimate; "
                     "bar colour: the baseline's", ha="center", va="top", fontsize="small")
    return fig


#: File stem -> figure function of the aggregate over envs (reports.aggregate), drawn when the runs span 2+ envs.
AGGREGATE_FIGURES: dict[str, Callable] = {
    "aggregate_intervals": aggregate_intervals_figure,
    "performance_profile": performance_profile_figure,
    "aggregate_poi": poi_figure,
}


#: File stem -> figure function, in the order of the issue.
FIGURES: dict[str, Callable[[FigureData], Figure]] = {
    "sample_efficiency": sample_efficiency,
    "robustness_curves": robustness_curves,
    "robustness_final": robustness_final,
    "feedback_efficiency": feedback_efficiency,
    "partial_oracle": partial_oracle,
    "human": human_sessions,
}


def save(fig: Figure, out: Path, stem: str, formats=("png", "pdf")) -> list[Path]:
    paths = []
    for ext in formats:
        path = out / f"{stem}.{ext}"
        fig.savefig(path, bbox_inches="tight")
        paths.append(path)
    return paths
