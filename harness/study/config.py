"""Optuna sensitivity study (paper Fig. 5, top right): how much do PPMP's N_Q and N_P matter?

One trial = one point of the search space (agent config fields, e.g. ``n_q``
and ``n_p``); its objective is the mean training return over the first
``budget_steps`` env steps (the paper: 15,000 on Pendulum), averaged over
several seeds. After each seed the running mean is reported, so a pruner can
stop a hopeless trial before its remaining seeds.

Several processes share one study through one Optuna storage URL (see
harness/study/storage.py); each runs its trials' seeds as grid cells (harness/study/engine.py). Every
trial is an MLflow run (params = the trial's params, metrics = per-seed returns and ``objective``);
each seed's training run is nested under it, and the trials under one run for the study.

A study file (``StudyFile``: sections study, run, search_space) is read through
harness/schema.py, as grid files are; each ``search_space`` entry becomes an
Optuna distribution (``search_dimension``), whose own checks give the file's
one-line errors at ``search_space.FIELD``.
"""

from __future__ import annotations

import copy
import dataclasses
import itertools
import json
import logging
import math
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any, Literal, Protocol

import numpy as np
from optuna.distributions import BaseDistribution, CategoricalDistribution, FloatDistribution, IntDistribution
from pydantic import AfterValidator, BeforeValidator, Field

from agents import make_agent
from agents.registry import coerce_field, config_fields, get_entry
from harness.config import ConfigError, RunConfig, implicit_values
from harness.envs import check_env_id, env_spec, make_env
from harness.fields import field_range
from harness.schema import Number, Strict, TeacherSpec, load_file, settings_model, settings_of, settings_problem
from harness.setpath import Assignment
from harness.study.options import DEFAULT_CONFIG, Pruner, Sampler
from harness.teachers.factory import TeacherConfig
from harness.teachers.models import ModelError

log = logging.getLogger(__name__)


class StudyConfigError(ConfigError):
    """A study configuration that cannot run; one line naming what and what was expected."""


# -- the study file ------------------------------------------------------------------------------


def _none_is_empty(value: Any) -> Any:
    return {} if value is None else value  # "study:" with nothing under it


#: A master seed's range (RunConfig.seed's).
_SEED = field_range(RunConfig, "seed")


def _seeds(value: Any) -> tuple[int, ...]:
    """``3`` = seeds 0, 1, 2; a list = those seeds."""
    if isinstance(value, int) and not isinstance(value, bool) and value > 0:
        return tuple(range(value))
    if isinstance(value, list) and value and len(set(value)) == len(value) and all(_SEED.holds(s) for s in value):
        return tuple(value)
    raise ValueError("a positive count of seeds or a non-empty list of distinct integer seeds >= 0")


class SearchDimension(Strict):
    """One entry of ``search_space``: an agent config field's range, grid points or choices.

    A bare list is short for ``{values: [...]}``.
    """

    type: Literal["int", "float", "categorical"] | None = None
    """int, float or categorical (default: the field's own; bool and str fields are categorical)."""
    low: Number | None = None
    """Lower bound for tpe/random (default: the smallest of ``values``)."""
    high: Number | None = None
    """Upper bound for tpe/random (default: the largest of ``values``)."""
    log: bool = False
    """Sample on a log scale (tpe/random; needs low > 0)."""
    step: Number | None = None
    """Quantisation step for tpe/random (int: default 1; none on a float log scale)."""
    values: list[Any] | None = Field(default=None, min_length=1)
    """The grid points (grid sampler), or the choices of a categorical."""


class StudySection(Strict):
    """How the study searches (``study:``)."""

    name: Annotated[str, Field(min_length=1)] = "ppmp-sensitivity"
    """Optuna study name (processes with the same name and storage share the study)."""
    sampler: Sampler = "grid"
    """grid (every combination of the values, once), tpe or random."""
    trials: Annotated[int, Field(gt=0)] | None = None
    """Global trial cap over all processes; default: the grid size (grid) or 20."""
    seeds: Annotated[Any, AfterValidator(_seeds)] = Field(default=2, validate_default=True)
    """Seeds per trial: a count S (seeds 0..S-1) or a list of seeds; the objective is their mean."""
    pruner: Pruner = "median"
    """median (Optuna's MedianPruner, compared after each seed) or none."""
    pruner_startup_trials: Annotated[int, Field(ge=0)] = 4
    """The median pruner prunes nothing until this many trials finished."""
    sampler_seed: Annotated[int, Field(ge=0)] = 0
    """Seed of the sampler (grid order, tpe/random draws; combined with the trial number)."""


class _RunKeys(Strict):
    """What each trial trains (``run:``): the env, agent, budget, fixed agent fields and teacher, and
    RunConfig's run settings (``max_episode_steps``, ``preset``, ``env_kwargs``, ...) as keys."""

    env: str = "Pendulum-v1"
    """The gymnasium env id."""
    agent: str = "ppmp"
    """The registered agent whose config is searched (``ppmp agents``)."""
    budget_steps: Annotated[int, Field(gt=0)] = 15_000
    """The objective averages the training returns of the episodes within the first this many env steps."""
    overrides: Annotated[dict[str, Any], BeforeValidator(_none_is_empty)] = Field(default_factory=dict)
    """Agent config fields fixed for every trial (the searched ones are set on top)."""
    teacher: TeacherSpec | None = None
    """The teacher; default: the env's oracle for agents that take feedback."""


#: Run settings where a study's default is not RunConfig's: its objective reads training returns only.
STUDY_SETTINGS = {"eval_every": 0, "eval_episodes": 0, "checkpoint": False}

# The run settings are made into keys from RunConfig at import time (harness/schema.py settings_model);
# code reads them through settings_of, so mypy sees only the hand-written keys.
if TYPE_CHECKING:
    RunSection = _RunKeys
else:
    RunSection = settings_model("RunSection", _RunKeys.__doc__, base=_RunKeys, defaults=STUDY_SETTINGS)


class StudyFile(Strict):
    """A study file (studies/sensitivity.yaml): three sections, only ``search_space`` required."""

    missing_hint = {"search_space": "a mapping from agent config field to its grid points or range "
                                    "(e.g. n_q: [1000, 4000])"}

    study: Annotated[StudySection, BeforeValidator(_none_is_empty)] = Field(default_factory=StudySection)
    """How the study searches."""
    run: Annotated[RunSection, BeforeValidator(_none_is_empty)] = Field(default_factory=RunSection)
    """What each trial trains."""
    search_space: dict[str, Annotated[SearchDimension, BeforeValidator(
        lambda v: {"values": v} if isinstance(v, list) else v)]]
    """Agent config field -> its dimension."""


# -- the search space ---------------------------------------------------------------------------


def _kind(default: Any) -> str:
    """What a config field holds, from its default: int, float, bool, str or other."""
    for kind, cls in (("bool", bool), ("int", int), ("float", float), ("str", str)):
        if isinstance(default, cls):
            return kind
    return "other"


def search_dimension(agent: str, name: str, dim: SearchDimension) -> tuple[BaseDistribution, SearchDimension]:
    """The Optuna distribution of ``search_space.NAME`` and the entry normalised (its type filled in,
    bounds from the values, every value as the field holds it); StudyConfigError at the key path.

    Optuna's distributions check their own arguments (low <= high, log needs low > 0, no step on a
    float log scale, ...); what is checked here is what Optuna cannot know: the field, its type,
    and grid values inside the range and distinct.
    """
    where = f"search_space.{name}"
    ptype = _search_type(agent, name, dim, where)

    def typed(value: Any, at: str) -> Any:
        try:
            return coerce_field(agent, name, value)
        except ValueError as exc:
            raise StudyConfigError(f"{at}: {exc}") from None

    values = None if dim.values is None else [typed(v, f"{where}.values[{i}]") for i, v in enumerate(dim.values)]
    seen: list[Any] = []
    for v in values or []:
        if v in seen:
            raise StudyConfigError(f"{where}.values: {v!r} is listed twice")
        seen.append(v)
    if ptype == "categorical":
        return _categorical(dim, values, where), dim.model_copy(update={"type": ptype, "values": values})
    low = typed(dim.low, f"{where}.low") if dim.low is not None else (min(values) if values else None)
    high = typed(dim.high, f"{where}.high") if dim.high is not None else (max(values) if values else None)
    if low is None or high is None:
        raise StudyConfigError(f"{where}: no range; expected low and high (or values)")
    step = None if dim.step is None else typed(dim.step, f"{where}.step")
    dist: BaseDistribution
    if ptype == "int":
        dist = _optuna(where, IntDistribution, low=low, high=high, log=dim.log, step=1 if step is None else step)
    else:
        dist = _optuna(where, FloatDistribution, low=low, high=high, log=dim.log, step=step)
    outside = [v for v in values or [] if not low <= v <= high]
    if outside:
        raise StudyConfigError(f"{where}.values: {outside} outside [low, high] = [{low}, {high}]; expected values "
                               "inside the range")
    return dist, dim.model_copy(update={"type": ptype, "low": low, "high": high, "step": step, "values": values})


def _search_type(agent: str, name: str, dim: SearchDimension, where: str) -> str:
    """int, float or categorical: the entry's type, or the one its field's default implies; checked against it."""
    fields = config_fields(agent)
    if name not in fields:
        raise StudyConfigError(f"{where}: not a field of the {agent} config; expected one of: {', '.join(fields)}")
    kind = _kind(fields[name].default)
    if kind == "other":
        raise StudyConfigError(f"{where}: {name} holds {type(fields[name].default).__name__} values; expected "
                               "an int, float, bool or str field (only those can be searched)")
    ptype = dim.type or {"int": "int", "float": "float"}.get(kind, "categorical")
    allowed = {"int": ("int", "categorical"), "float": ("float", "categorical")}.get(kind, ("categorical",))
    if ptype not in allowed:
        raise StudyConfigError(f"{where}.type: {name} is {'an' if kind == 'int' else 'a'} {kind} field of the "
                               f"{agent} config; expected {' or '.join(allowed)}, got {ptype}")
    return ptype


def _categorical(dim: SearchDimension, values: list[Any] | None, where: str) -> BaseDistribution:
    extra = [k for k in ("low", "high", "log", "step") if k in dim.model_fields_set]
    if extra:
        raise StudyConfigError(f"{where}: a categorical takes values only; expected no {', '.join(extra)}")
    if values is None:
        raise StudyConfigError(f"{where}: a categorical needs its choices; expected values: [...]")
    return _optuna(where, CategoricalDistribution, choices=values)


def _optuna(where: str, cls: type[BaseDistribution], **kwargs: Any) -> BaseDistribution:
    """``cls(**kwargs)``, its ValueError (or its warning that it moved ``high``) one line at ``where``."""
    args = ", ".join(f"{k}={v!r}" for k, v in kwargs.items())
    with warnings.catch_warnings():
        warnings.simplefilter("error", UserWarning)
        try:
            return cls(**kwargs)
        except (ValueError, UserWarning) as exc:
            reason = str(exc).splitlines()[0].rstrip(".")
            raise StudyConfigError(f"{where}: optuna's {cls.__name__}({args}) refuses it: {reason}") from None


def suggest(trial, name: str, dist: BaseDistribution) -> Any:
    """Ask ``trial`` (an optuna.Trial) for ``name`` from ``dist``, through Optuna's public suggest API."""
    if isinstance(dist, CategoricalDistribution):
        return trial.suggest_categorical(name, list(dist.choices))
    if isinstance(dist, IntDistribution):
        return trial.suggest_int(name, dist.low, dist.high, step=dist.step, log=dist.log)
    if isinstance(dist, FloatDistribution):
        return trial.suggest_float(name, dist.low, dist.high, step=dist.step, log=dist.log)
    raise TypeError(f"no suggest for {type(dist).__name__}")


# -- the study configuration ----------------------------------------------------------------------

@dataclass(frozen=True)
class StudyConfig:
    """What a sensitivity study searches and how each trial is measured (a study file, resolved)."""

    space: Mapping[str, BaseDistribution]
    """The search space: agent config field -> the Optuna distribution a trial draws it from."""
    dimensions: Mapping[str, SearchDimension] = field(default_factory=dict)
    """The file's search space, normalised (types filled in, bounds from the values, values typed as
    the fields): the grid points, and what ``fingerprint`` records."""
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
    overrides: Mapping[str, Any] = field(default_factory=dict)
    """Agent config fields fixed for every trial (the searched ones are set on top)."""
    teacher: TeacherConfig | None = None
    """The teacher; None = the env's oracle for agents that take feedback."""
    settings: Mapping[str, Any] = field(default_factory=lambda: dict(STUDY_SETTINGS))
    """RunConfig's run settings for every seed's run (``max_episode_steps``, ``preset``, ...; the file's
    ``run:`` keys); those not given keep RunConfig's defaults, except STUDY_SETTINGS'."""

    @property
    def max_episode_steps(self) -> int | None:
        """The time limit of every episode in place of the env's (None: the env's)."""
        return self.settings.get("max_episode_steps")

    @property
    def param_names(self) -> list[str]:
        return list(self.space)

    @property
    def grid_values(self) -> dict[str, list[Any]]:
        """Each searched field's grid points (empty where the file gives none)."""
        return {name: list(self.dimensions[name].values or ()) if name in self.dimensions else []
                for name in self.space}

    @property
    def log_params(self) -> set[str]:
        """The fields sampled on a log scale."""
        return {name for name, dist in self.space.items() if getattr(dist, "log", False)}

    @property
    def discrete_params(self) -> set[str]:
        """The fields that take a few values (grid points or choices), drawn as categories."""
        return {name for name, dist in self.space.items()
                if self.sampler == "grid" or isinstance(dist, CategoricalDistribution)}

    @property
    def episode_limit(self) -> int:
        """Steps per episode at most: ``max_episode_steps`` or the env's own time limit."""
        if self.max_episode_steps is not None:
            return self.max_episode_steps
        limit = env_spec(self.env_id).max_episode_steps
        if not limit:
            raise StudyConfigError(f"run.env: {self.env_id} has no time limit; set run.max_episode_steps")
        return int(limit)

    @property
    def episodes(self) -> int:
        """Training episodes per seed: enough to fill the budget when every episode runs to the limit."""
        return math.ceil(self.budget_steps / self.episode_limit)

    def grid_points(self) -> list[dict[str, Any]]:
        """Every combination of the grid values, in a fixed shuffled order (a capped grid stays spread)."""
        grid = self.grid_values
        points = [dict(zip(grid, combo, strict=True)) for combo in itertools.product(*grid.values())]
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
                         teacher=teacher, agent_overrides={**self.overrides, **params},
                         **{**STUDY_SETTINGS, **copy.deepcopy(dict(self.settings))})

    def validate(self) -> None:
        """Raise StudyConfigError (one line, at a key path where there is one) for anything that cannot run.

        The file's structure and types are the StudyFile model's; this checks what needs the
        agent and the env. Touches no storage.
        """
        if not self.space:
            raise StudyConfigError("search_space: empty; expected at least one agent config field")
        if self.sampler == "grid":
            missing = [name for name, values in self.grid_values.items() if not values]
            if missing:
                raise StudyConfigError(f"search_space.{missing[0]}: the grid sampler needs grid points; expected "
                                       "values: [...]")
        for name in self.overrides:
            if name in self.space:
                raise StudyConfigError(f"run.overrides.{name}: also searched (search_space.{name}); expected "
                                       "it in one of the two")
        # Every value of every dimension must make a valid run and an agent (whose own checks run at
        # construction), the other dimensions at their first value.
        base = {name: self._values(name)[0] for name in self.space}
        try:
            _ = self.episode_limit  # raises for an env without a time limit
            self.run_config(self.seeds[0], base).validate()
        except ConfigError as exc:
            raise StudyConfigError(str(exc)) from None
        env = make_env(self.env_id)
        try:
            for name in self.space:
                for value in self._values(name):
                    params = {**base, name: value}
                    try:
                        self.run_config(self.seeds[0], params).validate()
                        make_agent(self.agent, env.observation_space, env.action_space, seed=0,
                                   **{**self.overrides, **params})
                    except (ValueError, TypeError) as exc:
                        raise StudyConfigError(f"search_space.{name}={value!r}: {exc}") from None
        finally:
            env.close()

    def _values(self, name: str) -> list[Any]:
        """The values a trial can take on ``name``: its grid points, choices, or both bounds."""
        dist = self.space[name]
        if isinstance(dist, CategoricalDistribution):
            return list(dist.choices)
        if self.sampler == "grid" and self.grid_values[name]:
            return self.grid_values[name]
        if not isinstance(dist, (IntDistribution, FloatDistribution)):
            raise TypeError(f"search_space.{name}: unexpected distribution {dist!r}")
        return [dist.low, dist.high]

    def fingerprint(self) -> dict[str, Any]:
        """What makes two processes' trials comparable; a study refuses a different one.

        Stored in the study: the same file must give the same dict, key for key and value for value,
        as earlier versions (tests/test_study_file.py pins it), or its storage would refuse to resume.
        """
        # A run setting other than max_episode_steps is recorded only away from its default, so the
        # studies stored before it was a key resume.
        settings = {k: v for k, v in self.settings.items() if k != "max_episode_steps"
                    and v != RunSection.model_fields[k].get_default(call_default_factory=True)}
        return json.loads(json.dumps({
            "env": self.env_id, "agent": self.agent, "budget_steps": self.budget_steps,
            "max_episode_steps": self.max_episode_steps, "seeds": list(self.seeds),
            "overrides": dict(self.overrides), "sampler": self.sampler,
            "teacher": _teacher_fingerprint(self.teacher) if self.teacher else None,
            "space": [{"name": name, **self.dimensions[name].model_dump()} for name in self.space],
            **settings,
        }, default=str))


#: TeacherConfig fields added after studies were first stored: in the fingerprint only away from their value
#: before they existed (their ``implicit``, or None: left to the default), so that the studies stored before
#: them resume.
LATER_TEACHER_FIELDS = ("policy", "expert")


def _teacher_fingerprint(teacher: TeacherConfig) -> dict[str, Any]:
    implicit = implicit_values(TeacherConfig)
    return {k: v for k, v in dataclasses.asdict(teacher).items()
            if k not in LATER_TEACHER_FIELDS or v not in (None, implicit[k])}


#: ``ppmp study`` options and the file keys they set.
CLI_KEYS = {"study_name": "study.name", "sampler": "study.sampler", "trials": "study.trials",
            "seeds": "study.seeds", "budget_steps": "run.budget_steps"}


def load_config(path: Path | str | None = None, sets: Sequence[str] = (), **cli: Any) -> StudyConfig:
    """Read a study file, apply ``--set KEY.PATH=VALUE`` items, then the CLI options (None = keep, see
    CLI_KEYS), and validate; any problem is one line: ``FILE: key.path: what, expected``."""
    path = Path(path or DEFAULT_CONFIG)
    unknown = sorted(set(cli) - set(CLI_KEYS))
    if unknown:
        raise TypeError(f"load_config() got unknown option(s) {', '.join(unknown)}")
    options = [Assignment(f"{CLI_KEYS[k]}={v}", CLI_KEYS[k], v) for k, v in cli.items() if v]
    spec = load_file(path, StudyFile, [*sets, *options], what="study file", error=StudyConfigError).spec
    try:
        config = _resolve(spec)
        config.validate()
    except StudyConfigError as exc:
        raise StudyConfigError(f"{path}: {exc}") from None
    return config


def _resolve(spec: StudyFile) -> StudyConfig:
    """The StudyConfig of a validated file: names, fields and the search space checked against the agent."""
    run, study = spec.run, spec.study
    try:
        get_entry(run.agent)
    except ValueError as exc:
        raise StudyConfigError(f"run.agent: {exc}") from None
    try:
        check_env_id(run.env)
    except ValueError as exc:
        raise StudyConfigError(f"run.env: {exc}") from None
    settings = settings_of(run)
    bad = settings_problem(settings, [run.env])
    if bad is not None:
        raise StudyConfigError(f"run.{bad[0]}: {bad[1]}")
    for name, value in run.overrides.items():
        try:
            coerce_field(run.agent, name, value)  # checked; kept as written (the fingerprint records it)
        except ValueError as exc:
            raise StudyConfigError(f"run.overrides.{name}: {exc}") from None
    teacher = None if run.teacher is None else run.teacher.to_config()
    if teacher is not None:
        try:
            teacher.validate(run.env)
        except ModelError as exc:
            raise StudyConfigError(f"run.{exc.path}: {exc.message}") from None
        except ValueError as exc:
            raise StudyConfigError(f"run.teacher: {exc}") from None
    built = {name: search_dimension(run.agent, name, dim) for name, dim in spec.search_space.items()}
    return StudyConfig(
        space={name: dist for name, (dist, _) in built.items()},
        dimensions={name: dim for name, (_, dim) in built.items()},
        name=study.name, sampler=study.sampler, trials=study.trials, seeds=study.seeds,
        pruner=study.pruner, pruner_startup_trials=study.pruner_startup_trials, sampler_seed=study.sampler_seed,
        env_id=run.env, agent=run.agent, budget_steps=run.budget_steps, overrides=dict(run.overrides),
        teacher=teacher, settings=settings,
    )


# -- the objective ------------------------------------------------------------------------------


class EpisodeLike(Protocol):
    """What the objective reads of a training episode (an EpisodeRecord, or one replayed from a worker's events)."""

    @property
    def train_return(self) -> float: ...
    @property
    def steps(self) -> int:
        """Steps of the episode."""
        ...
    @property
    def env_steps(self) -> int:
        """Training env steps of the run at the episode's end."""
        ...


def budget_return(records: Sequence[EpisodeLike], budget_steps: int) -> float:
    """Mean training return of the episodes that start within the first ``budget_steps`` env steps."""
    inside = [r.train_return for r in records if r.env_steps - r.steps < budget_steps]
    if not inside:
        raise ValueError("no episode started within the budget")
    return float(np.mean(inside))
