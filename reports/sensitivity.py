"""Sensitivity study outputs: the trials table, the paper's sensitivity figure, importances, slices.

Input is an Optuna study plus its trials table (harness.study.tables.trials_frame);
files are written atomically (temp file + rename) because several study
workers may finish at the same time and each writes the full picture.
"""

from __future__ import annotations

import logging
import os
import warnings
from collections.abc import Set as AbstractSet
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
import seaborn as sns

from reports.style import agent_color

log = logging.getLogger(__name__)

#: Axis labels with the paper's symbols for PPMP's fields.
LABELS = {
    "n_q": r"$N_Q$ (samples before the Q-filter)",
    "n_p": r"$N_P$ (uncorrected samples before the predictor)",
    "resolution": r"$d$ (fraction of the action range)",
    "c_s": r"$c_s$ (fraction of the action range)",
    "predictor_sigma": r"$\sigma_{\hat a_c}$ (fraction of the action range)",
    "heads": r"$K$ (actor heads)",
    "lr_actor": "actor learning rate",
    "lr_critic": "critic learning rate",
    "tau": r"$\tau$ (target mixing)",
}

#: Short forms for the heatmap's axes.
SYMBOLS = {"n_q": r"$N_Q$", "n_p": r"$N_P$", "resolution": r"$d$", "c_s": r"$c_s$",
           "predictor_sigma": r"$\sigma_{\hat a_c}$", "heads": r"$K$", "tau": r"$\tau$"}

#: Up to this many distinct values a parameter is drawn as boxes, above as a scatter.
MAX_BOXES = 12


@dataclass(frozen=True)
class Output:
    """One output file, or why it was skipped."""

    name: str
    path: Path | None
    note: str = ""


def _atomic_savefig(fig, path: Path) -> None:
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    fig.savefig(tmp, format=path.suffix.lstrip("."), dpi=150, bbox_inches="tight")
    os.replace(tmp, path)


def _atomic_csv(frame: pd.DataFrame, path: Path) -> None:
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    frame.to_csv(tmp, index=False)
    os.replace(tmp, path)


def sensitivity_figure(seeds: pd.DataFrame, params: list[str], *, agent: str, env: str, budget_steps: int,
                       n_trials: int, log_params: AbstractSet[str] = frozenset(),
                       discrete: set[str] | None = None) -> plt.Figure:
    """Distribution of the per-seed objective for each value of each parameter (paper Fig. 5, top right).

    Each panel pools the other parameters (the paper's marginal view): boxes for
    ``discrete`` parameters (grid points, categoricals; default: at most
    MAX_BOXES distinct values), a scatter for sampled ones. With two discrete
    parameters a last panel shows the mean per combination.
    """
    sns.set_theme(style="whitegrid", context="notebook")
    colour = agent_color(agent)  # the agent's colour in every other figure (reports/style.py)
    gridded = [p for p in params if (p in discrete if discrete is not None else seeds[p].nunique() <= MAX_BOXES)]
    heat = len(params) == 2 and len(gridded) == 2
    n = len(params) + int(heat)
    fig, axes = plt.subplots(1, n, figsize=(4.6 * n, 4.2), squeeze=False, sharey=False)
    axes = axes[0]
    ylabel = f"mean training return,\nfirst {budget_steps:,} env steps"
    for ax, p in zip(axes[:len(params)], params, strict=True):  # the heat map, if any, is the last panel
        if p in gridded:
            order = sorted(seeds[p].unique())
            sns.boxplot(data=seeds, x=p, y="return", order=order, color=colour, ax=ax, width=0.6, saturation=1,
                        showfliers=False, boxprops={"alpha": 0.55})
            sns.stripplot(data=seeds, x=p, y="return", order=order, color="0.15", size=4, jitter=0.15,
                          ax=ax, alpha=0.8)
            ax.set_xticks(range(len(order)), [f"{v:g}" if isinstance(v, (int, float)) else str(v)
                                               for v in order])
        else:
            sns.scatterplot(data=seeds, x=p, y="return", color=colour, ax=ax, edgecolor="0.15", s=30)
            if p in log_params:
                ax.set_xscale("log")
        ax.set_xlabel(LABELS.get(p, p))
        ax.set_ylabel(ylabel if ax is axes[0] else "")
    low, high = seeds["return"].min(), seeds["return"].max()
    pad = 0.05 * (high - low) or 1.0
    for ax in axes[:len(params)]:  # one return scale for every parameter's panel
        ax.set_ylim(low - pad, high + pad)
    if heat:
        a, b = params
        table = seeds.groupby([b, a])["return"].mean().unstack(a).sort_index(ascending=False)
        sns.heatmap(table, annot=True, fmt=".0f", cmap="cividis", ax=axes[-1],
                    cbar_kws={"label": "mean over seeds"})
        axes[-1].set_xlabel(SYMBOLS.get(a, a))
        axes[-1].set_ylabel(SYMBOLS.get(b, b))
        axes[-1].set_title("mean per combination", fontsize=10)
    n_seeds = seeds.groupby("number")["seed"].nunique()
    pruned = int((seeds.drop_duplicates("number")["state"] == "PRUNED").sum())
    most = int(n_seeds.max()) if len(n_seeds) else 0
    fig.suptitle(f"{agent} on {env}: sensitivity ({n_trials} trial{'s' * (n_trials != 1)}, up to {most} "
                 f"seed{'s' * (most != 1)} each{f'; {pruned} pruned after fewer' if pruned else ''})", fontsize=11)
    fig.tight_layout()
    return fig


def write_outputs(study, trials: pd.DataFrame, seeds: pd.DataFrame, params: list[str], out: Path, *,
                  agent: str, env: str, budget_steps: int, log_params: AbstractSet[str] = frozenset(),
                  discrete: set[str] | None = None) -> list[Output]:
    """trials.csv, sensitivity.png/.pdf, importances.png, slice.png in ``out``; skipped ones say why."""
    # Optuna only for the study's own outputs (importances, slices): the figures need the frames alone
    import optuna
    from optuna.trial import TrialState

    out.mkdir(parents=True, exist_ok=True)
    outputs = [Output("trials table", out / "trials.csv")]
    _atomic_csv(trials, out / "trials.csv")

    if seeds.empty:
        outputs.append(Output("sensitivity figure", None, "no trial has finished a seed yet"))
    else:
        fig = sensitivity_figure(seeds, params, agent=agent, env=env, budget_steps=budget_steps,
                                 n_trials=int(seeds["number"].nunique()), log_params=log_params,
                                 discrete=discrete)
        for suffix in ("png", "pdf"):
            _atomic_savefig(fig, out / f"sensitivity.{suffix}")
        plt.close(fig)
        outputs.append(Output("sensitivity figure", out / "sensitivity.png"))

    complete = study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
        values = {t.value for t in complete}
        if len(complete) < 2 or len(values) < 2:
            why = "all with the same value" if len(complete) >= 2 else "fewer"
            outputs.append(Output("parameter importances", None,
                                  f"skipped: needs 2 completed trials with different values ({len(complete)}, {why})"))
        else:
            outputs.append(_optuna_plot("parameter importances", out / "importances.png", lambda:
                           optuna.visualization.matplotlib.plot_param_importances(
                               study, evaluator=optuna.importance.FanovaImportanceEvaluator(seed=0))))
        if not complete:
            outputs.append(Output("slice plot", None, "no completed trial yet"))
        else:
            outputs.append(_optuna_plot("slice plot", out / "slice.png",
                                        lambda: optuna.visualization.matplotlib.plot_slice(study, params=params)))
    return outputs


def _optuna_plot(name: str, path: Path, draw: Any) -> Output:
    """Run one of optuna.visualization.matplotlib's plots and save it; a failure is a skipped output."""
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)  # e.g. a slice through a single value
            axes = draw()
    except Exception as exc:  # e.g. fANOVA on degenerate data; the study itself is fine
        log.warning("%s skipped: %s", name, exc)
        return Output(name, None, f"skipped: {str(exc).splitlines()[0] if str(exc) else type(exc).__name__}")
    first = np.ravel(axes)[0]
    if first.get_legend() is not None and len(np.ravel(axes)) == 1:
        first.get_legend().remove()  # one objective: the legend says nothing and covers bars
    fig = first.figure
    fig.set_size_inches(max(fig.get_size_inches()[0], 6.4), max(fig.get_size_inches()[1], 4.0))
    _atomic_savefig(fig, path)
    plt.close(fig)
    return Output(name, path)
