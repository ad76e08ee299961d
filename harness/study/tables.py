"""The tables of a stored study: one row per trial, and one per trial x seed (pandas; for the study's outputs)."""

from __future__ import annotations

from typing import Any

import pandas as pd

from harness.study.config import StudyConfig


def trials_frame(study, config: StudyConfig):
    """One row per trial: number, state, value, params, per-seed returns, MLflow run id, duration."""
    rows = []
    for t in study.get_trials(deepcopy=False):
        returns = t.user_attrs.get("seed_returns", [])
        row: dict[str, Any] = {"number": t.number, "state": t.state.name, "value": t.value}
        row.update({name: t.params.get(name) for name in config.param_names})
        row.update({f"seed_{s}": (returns[i] if i < len(returns) else None) for i, s in enumerate(config.seeds)})
        row["seeds_run"] = len(returns)
        row["mlflow_run_id"] = t.user_attrs.get("mlflow_run_id")
        row["worker"] = t.user_attrs.get("worker")
        row["duration_s"] = t.duration.total_seconds() if t.duration else None
        rows.append(row)
    return pd.DataFrame(rows)


def seed_frame(trials, config: StudyConfig):
    """Long format: one row per trial x seed that ran (complete and pruned trials)."""
    rows = []
    for _, r in trials[trials["state"].isin(["COMPLETE", "PRUNED"])].iterrows():
        for s in config.seeds:
            value = r[f"seed_{s}"]
            if value is not None and not pd.isna(value):
                rows.append({"number": r["number"], "state": r["state"], "seed": s, "return": float(value),
                             **{name: r[name] for name in config.param_names}})
    return pd.DataFrame(rows, columns=["number", "state", "seed", "return", *config.param_names])
