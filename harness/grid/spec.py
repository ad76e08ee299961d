"""Grid files: YAML -> a validated GridSpec -> cells, each one RunConfig.

A grid names agents, envs, error rates and seeds; it expands to the cross
product, except that an agent that takes no feedback (DDPG) runs once per env
and seed with no teacher. ``partial`` adds cells with the partial oracle
(LunarLander: can fly, cannot land). ``overrides`` change agent config
fields per agent (and per agent and env, rl-zoo style) and run settings per
env. ``--set key.path=value`` on the command line edits the loaded file
before validation (``apply_sets``). Everything is checked before
anything runs; a problem is one line naming the file, the key path and what
was expected (``GridError``).
"""

from __future__ import annotations

import dataclasses
import importlib
import re
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

from pydantic import Field, ValidationError

from harness.config import ConfigError, ResolvedRun, RunConfig
from harness.names import VARIANT
from harness.presets import get_preset
from harness.schema import (
    TEACHER_KEYS,
    Probability,
    Seed,
    Strict,
    describe,
    model_of,
    parse_file,
    read_text,
    settings_model,
    settings_of,
    settings_problem,
)
from harness.teachers.config import TeacherConfig
from harness.teachers.kinds import default_kind
from harness.teachers.models import ModelError, parse_models

# The agents' registry (torch), the envs (gymnasium) and the loop (both) are imported in the functions that use
# them, not here: a local grid worker imports this module (Cell, via harness/grid/executors.py) before
# one_torch_thread() has set OMP_NUM_THREADS, and a grid file's schema errors are reported before they load.

# -- schema ----------------------------------------------------------------------------------------


class _EnvKeys(Strict):
    """Run settings for every cell of one env: any of the grid's top-level run settings, which they
    replace for that env's cells (keys a block leaves out keep the top-level value)."""


# The run settings are RunConfig's fields (harness/config.py ``file_settings``), made into keys at import
# time; code reads them generically (``settings_of``), so mypy sees only the hand-written keys.
if TYPE_CHECKING:
    EnvOverrides = _EnvKeys
else:
    EnvOverrides = settings_model("EnvOverrides", _EnvKeys.__doc__, base=_EnvKeys, optional=True)


class PartialSpec(Strict):
    """Extra cells taught by the partial oracle (``TeacherConfig(kind="partial")``)."""

    envs: list[str] = Field(min_length=1)
    """Envs with a partial oracle (LunarLanderContinuous-v3); each must be one of the grid's envs."""
    agents: list[str] = Field(min_length=1)
    """Agents that take feedback."""
    error_rates: list[Probability] = Field(default=[0.0], min_length=1)
    """Error rates of the partial oracle (default: none, the study is about a limited teacher)."""
    seeds: list[Seed] | None = None
    """Seeds (default: the grid's seeds)."""


class _VariantTeacherKeys(Strict):
    """Teacher fields a variant sets: TeacherConfig's, less those the grid's axes give."""


if TYPE_CHECKING:
    VariantTeacher = _VariantTeacherKeys
else:
    VariantTeacher = model_of(TeacherConfig, "VariantTeacher", _VariantTeacherKeys.__doc__, base=_VariantTeacherKeys,
                              names=[f.name for f in dataclasses.fields(TeacherConfig)
                                     if f.name not in ("error_rate", "model")],
                              types=TEACHER_KEYS, optional=True, numbers_as_given=True)


class VariantSpec(Strict):
    """One named set of settings on the variant axis (an ablation: one switch at a time)."""

    preset: str | None = None
    """A preset for this variant's cells (replaces the grid's ``preset``)."""
    agent: dict[str, Any] = Field(default_factory=dict)
    """Agent config fields, applied over ``overrides`` to every agent of the variant whose config has them."""
    teacher: VariantTeacher = Field(default_factory=lambda: VariantTeacher())
    """Teacher fields for the cells with a synthetic teacher (``ppmp agents`` lists them; error_rate and model
    are the grid's axes). ``kind`` replaces the oracle of the oracle cells (the partial cells keep the partial
    oracle): ``{kind: policy, policy: PATH}`` teaches them with a trained policy."""
    agents: list[str] | None = None
    """Only these grid agents run this variant (default: all of them)."""
    seeds: list[Seed] | None = None
    """This variant's seeds (default: the grid's)."""


class _GridKeys(Strict):
    """A grid file, validated for structure and types (names are checked by ``load_grid``), with
    RunConfig's run settings (``eval_every``, ``max_episode_steps``, ``preset``, ...) as top-level keys."""

    missing_hint = {
        "agents": "a list of agent names", "envs": "a list of gymnasium env ids",
        "error_rates": "a list of error rates in [0, 1]", "seeds": "a list of integer seeds",
        "episodes": "a number of episodes, or a map from env id to a number",
    }

    agents: list[str] = Field(min_length=1)
    """Registered agent names."""
    envs: list[str] = Field(min_length=1)
    """Gymnasium ids with a continuous action space."""
    error_rates: list[Probability] = Field(min_length=1)
    """Erroneous-feedback rates of the oracle; agents without feedback ignore them."""
    seeds: list[Seed] = Field(min_length=1)
    """Master seeds, one cell each."""
    episodes: Any
    """Training episodes: one number, or a map with an entry for every env (checked by ``expand``)."""
    overrides: dict[str, dict[str, Any]] = Field(default_factory=dict)
    """Per agent name: agent config fields, and under an env id the fields for that env only
    ({ppmp: {n_q: 2000, MountainCarContinuous-v0: {n_p: 100}}}); per env id: run settings for that env
    (EnvOverrides)."""
    error_model: Literal["vector", "per_dim"] = "vector"
    """How an erroneous signal is made: negate the whole h (vector) or flip components (per_dim)."""
    expert: Literal["analytic", "authors"] | None = None
    """The expert of every oracle cell (TeacherConfig.expert): analytic (None means it) or authors, the authors'
    trained networks (harness/teachers/authors.py); a variant's teacher may set its own."""
    imports: list[str] = Field(default_factory=list)
    """Modules imported before validation and in every worker (register custom envs or agents)."""
    partial: PartialSpec | None = None
    """Extra partial-oracle cells."""
    variants: dict[str, VariantSpec] | None = None
    """Named variants: the grid runs once per variant, each cell tagged ``variant`` = its name."""
    teachers: list[str | dict[str, Any]] | None = None
    """Teacher axis for agents that take feedback: oracle, or a mapping of teacher models such as
    {delay: 8} (harness/teachers/models.py); crossed with the error rates. Default: [oracle]."""


if TYPE_CHECKING:
    GridSpec = _GridKeys
else:
    GridSpec = settings_model("GridSpec", _GridKeys.__doc__, base=_GridKeys)


class GridError(ConfigError):
    """A grid file that cannot run: ``FILE: key.path: what was wrong; what was expected``."""


# -- cells -----------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Cell:
    """One cell of a grid: a run, resolved once, and its identity."""

    run: ResolvedRun
    """The run's settings as given (``run.config``) and resolved; name, tags and key read it."""
    budget_steps: int
    """Upper bound on its training env steps (episodes x step limit), for the ETA."""
    variant: str | None = None
    """The variant's name (grids with ``variants``), a tag that reports group by."""

    @property
    def config(self) -> RunConfig:
        """The run as given; a worker trains it (and resolves it on its own machine, device included)."""
        return self.run.config

    @property
    def key(self) -> str:
        """``cell_key``: the stable hash that makes a grid resumable."""
        return self.run.key

    @property
    def name(self) -> str:
        from harness.loop import run_name  # torch (above)

        name = run_name(self.run)
        return name if self.variant is None else f"{name} [{self.variant}]"

    def tags(self) -> dict[str, str]:
        from harness.loop import run_tags  # torch (above)

        tags = run_tags(self.run)
        if self.variant is not None:
            tags[VARIANT] = self.variant
        return tags


@dataclass(frozen=True)
class Grid:
    """A loaded grid file."""

    path: Path
    text: str
    spec: GridSpec
    cells: tuple[Cell, ...]

    @property
    def imports(self) -> tuple[str, ...]:
        return tuple(self.spec.imports)


# -- loading ---------------------------------------------------------------------------------------


def load_grid(path: str | Path, sets: Sequence[str] = ()) -> Grid:
    """Read, edit with ``--set`` items, validate and expand a grid file; any problem is a one-line GridError."""
    return parse_grid(read_text(path, "grid file", GridError), Path(path), sets)


#: ``episodes: 30`` is 30 for every env, so ``--set episodes.Pendulum-v1=50`` can go below it.
_PER_ENV = {"episodes": lambda n, d: {e: n for e in d.get("envs") or [] if isinstance(e, str)}}


def parse_grid(text: str, path: Path, sets: Sequence[str] = ()) -> Grid:
    loaded = parse_file(text, path, GridSpec, sets, error=GridError, as_mapping=_PER_ENV)
    try:
        cells = expand(loaded.spec)
    except _PathError as exc:
        raise GridError(f"{path}: {exc.path}: {exc.message}") from None
    return Grid(path, loaded.text, loaded.spec, tuple(cells))


class _PathError(Exception):
    def __init__(self, path: str, message: str) -> None:
        super().__init__(message)
        self.path, self.message = path, message


def expand(spec: GridSpec) -> list[Cell]:
    """Check names against the registries and expand the spec to its cells (in a fixed order)."""
    checked = _validate(spec)
    cells = _build_cells(spec, checked)
    keys: dict[str, Cell] = {}
    for c in cells:
        if c.key in keys:  # cannot happen with distinct names and values; guard the resume logic anyway
            raise _PathError("(cells)", f"two cells resolve to the same configuration: {c.name}")
        keys[c.key] = c
    return cells


# -- validation (before any cell is built; the first problem found is the error) -------------------


@dataclass(frozen=True)
class _Checked:
    """What validation makes of a spec's parts that cells are built from."""

    episodes: dict[str, int]
    """Training episodes per env."""
    agent_overrides: dict[str, dict[str, Any]]
    """Agent config fields per agent, typed as the config's defaults."""
    agent_env_overrides: dict[tuple[str, str], dict[str, Any]]
    """Agent config fields per (agent, env), over the agent's own."""
    env_overrides: dict[str, EnvOverrides]
    """Run settings per env."""
    variants: list[tuple[str, VariantSpec] | None]
    """The variant axis ([None] without variants)."""
    teacher_models: list[dict[str, Any] | None]
    """The teachers axis (None: the plain oracle)."""


def _validate(spec: GridSpec) -> _Checked:
    """Check the spec against the registries, in the order its problems are reported."""
    from agents.registry import get_entry  # torch and gymnasium (above)
    from harness.envs import check_env_id

    _import_modules(spec)
    _check_registered(spec.agents, "agents", get_entry)
    _check_registered(spec.envs, "envs", check_env_id)
    _no_duplicates(spec.error_rates, "error_rates")
    _no_duplicates(spec.seeds, "seeds")
    episodes = _episodes(spec)
    _check_partial(spec)
    agent_overrides, agent_env_overrides, env_overrides = _overrides(spec)
    _check_settings(settings_of(spec), "", spec.envs)
    variants = _variants(spec)
    teacher_models = _teacher_models(spec)
    return _Checked(episodes, agent_overrides, agent_env_overrides, env_overrides, variants, teacher_models)


def _import_modules(spec: GridSpec) -> None:
    """Import the grid's ``imports`` (they register custom envs and agents the names may refer to)."""
    for i, module in enumerate(spec.imports):
        try:
            importlib.import_module(module)
        except Exception as exc:  # ImportError or anything the module raises on import
            raise _PathError(f"imports[{i}]", f"cannot import {module!r} ({type(exc).__name__}: "
                             f"{str(exc).splitlines()[0] if str(exc) else ''})") from None


def _check_registered(values: list[str], where: str, check: Callable[[str], Any]) -> None:
    """Each name once, and known to ``check`` (which raises ValueError with the reason)."""
    seen = set()
    for i, name in enumerate(values):
        if name in seen:
            raise _PathError(where, f"{name!r} is listed twice")
        seen.add(name)
        try:
            check(name)
        except ValueError as exc:
            raise _PathError(f"{where}[{i}]", str(exc)) from None


def _check_partial(spec: GridSpec) -> None:
    """``partial``: agents that take feedback, envs of the grid that have a partial oracle, no repeats."""
    from agents.registry import get_entry  # torch (above)
    from harness.teachers.experts import PARTIAL_EXPERTS

    partial = spec.partial
    if partial is None:
        return
    _check_registered(partial.agents, "partial.agents", get_entry)
    for i, agent in enumerate(partial.agents):
        if not get_entry(agent).cls.takes_feedback:
            raise _PathError(f"partial.agents[{i}]", f"{agent} takes no feedback; expected an agent "
                             "that learns from a teacher")
    for i, env_id in enumerate(partial.envs):
        if env_id not in PARTIAL_EXPERTS:
            raise _PathError(f"partial.envs[{i}]", f"no partial oracle for {env_id!r}; it exists for: "
                             f"{', '.join(PARTIAL_EXPERTS)}")
        if env_id not in spec.envs:
            raise _PathError(f"partial.envs[{i}]", f"{env_id!r} is not one of the grid's envs "
                             f"({', '.join(spec.envs)})")
    _no_duplicates(partial.envs, "partial.envs")
    _no_duplicates(partial.error_rates, "partial.error_rates")
    _no_duplicates(partial.seeds or [], "partial.seeds")


# -- building cells --------------------------------------------------------------------------------


def _build_cells(spec: GridSpec, checked: _Checked) -> list[Cell]:
    """The cross product, in a fixed order: per variant, env, agent, teacher model, error rate, seed;
    then the variant's partial-oracle cells. Agents without feedback run once, with no teacher."""
    cells: list[Cell] = []
    for variant in checked.variants:
        seeds = spec.seeds if variant is None or variant[1].seeds is None else variant[1].seeds
        cells += _oracle_cells(spec, checked, variant, seeds)
        if spec.partial is not None:
            cells += _partial_cells(spec, spec.partial, checked, variant, seeds)
    return cells


def _oracle_cells(spec: GridSpec, checked: _Checked, variant: tuple[str, VariantSpec] | None,
                  seeds: list[int]) -> list[Cell]:
    from agents.registry import get_entry  # torch (above)

    agents = spec.agents if variant is None or variant[1].agents is None else variant[1].agents
    cells = []
    for env_id in spec.envs:
        for agent in agents:
            feedback = get_entry(agent).cls.takes_feedback
            rates: list[float] = spec.error_rates if feedback else [0.0]
            for model in checked.teacher_models if feedback else [None]:
                for rate in rates:
                    for seed in seeds:
                        teacher = _teacher_for(spec, default_kind(feedback), rate, variant) if feedback \
                            else TeacherConfig(kind=default_kind(feedback))
                        if model is not None:
                            teacher = dataclasses.replace(teacher, model=model)
                        cells.append(_cell(spec, checked, env_id, agent, seed, teacher, variant))
    return cells


def _partial_cells(spec: GridSpec, partial: PartialSpec, checked: _Checked,
                   variant: tuple[str, VariantSpec] | None, seeds: list[int]) -> list[Cell]:
    cells = []
    for env_id in partial.envs:
        for agent in partial.agents:
            if variant is not None and variant[1].agents is not None and agent not in variant[1].agents:
                continue
            for rate in partial.error_rates:
                for seed in partial.seeds or seeds:
                    cells.append(_cell(spec, checked, env_id, agent, seed,
                                       _teacher_for(spec, "partial", rate, variant), variant))
    return cells


def _teacher_for(spec: GridSpec, kind: str, rate: float, variant: tuple[str, VariantSpec] | None):
    """A synthetic teacher of the grid's error model, with the variant's teacher fields (its kind, if it
    names one, in place of the oracle; never in place of the partial oracle)."""
    fields: dict[str, Any] = {"error_model": spec.error_model}
    if spec.expert is not None:
        fields["expert"] = spec.expert
    if variant is not None:
        fields.update(variant[1].teacher.model_dump(exclude_unset=True))
    given = fields.pop("kind", None)
    if given is not None and kind == "oracle":
        kind = given
    elif given is not None:
        fields.pop("policy", None)  # the variant's expert is for its oracle cells
    return TeacherConfig(kind=kind, error_rate=rate, **fields)


def _cell(spec: GridSpec, checked: _Checked, env_id: str, agent: str, seed: int, teacher,
          variant: tuple[str, VariantSpec] | None) -> Cell:
    """One cell: the grid's run settings, the env's over them; the agent's overrides and the variant's over those."""
    settings = settings_of(spec)
    if env_id in checked.env_overrides:
        settings.update(settings_of(checked.env_overrides[env_id], only_set=True))
    overrides = {**checked.agent_overrides.get(agent, {}), **checked.agent_env_overrides.get((agent, env_id), {})}
    if variant is not None:
        overrides.update(_variant_fields(variant[1], agent))
        settings["preset"] = variant[1].preset or settings["preset"]
    episodes = checked.episodes[env_id]
    config = RunConfig(env_id=env_id, agent=agent, seed=seed, episodes=episodes, teacher=teacher,
                       agent_overrides=overrides, **settings)
    where = f"cell {agent} x {env_id} x seed {seed}" + (f" [{variant[0]}]" if variant else "")
    try:
        run = config.resolve()
    except ConfigError as exc:
        raise _PathError(where, str(exc)) from None
    return Cell(run, episodes * _step_limit(env_id, config.max_episode_steps), variant[0] if variant else None)


def _check_settings(settings: dict[str, Any], where: str, envs: list[str]) -> None:
    """The run settings that name something (``preset``, ``env_kwargs``), at their key path below ``where``."""
    bad = settings_problem(settings, envs)
    if bad is not None:
        raise _PathError(f"{where}{bad[0]}", bad[1])


def _check_preset(name: str | None, where: str) -> None:
    if name is not None:
        try:
            get_preset(name)
        except ValueError as exc:
            raise _PathError(where, str(exc)) from None


def _variants(spec: GridSpec) -> list[tuple[str, VariantSpec] | None]:
    """The variant axis, each variant checked: [None] for a grid without ``variants``."""

    if spec.variants is None:
        return [None]
    if not spec.variants:
        raise _PathError("variants", "expected at least one named variant")
    out: list[tuple[str, VariantSpec] | None] = []
    for name, v in spec.variants.items():
        _check_variant(spec, name, v)
        out.append((name, v))
    return out


def _check_variant(spec: GridSpec, name: str, v: VariantSpec) -> None:
    from agents.registry import get_entry  # torch (above)

    where = f"variants.{name}"
    if not re.fullmatch(r"[A-Za-z0-9_.=+-]{1,64}", name):
        raise _PathError(where, "a variant name is 1-64 letters, digits or _ . = + -")
    _check_preset(v.preset, f"{where}.preset")
    for i, agent in enumerate(v.agents or []):
        if agent not in spec.agents:
            raise _PathError(f"{where}.agents[{i}]", f"{agent!r} is not one of the grid's agents "
                             f"({', '.join(spec.agents)})")
    _no_duplicates(v.seeds or [], f"{where}.seeds")
    agents = v.agents or spec.agents
    for field_name, value in v.agent.items():
        having = [a for a in agents if field_name in _config_fields(a)]
        if not having:
            known = sorted({f for a in agents for f in _config_fields(a)})
            raise _PathError(f"{where}.agent.{field_name}", f"no agent of this variant has that field; "
                             f"expected one of: {', '.join(known)}")
        for agent in having:
            _field_value(agent, field_name, value, f"{where}.agent.{field_name}")
    if not any(get_entry(a).cls.takes_feedback for a in agents) and v.teacher.model_fields_set:
        raise _PathError(f"{where}.teacher", "no agent of this variant takes feedback")


def _config_fields(agent: str) -> set[str]:
    from agents.registry import config_fields  # torch (above)

    return set(config_fields(agent))


def _variant_fields(variant: VariantSpec, agent: str) -> dict[str, Any]:
    """The variant's agent fields that ``agent``'s config has, typed as its defaults."""
    names = _config_fields(agent)
    return {k: _field_value(agent, k, v, k) for k, v in variant.agent.items() if k in names}


def _no_duplicates(values: list[Any], where: str) -> None:
    seen = set()
    for v in values:
        if v in seen:
            raise _PathError(where, f"{v!r} is listed twice")
        seen.add(v)


def _teacher_models(spec: GridSpec) -> list[dict[str, Any] | None]:
    """The teachers axis as resolved model specs (None: the plain oracle), checked and without repeats."""
    out: list[dict[str, Any] | None] = []
    for i, entry in enumerate(spec.teachers or ["oracle"]):
        if isinstance(entry, str):
            if entry != "oracle":
                raise _PathError(f"teachers[{i}]", f"expected oracle or a mapping of teacher models "
                                 f"(e.g. {{delay: 8}}), got {entry!r}")
            model = None
        else:
            try:
                model = parse_models(entry)
            except ModelError as exc:
                raise _PathError(f"teachers[{i}].{exc.path}", exc.message) from None
        if model in out:
            raise _PathError(f"teachers[{i}]", f"{entry!r} is listed twice (the same teacher as an earlier entry)")
        out.append(model)
    return out


def _episodes(spec: GridSpec) -> dict[str, int]:
    def positive(value: Any, where: str) -> int:
        if isinstance(value, bool) or not isinstance(value, int) or value <= 0:
            raise _PathError(where, f"expected a positive integer, got {value!r}")
        return value

    if not isinstance(spec.episodes, dict):
        if not isinstance(spec.episodes, int) or isinstance(spec.episodes, bool):
            raise _PathError("episodes", f"expected a positive integer or a map from env id to one, "
                             f"got {spec.episodes!r}")
        return {e: positive(spec.episodes, "episodes") for e in spec.envs}
    for env_id, value in spec.episodes.items():
        positive(value, f"episodes.{env_id}")
    for env_id in spec.episodes:
        if env_id not in spec.envs:
            raise _PathError(f"episodes.{env_id}", f"not one of the grid's envs; expected keys: {', '.join(spec.envs)}")
    missing = [e for e in spec.envs if e not in spec.episodes]
    if missing:
        raise _PathError("episodes", f"no entry for {', '.join(missing)}; expected a number for every env")
    return dict(spec.episodes)


def _overrides(spec: GridSpec) -> tuple[dict[str, dict[str, Any]], dict[tuple[str, str], dict[str, Any]],
                                        dict[str, EnvOverrides]]:
    """Split ``overrides`` into agent fields, agent fields per (agent, env), and env settings, each checked.

    A key may name any registered agent or valid env id, in the grid or not (so a
    trimmed copy of a grid still loads); it is checked either way and applies where
    it matches a cell. Under an agent, a key that is not one of its config fields and
    holds a mapping is an env id: those fields apply to that env's cells only, over
    the agent's own.
    """
    from agents.registry import agent_names, resolve_config  # torch and gymnasium (above)
    from harness.envs import check_env_id

    agent_over: dict[str, dict[str, Any]] = {}
    agent_env_over: dict[tuple[str, str], dict[str, Any]] = {}
    env_over: dict[str, EnvOverrides] = {}
    for key, values in spec.overrides.items():
        where = f"overrides.{key}"
        if key in agent_names():
            fields = _config_fields(key)
            per_env = {k: v for k, v in values.items() if k not in fields and isinstance(v, dict)}
            normalised = {name: _field_value(key, name, value, f"{where}.{name}") for name, value in values.items()
                          if name not in per_env}
            try:
                resolve_config(key, normalised)
            except (ValueError, TypeError) as exc:
                raise _PathError(where, str(exc)) from None
            agent_over[key] = normalised
            for env_id, env_values in per_env.items():
                try:
                    check_env_id(env_id)
                except ValueError:
                    raise _PathError(f"{where}.{env_id}", f"not a field of {key}'s config or an env id; expected "
                                     f"a field, or an env id such as {', '.join(spec.envs)} holding fields "
                                     "for that env") from None
                specific = {name: _field_value(key, name, value, f"{where}.{env_id}.{name}")
                            for name, value in env_values.items()}
                try:
                    resolve_config(key, {**normalised, **specific})
                except (ValueError, TypeError) as exc:
                    raise _PathError(f"{where}.{env_id}", str(exc)) from None
                agent_env_over[(key, env_id)] = specific
            continue
        try:
            check_env_id(key)
        except ValueError:
            raise _PathError(where, f"not an agent or an env; expected an agent ({', '.join(agent_names())}) "
                             f"or an env id such as {', '.join(spec.envs)}") from None
        try:
            env_over[key] = EnvOverrides.model_validate(values)
        except ValidationError as exc:
            err = exc.errors()[0]
            sub = ".".join(str(p) for p in err["loc"])
            if err["type"] == "extra_forbidden":
                msg = f"unknown key; expected one of: {', '.join(EnvOverrides.model_fields)}"
            else:
                msg = describe(exc, EnvOverrides).split(": ", 1)[1]
            raise _PathError(f"{where}.{sub}", msg) from None
        _check_settings(settings_of(env_over[key], only_set=True), f"{where}.", [key])
    return agent_over, agent_env_over, env_over


def _field_value(agent: str, name: str, value: Any, where: str) -> Any:
    """An agent override in the form its config holds (registry.coerce_field: ints to floats, so cell keys
    are stable); an unknown field is left for resolve_config to name."""
    from agents.registry import coerce_field  # torch (above)

    if name not in _config_fields(agent):
        return value
    try:
        return coerce_field(agent, name, value)
    except ValueError as exc:
        raise _PathError(where, str(exc)) from None


def _step_limit(env_id: str, max_episode_steps: int | None) -> int:
    """Steps per episode at most: ``max_episode_steps`` replaces the env's time limit (gym.make)."""
    from harness.envs import env_spec  # gymnasium (above)

    return max_episode_steps or env_spec(env_id).max_episode_steps or 1000


def with_compute(grid: Grid, device: str = "cpu", precision: str = "fp32") -> Grid:
    """The grid with every cell on ``device`` in ``precision`` (``--device``/``--precision``).

    The device leaves each cell_key as it is; a precision other than fp32 gives new keys.
    """
    if (device, precision) == ("cpu", "fp32"):
        return grid
    cells = []
    for cell in grid.cells:
        config = dataclasses.replace(cell.config, device=device, precision=precision)
        try:
            run = config.resolve()
        except ConfigError as exc:
            raise GridError(f"{grid.path}: {cell.name}: {exc}") from None
        cells.append(dataclasses.replace(cell, run=run))
    return dataclasses.replace(grid, cells=tuple(cells))
