"""Optuna sensitivity study (paper Fig. 5, top right): how much do PPMP's N_Q and N_P matter?

One trial = one point of the search space (agent config fields, e.g. ``n_q``
and ``n_p``); its objective is the mean training return over the first
``budget_steps`` env steps (the paper: 15,000 on Pendulum), averaged over
several seeds. After each seed the running mean is reported, so a pruner can
stop a hopeless trial before its remaining seeds.

Several processes share one study through one Optuna storage URL (see
studies/distributed.py). Every trial is an MLflow run (params = the trial's params, metrics = per-seed
returns and ``objective``); each seed's training run is nested under it, and
the trials under one run for the study.
"""

from __future__ import annotations

import contextlib
import dataclasses
import itertools
import json
import logging
import math
import os
import socket
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

import numpy as np
import yaml

from agents.registry import get_entry
from harness import names as N
from harness.config import ConfigError, RunConfig
from harness.loop import EpisodeRecord, run_name, run_tags, train
from harness.teachers.factory import TeacherConfig
from harness.tracking import MlflowRun, MlflowTracker

log = logging.getLogger(__name__)

SAMPLERS = ("grid", "tpe", "random")
PRUNERS = ("median", "none")
PARAM_TYPES = ("int", "float", "categorical")
DEFAULT_CONFIG = Path(__file__).with_name("sensitivity.yaml")


class StudyConfigError(ConfigError):
    """A study configuration that cannot run; one line naming what and what was expected."""


# -- the search space ---------------------------------------------------------------------------

@dataclass(frozen=True)
class ParamSpec:
    """One dimension of the search space: an agent config field and its range or grid points."""

    name: str
    """The agent config field it sets (e.g. ``n_q``)."""
    type: str
    """int, float or categorical."""
    low: float | None = None
    """Lower bound for tpe/random (defaults to the smallest grid value)."""
    high: float | None = None
    """Upper bound for tpe/random (defaults to the largest grid value)."""
    log: bool = False
    """Sample on a log scale (tpe/random; needs low > 0)."""
    step: float | None = None
    """Quantisation step for tpe/random (int: default 1)."""
    values: tuple[Any, ...] | None = None
    """The grid points (grid sampler), or the choices of a categorical."""

    def suggest(self, trial) -> Any:
        """Ask ``trial`` (an optuna.Trial) for this dimension's value."""
        if self.type == "categorical":
            return trial.suggest_categorical(self.name, list(self.values or ()))
        if self.type == "int":
            return trial.suggest_int(self.name, int(self.low), int(self.high),
                                     step=int(self.step or 1), log=self.log)
        return trial.suggest_float(self.name, float(self.low), float(self.high), step=self.step, log=self.log)


_PARAM_KEYS = {"type", "low", "high", "log", "step", "values"}


def _field_kind(default: Any) -> str:
    """What a config field holds, from its default: int, float, bool, str or other."""
    if isinstance(default, bool):
        return "bool"
    for kind, cls in (("int", int), ("float", float), ("str", str)):
        if isinstance(default, cls):
            return kind
    return "other"


def parse_param(agent: str, name: str, raw: Any) -> ParamSpec:
    """One search-space entry from the YAML, checked against the agent's config dataclass."""
    where = f"search_space.{name}"
    if isinstance(raw, list):  # shorthand: a bare list of grid points
        raw = {"values": raw}
    if not isinstance(raw, Mapping):
        raise StudyConfigError(f"{where}: expected a mapping with type/low/high/values, got {raw!r}")
    unknown = sorted(set(raw) - _PARAM_KEYS)
    if unknown:
        raise StudyConfigError(f"{where}: unknown key(s) {', '.join(unknown)}; expected some of: "
                               f"{', '.join(sorted(_PARAM_KEYS))}")
    config_cls = get_entry(agent).cls.config_cls  # type: ignore[attr-defined]
    fields = {f.name: f for f in dataclasses.fields(config_cls)}
    if name not in fields:
        raise StudyConfigError(f"{where}: {name!r} is not a {agent} config field; expected one of: "
                               f"{', '.join(fields)}")
    kind = _field_kind(fields[name].default)
    if kind == "other":
        raise StudyConfigError(f"{where}: {name} holds {type(fields[name].default).__name__} values; only "
                               "int, float, bool and str fields can be searched")
    ptype = raw.get("type") or {"int": "int", "float": "float"}.get(kind, "categorical")
    if ptype not in PARAM_TYPES:
        raise StudyConfigError(f"{where}: unknown type {ptype!r}; expected one of: {', '.join(PARAM_TYPES)}")
    allowed = {"int": ("int", "categorical"), "float": ("float", "categorical")}.get(kind, ("categorical",))
    if ptype not in allowed:
        raise StudyConfigError(f"{where}: {name} is {'an' if kind == 'int' else 'a'} {kind} field of the {agent} config; type {ptype} does "
                               f"not fit (expected {' or '.join(allowed)})")
    values = raw.get("values")
    if values is not None:
        if not isinstance(values, list) or not values:
            raise StudyConfigError(f"{where}.values: expected a non-empty list, got {values!r}")
        for v in values:
            _check_value(where, name, kind, v)
        if len({json.dumps(v) for v in values}) != len(values):
            raise StudyConfigError(f"{where}.values: repeated value in {values}")
        values = [float(v) if kind == "float" else v for v in values]
    if ptype == "categorical":
        if values is None:
            raise StudyConfigError(f"{where}: a categorical needs values: [...]")
        extra = sorted({"low", "high", "log", "step"} & set(raw))
        if extra:
            raise StudyConfigError(f"{where}: a categorical takes values only, not {', '.join(extra)}")
        return ParamSpec(name, ptype, values=tuple(values))
    low, high = raw.get("low"), raw.get("high")
    for key, v in (("low", low), ("high", high), ("step", raw.get("step"))):
        if v is not None:
            _check_value(f"{where}.{key}", name, kind, v)
    if values is not None:
        low = min(values) if low is None else low
        high = max(values) if high is None else high
    if low is None or high is None:
        raise StudyConfigError(f"{where}: needs low and high (or values)")
    if low > high:
        raise StudyConfigError(f"{where}: low {low} > high {high}")
    log_scale = raw.get("log", False)
    if not isinstance(log_scale, bool):
        raise StudyConfigError(f"{where}.log: expected true or false, got {log_scale!r}")
    if log_scale and low <= 0:
        raise StudyConfigError(f"{where}: a log scale needs low > 0, got {low}")
    step = raw.get("step")
    if step is not None and (step <= 0 or (log_scale and ptype == "float")):
        raise StudyConfigError(f"{where}.step: expected a positive step (and no step on a float log scale), "
                               f"got {step}")
    if values is not None:
        outside = [v for v in values if not low <= v <= high]
        if outside:
            raise StudyConfigError(f"{where}.values: {outside} outside [low, high] = [{low}, {high}]")
    cast = int if ptype == "int" else float
    return ParamSpec(name, ptype, cast(low), cast(high), log_scale, None if step is None else cast(step),
                     None if values is None else tuple(values))


def _check_value(where: str, name: str, kind: str, v: Any) -> None:
    ok = {"int": isinstance(v, int) and not isinstance(v, bool),
          "float": isinstance(v, (int, float)) and not isinstance(v, bool),
          "bool": isinstance(v, bool), "str": isinstance(v, str)}[kind]
    if not ok:
        raise StudyConfigError(f"{where}: {v!r} is not a valid {kind} for {name}")


# -- the study configuration ----------------------------------------------------------------------

@dataclass(frozen=True)
class StudyConfig:
    """What a sensitivity study searches and how each trial is measured (sensitivity.yaml)."""

    space: tuple[ParamSpec, ...]
    """The search space: agent config fields."""
    name: str = "ppmp-sensitivity"
    """Optuna study name (processes with the same name and storage share the study)."""
    sampler: str = "grid"
    """grid (every combination of the values, once), tpe or random."""
    trials: int | None = None
    """Global trial cap over all processes; None = the grid size (grid) or 20."""
    seeds: tuple[int, ...] = (0, 1)
    """Master seeds each trial is trained with; the objective is their mean."""
    pruner: str = "median"
    """median (Optuna's MedianPruner, compared per seed index) or none."""
    pruner_startup_trials: int = 4
    """The median pruner prunes nothing until this many trials finished."""
    sampler_seed: int = 0
    """Seed of the sampler (grid order, tpe/random draws; combined with the trial number)."""
    env_id: str = "Pendulum-v1"
    """The gymnasium env."""
    agent: str = "ppmp"
    """The registered agent whose config is searched."""
    budget_steps: int = 15_000
    """The objective averages training returns of the episodes within the first this many env steps."""
    max_episode_steps: int | None = None
    """Cut episodes shorter than the env's own limit (tests)."""
    overrides: Mapping[str, Any] = field(default_factory=dict)
    """Agent config fields fixed for every trial (the searched ones are set on top)."""
    teacher: TeacherConfig | None = None
    """The teacher; None = the env's oracle for agents that take feedback."""

    @property
    def param_names(self) -> list[str]:
        return [p.name for p in self.space]

    @property
    def episode_limit(self) -> int:
        """Steps per episode at most: ``max_episode_steps`` or the env's own time limit."""
        if self.max_episode_steps is not None:
            return self.max_episode_steps
        from harness.envs import env_spec

        limit = env_spec(self.env_id).max_episode_steps
        if not limit:
            raise StudyConfigError(f"{self.env_id} has no time limit; set run.max_episode_steps")
        return int(limit)

    @property
    def episodes(self) -> int:
        """Training episodes per seed: enough to fill the budget when every episode runs to the limit."""
        return math.ceil(self.budget_steps / self.episode_limit)

    def grid_points(self) -> list[dict[str, Any]]:
        """Every combination of the grid values, in a fixed shuffled order (a capped grid stays spread)."""
        names = self.param_names
        axes = [p.values or () for p in self.space]
        points = [dict(zip(names, combo)) for combo in itertools.product(*axes)]
        order = np.random.default_rng(self.sampler_seed).permutation(len(points))
        return [points[i] for i in order]

    @property
    def trial_cap(self) -> int:
        if self.sampler == "grid":
            size = len(self.grid_points())
            return min(self.trials, size) if self.trials else size
        return self.trials or 20

    def run_config(self, seed: int, params: Mapping[str, Any]) -> RunConfig:
        """The training run of one seed of one trial.

        A searched ``resolution`` (the d the agent assumes) is also the oracle's
        threshold, unless run.teacher fixes one: the paper's d is one number.
        """
        teacher = self.teacher
        cls = get_entry(self.agent).cls
        if "resolution" in params and cls.assumes_resolution and cls.takes_feedback and \
                (teacher is None or teacher.resolution is None):
            teacher = dataclasses.replace(teacher or TeacherConfig(), resolution=float(params["resolution"]))
        return RunConfig(env_id=self.env_id, agent=self.agent, seed=seed, episodes=self.episodes,
                         teacher=teacher, agent_overrides={**self.overrides, **params}, eval_every=0,
                         eval_episodes=0, max_episode_steps=self.max_episode_steps, checkpoint=False)

    def validate(self) -> None:
        """Raise StudyConfigError (one line) for anything that cannot run; touches no storage."""
        if self.sampler not in SAMPLERS:
            raise StudyConfigError(f"unknown sampler {self.sampler!r}; expected one of: {', '.join(SAMPLERS)}")
        if self.pruner not in PRUNERS:
            raise StudyConfigError(f"unknown pruner {self.pruner!r}; expected one of: {', '.join(PRUNERS)}")
        if not self.name or not isinstance(self.name, str):
            raise StudyConfigError(f"study name must be a non-empty string, got {self.name!r}")
        if not self.space:
            raise StudyConfigError("search_space is empty; name at least one agent config field")
        if self.trials is not None and (not isinstance(self.trials, int) or self.trials <= 0):
            raise StudyConfigError(f"trials must be a positive integer, got {self.trials!r}")
        if not self.seeds or len(set(self.seeds)) != len(self.seeds):
            raise StudyConfigError(f"seeds must be a non-empty list of distinct integers, got {list(self.seeds)}")
        if not isinstance(self.budget_steps, int) or self.budget_steps <= 0:
            raise StudyConfigError(f"budget_steps must be a positive integer, got {self.budget_steps!r}")
        if not isinstance(self.pruner_startup_trials, int) or self.pruner_startup_trials < 0:
            raise StudyConfigError(f"pruner_startup_trials must be >= 0, got {self.pruner_startup_trials!r}")
        if self.sampler == "grid":
            missing = [p.name for p in self.space if not p.values]
            if missing:
                raise StudyConfigError(f"the grid sampler needs values: [...] for {', '.join(missing)}")
        else:
            for p in self.space:
                if p.type != "categorical" and (p.low is None or p.high is None):
                    raise StudyConfigError(f"search_space.{p.name}: {self.sampler} needs low and high")
        clash = sorted(set(self.overrides) & set(self.param_names))
        if clash:
            raise StudyConfigError(f"{', '.join(clash)} both fixed in run.overrides and searched; drop one")
        # Every value of every dimension must make a valid run and an agent (whose own checks run at
        # construction), the other dimensions at their first value.
        base = {p.name: self._values(p)[0] for p in self.space}
        try:
            self.episode_limit
            self.run_config(self.seeds[0], base).validate()
        except ConfigError as exc:
            raise StudyConfigError(str(exc)) from None
        from agents import make_agent
        from harness.envs import make_env

        env = make_env(self.env_id)
        try:
            for p in self.space:
                for value in self._values(p):
                    params = {**base, p.name: value}
                    try:
                        self.run_config(self.seeds[0], params).validate()
                        make_agent(self.agent, env.observation_space, env.action_space, seed=0,
                                   **{**self.overrides, **params})
                    except (ValueError, TypeError) as exc:
                        raise StudyConfigError(f"search_space.{p.name}={value!r}: {exc}") from None
        finally:
            env.close()

    def _values(self, p: ParamSpec) -> list[Any]:
        """The values a trial can take on ``p``: its grid points, choices, or both bounds."""
        if p.type == "categorical" or (self.sampler == "grid" and p.values):
            return list(p.values or ())
        return [p.low, p.high]

    def fingerprint(self) -> dict[str, Any]:
        """What makes two processes' trials comparable; a study refuses a different one."""
        return json.loads(json.dumps({
            "env": self.env_id, "agent": self.agent, "budget_steps": self.budget_steps,
            "max_episode_steps": self.max_episode_steps, "seeds": list(self.seeds),
            "overrides": dict(self.overrides), "sampler": self.sampler,
            "teacher": dataclasses.asdict(self.teacher) if self.teacher else None,
            "space": [dataclasses.asdict(p) for p in self.space],
        }, default=str))


_SECTIONS = {
    "study": {"name", "sampler", "trials", "seeds", "pruner", "pruner_startup_trials", "sampler_seed"},
    "run": {"env", "agent", "budget_steps", "max_episode_steps", "overrides", "teacher"},
    "search_space": None,
}


def load_config(path: Path | str | None = None, **cli: Any) -> StudyConfig:
    """Read a study YAML, apply CLI overrides (None = keep) and validate; one-line errors."""
    path = Path(path or DEFAULT_CONFIG)
    try:
        raw = yaml.safe_load(path.read_text()) or {}
    except FileNotFoundError:
        raise StudyConfigError(f"study config {path} does not exist") from None
    except yaml.YAMLError as exc:
        raise StudyConfigError(f"study config {path} is not valid YAML: {str(exc).splitlines()[0]}") from None
    if not isinstance(raw, dict):
        raise StudyConfigError(f"study config {path}: expected sections study/run/search_space")
    unknown = sorted(set(raw) - set(_SECTIONS))
    if unknown:
        raise StudyConfigError(f"study config {path}: unknown section(s) {', '.join(unknown)}; expected: "
                               f"{', '.join(_SECTIONS)}")
    study, run = raw.get("study") or {}, raw.get("run") or {}
    for section, body in (("study", study), ("run", run)):
        if not isinstance(body, dict):
            raise StudyConfigError(f"{section}: expected a mapping, got {body!r}")
        bad = sorted(set(body) - _SECTIONS[section])  # type: ignore[operator]
        if bad:
            raise StudyConfigError(f"{section}: unknown key(s) {', '.join(bad)}; expected some of: "
                                   f"{', '.join(sorted(_SECTIONS[section]))}")  # type: ignore[arg-type]
    agent = run.get("agent", "ppmp")
    try:
        get_entry(agent)
    except ValueError as exc:
        raise StudyConfigError(f"run.agent: {exc}") from None
    space_raw = raw.get("search_space") or {}
    if not isinstance(space_raw, dict):
        raise StudyConfigError("search_space: expected a mapping of agent config field -> range")
    space = tuple(parse_param(agent, str(name), entry) for name, entry in space_raw.items())
    teacher = run.get("teacher")
    if teacher is not None:
        if not isinstance(teacher, dict):
            raise StudyConfigError(f"run.teacher: expected a mapping, got {teacher!r}")
        try:
            teacher = TeacherConfig(**teacher)
        except TypeError as exc:
            raise StudyConfigError(f"run.teacher: {exc}") from None
    overrides = run.get("overrides") or {}
    if not isinstance(overrides, dict):
        raise StudyConfigError(f"run.overrides: expected a mapping, got {overrides!r}")
    seeds = cli.get("seeds") if cli.get("seeds") is not None else study.get("seeds", 2)
    config = StudyConfig(
        space=space,
        name=cli.get("study_name") or study.get("name", "ppmp-sensitivity"),
        sampler=cli.get("sampler") or study.get("sampler", "grid"),
        trials=cli.get("trials") or study.get("trials"),
        seeds=_seeds(seeds),
        pruner=study.get("pruner", "median"),
        pruner_startup_trials=study.get("pruner_startup_trials", 4),
        sampler_seed=study.get("sampler_seed", 0),
        env_id=run.get("env", "Pendulum-v1"), agent=agent,
        budget_steps=cli.get("budget_steps") or run.get("budget_steps", 15_000),
        max_episode_steps=run.get("max_episode_steps"), overrides=overrides, teacher=teacher,
    )
    config.validate()
    return config


def _seeds(value: Any) -> tuple[int, ...]:
    """``3`` = seeds 0, 1, 2; a list = those seeds."""
    if isinstance(value, int) and not isinstance(value, bool):
        if value <= 0:
            raise StudyConfigError(f"seeds must be a positive count or a list of seeds, got {value}")
        return tuple(range(value))
    if isinstance(value, list) and all(isinstance(s, int) and not isinstance(s, bool) for s in value):
        return tuple(value)
    raise StudyConfigError(f"seeds must be a positive count or a list of integers, got {value!r}")


# -- the objective ------------------------------------------------------------------------------

def budget_return(records: Sequence[EpisodeRecord], budget_steps: int) -> float:
    """Mean training return of the episodes that start within the first ``budget_steps`` env steps."""
    inside = [r.train_return for r in records if r.env_steps - r.steps < budget_steps]
    if not inside:
        raise ValueError("no episode started within the budget")
    return float(np.mean(inside))


class StudyProgress(Protocol):
    """What a worker tells its caller (the CLI draws progress bars from it)."""

    def trial_started(self, number: int, params: dict[str, Any]) -> None: ...
    def episode(self, record: EpisodeRecord) -> None: ...
    def seed_finished(self, number: int, seed_index: int, value: float) -> None: ...
    def trial_finished(self, number: int, state: str, value: float | None) -> None: ...


class NoProgress:
    def trial_started(self, number: int, params: dict[str, Any]) -> None: ...
    def episode(self, record: EpisodeRecord) -> None: ...
    def seed_finished(self, number: int, seed_index: int, value: float) -> None: ...
    def trial_finished(self, number: int, state: str, value: float | None) -> None: ...


def run_trial(trial, config: StudyConfig, tracker: MlflowTracker, study_run_id: str | None,
              progress: StudyProgress) -> float:
    """Train every seed of one trial, reporting the running mean after each; the objective value.

    Raises optuna.TrialPruned when the pruner stops the trial between seeds.
    """
    import optuna

    params = {p.name: p.suggest(trial) for p in config.space}
    progress.trial_started(trial.number, params)
    study_tags = {N.OPTUNA_STUDY: trial.study.study_name, N.OPTUNA_TRIAL: str(trial.number)}
    label = " ".join(f"{k}={_short(v)}" for k, v in params.items())
    trun = tracker.start_run(f"trial {trial.number} {label}", {**study_tags, N.KIND: N.KIND_TRIAL,
                             N.AGENT: config.agent, N.ENV: config.env_id, N.SAMPLER: config.sampler},
                             parent_run_id=study_run_id)
    trial.set_user_attr("mlflow_run_id", trun.run_id)
    trial.set_user_attr("worker", f"{socket.gethostname()}:{os.getpid()}")
    trun.log_params({**params, "env": config.env_id, "agent": config.agent,
                     "budget_steps": config.budget_steps, "seeds": ",".join(map(str, config.seeds))})
    returns: list[float] = []
    try:
        for i, seed in enumerate(config.seeds):
            run_cfg = config.run_config(seed, params)
            with tracker.run(run_name(run_cfg), {**run_tags(run_cfg), **study_tags, N.KIND: N.KIND_SEED},
                             parent_run_id=trun.run_id) as mrun:
                result = train(run_cfg, mrun, on_episode=progress.episode)
                value = budget_return(result.records, config.budget_steps)
                mrun.log_metrics({N.BUDGET_RETURN: value}, step=0)
            returns.append(value)
            running = float(np.mean(returns))
            trial.set_user_attr("seed_returns", returns)
            trial.report(running, i)
            trun.log_metrics({f"{N.SEED_RETURN}{seed}": value}, step=0)
            trun.log_metrics({N.OBJECTIVE_RUNNING: running}, step=i)
            progress.seed_finished(trial.number, i, value)
            if i + 1 < len(config.seeds) and trial.should_prune():
                trun.set_tags({N.OPTUNA_STATE: "PRUNED"})
                trun.end("FINISHED")
                raise optuna.TrialPruned(f"running mean {running:.1f} after {i + 1} seed(s)")
        objective = float(np.mean(returns))
        trun.log_metrics({N.OBJECTIVE: objective}, step=len(returns))
        trun.set_tags({N.OPTUNA_STATE: "COMPLETE"})
        trun.end("FINISHED")
        return objective
    except optuna.TrialPruned:
        raise
    except KeyboardInterrupt:
        _end_quietly(trun, "KILLED")
        raise
    except BaseException:
        import traceback

        with contextlib.suppress(Exception):
            trun.log_text(traceback.format_exc(), "traceback.txt")
        _end_quietly(trun, "FAILED")
        raise


def _end_quietly(run: MlflowRun, status: str) -> None:
    with contextlib.suppress(Exception):
        run.set_tags({N.OPTUNA_STATE: "FAIL"})
        run.end(status)


def _short(v: Any) -> str:
    return f"{v:.4g}" if isinstance(v, float) else str(v)


# -- tables -------------------------------------------------------------------------------------

def trials_frame(study, config: StudyConfig):
    """One row per trial: number, state, value, params, per-seed returns, MLflow run id, duration."""
    import pandas as pd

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
    import pandas as pd

    rows = []
    for _, r in trials[trials["state"].isin(["COMPLETE", "PRUNED"])].iterrows():
        for s in config.seeds:
            value = r[f"seed_{s}"]
            if value is not None and not pd.isna(value):
                rows.append({"number": r["number"], "state": r["state"], "seed": s, "return": float(value),
                             **{name: r[name] for name in config.param_names}})
    return pd.DataFrame(rows, columns=["number", "state", "seed", "return", *config.param_names])
