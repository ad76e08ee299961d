"""Run configuration: what one training run is, resolved to concrete values and hashed."""

from __future__ import annotations

import copy
import dataclasses
import hashlib
import json
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from harness.fields import Range, out_of_range
from harness.presets import Preset, get_preset
from harness.teachers.config import ResolvedTeacher, TeacherConfig
from harness.teachers.kinds import HUMAN_KIND, default_kind

if TYPE_CHECKING:
    from agents.base import Agent
    from agents.compute import Compute

# The agents, their registry (torch) and the envs (gymnasium) are imported where a run is resolved, not here:
# ``ppmp run --help`` builds its flags from RunConfig and starts in under 0.3 s only without them (1.5-2 s
# with; tests/test_first_hour.py).


class ConfigError(ValueError):
    """A run or grid configuration that cannot run; the message names what and what was expected.

    ``path`` names the setting at fault (``episodes``, ``teacher.error_rate``) where one is, so a
    command can say which of its flags or keys to fix.
    """

    def __init__(self, message: str, path: str | None = None) -> None:
        super().__init__(message)
        self.path = path


@dataclass(frozen=True)
class RunConfig:
    """One run: env x agent x teacher x seed x budget.

    Each field is a setting once: ``ppmp run`` and ``ppmp teach`` make their flags from these fields
    and docstrings (ppmp/cli/flags.py; ``metadata["flag"]`` only renames or reads one as YAML), and
    grid and study files their keys (``file_settings``; harness/schema.py). ``metadata["range"]`` bounds
    a number for all of them and for ``resolve``. ``metadata["file"] = False``: not a file key, because
    a file names it its own way (env, agent, seed, episodes, teacher and agent fields are a grid's axes
    and overrides) or the machine chooses it (``--device``/``--precision`` of ``ppmp grid``).
    Every field is part of the resolved settings (params) and of ``cell_key``, except where
    ``metadata["cell_key"] = False`` (it does not change what a run learns) or it is at its
    ``metadata["implicit"]`` value (how runs behaved before the field existed).
    """

    env_id: str = field(metadata={"file": False, "flag": {"option": "--env", "required": True, "metavar": "ID"}})
    """A gymnasium id with a continuous Box action space, e.g. Pendulum-v1, or module:id to import the module
    that registers it (my_package.envs:MyEnv-v0)."""
    agent: str = field(metadata={"file": False, "flag": {"option": "--agent", "required": True, "metavar": "NAME"}})
    """A registered agent name (``ppmp agents`` lists them)."""
    seed: int = field(default=0, metadata={"file": False, "range": Range(0, integer=True)})
    """Master seed; env, agent, teacher and evaluation streams are spawned from it."""
    episodes: int = field(default=100, metadata={"file": False, "range": Range(1, integer=True)})
    """Number of training episodes."""
    teacher: TeacherConfig | None = field(default=None, metadata={"file": False, "flag": {"skip": True}})
    """The teacher; None = the env's oracle for agents that take feedback, else none."""
    agent_overrides: dict[str, Any] = field(default_factory=dict, metadata={
        "file": False, "flag": {"option": "--set", "kind": "pairs", "metavar": "KEY=VALUE"}})
    """Agent config fields that differ from the paper's defaults (YAML values), e.g. --set lr_actor=1e-4;
    repeatable."""
    eval_every: int = field(default=5, metadata={"range": Range(0, integer=True)})
    """Greedy evaluation after every this many training episodes (0: never)."""
    eval_episodes: int = field(default=3, metadata={"range": Range(0, integer=True)})
    """Episodes per greedy evaluation (fixed start states, shared by all agents)."""
    max_episode_steps: int | None = field(default=None, metadata={"range": Range(1, integer=True)})
    """The episodes' time limit, in place of the env's registered one (shorter or longer; gymnasium's
    ``max_episode_steps``); None: the env's own."""
    checkpoint: bool = field(default=True, metadata={"cell_key": False})
    """Save the final networks as an artifact."""
    preset: str | None = field(default=None, metadata={"cell_key": False, "flag": {"metavar": "NAME"}})
    """A named set of switches (authors: as the authors' code did; human-like: a teacher fitted to the authors'
    participants) under ``agent_overrides`` and the teacher's set fields, which win; ``ppmp agents`` lists them."""
    env_kwargs: dict[str, Any] = field(default_factory=dict, metadata={"implicit": {}, "flag": {"metavar": "YAML"}})
    """Keyword arguments of ``gymnasium.make`` for the env's constructor, as a YAML mapping (e.g. '{g: 9.81}')."""
    precision: str = field(default="fp32", metadata={"implicit": "fp32", "file": False})
    """Matrix products of the learning step in fp32, or bf16 (fp32 master weights and Adam state;
    AMX CPUs or GPUs). Part of ``cell_key`` when not fp32: bf16 rounds differently."""
    device: str = field(default="cpu", metadata={"implicit": "cpu", "cell_key": False, "file": False})
    """The torch device the agent computes on (cpu, cuda, cuda:N). Never part of ``cell_key``: a cell's
    result is the same on every device up to float rounding."""

    def compute(self) -> Compute:
        from agents.compute import Compute  # startup time (above)

        return Compute(self.device, self.precision)

    @classmethod
    def from_resolved(cls, data: dict[str, Any]) -> RunConfig:
        """The run that ``resolve()`` turned into ``data`` (a run's config.yaml): every agent field given as
        it was resolved, so the run resolves to the same settings and ``cell_key`` (``ppmp record verify``)."""
        d = copy.deepcopy(data)
        agent = d.pop("agent")
        name = agent.pop("name")
        ev = d.pop("eval")
        known = {f.name for f in dataclasses.fields(cls)} - _RESHAPED_FIELDS
        return cls(env_id=d.pop("env"), agent=name, seed=d.pop("seed"), episodes=d.pop("episodes"),
                   teacher=TeacherConfig(**d.pop("teacher")), agent_overrides=agent,
                   eval_every=ev["every"], eval_episodes=ev["episodes"],
                   **{k: v for k, v in d.items() if k in known})

    def resolve(self, check_machine: bool = True) -> ResolvedRun:
        """Check every value and fill in every default, once: what the loop, tracker and grid read.

        Raises ConfigError with a one-line reason (and the setting's ``path``) for any bad value.
        ``check_machine``: also check that this machine computes on ``device`` in ``precision`` (False: a
        cell key or the resolved settings of a cuda cell can be had on a CPU machine).
        """
        from agents.compute import check  # startup time (above)
        from agents.registry import BUILT_IN, get_entry, resolve_config
        from harness.envs import check_env_id
        from harness.teachers.policy import checkpoint_sha256
        from harness.teachers.registry import teacher_source

        _check_ranges(self)
        try:
            if not isinstance(self.env_kwargs, dict) or not all(isinstance(k, str) for k in self.env_kwargs):
                raise ConfigError(f"env_kwargs: expected a mapping of keyword names to values, got "
                                  f"{self.env_kwargs!r}", "env_kwargs")
            check_env_id(self.env_id, self.env_kwargs)
            entry = get_entry(self.agent)
            cls = entry.cls
            try:
                preset = get_preset(self.preset) if self.preset is not None else None
            except ValueError as exc:
                raise ConfigError(str(exc), "preset") from None
            if preset is not None and preset.envs and self.env_id not in preset.envs:
                raise ConfigError(f"preset {self.preset} is defined for {', '.join(preset.envs)} only, "
                                  f"got {self.env_id}", "preset")
            overrides = dict(self.agent_overrides) if preset is None else \
                {**preset.agent_fields(cls.config_cls), **self.agent_overrides}
            agent_config = resolve_config(self.agent, overrides)
            if self.teacher is not None:  # as given: resolving a kind-none teacher zeroes its error rate
                self.teacher.validate(self.env_id)
            teacher = self._teacher(cls, preset).resolve(self.env_id, cls.assumes_resolution)
            teacher_from = teacher_source(teacher.kind)
            if check_machine:
                check(self.compute(), self.agent, cls.devices, cls.precisions)
        except ConfigError:
            raise
        except (ValueError, TypeError) as exc:
            raise ConfigError(str(exc), getattr(exc, "path", None)) from None
        data = {
            "env": self.env_id,
            "agent": {"name": self.agent, **dataclasses.asdict(agent_config)},
            "teacher": teacher.settings(),
            "seed": self.seed,
            "episodes": self.episodes,
            "eval": {"every": self.eval_every, "episodes": self.eval_episodes},
        }
        # Every other field as it is, so a new one reaches the params and (unless metadata says not) cell_key.
        data.update({f.name: copy.deepcopy(getattr(self, f.name)) for f in dataclasses.fields(RunConfig)
                     if f.name not in _RESHAPED_FIELDS})
        if entry.source != BUILT_IN:  # a plugin's version (or module) is part of what the cell is
            data["agent_source"] = entry.source
        if teacher_from is not None:  # likewise for a plugin teacher
            data["teacher_source"] = teacher_from
        if teacher.policy is not None:  # a policy teacher's cells are its checkpoint's, whatever its path
            data["teacher_policy_sha256"] = checkpoint_sha256(teacher.policy)
        return ResolvedRun(self, agent_config, teacher, _hashed_key(data, cls.config_cls), data)

    def validate(self) -> None:
        """Raise ConfigError with a one-line reason for any bad value (``resolve`` without its result)."""
        self.resolve()

    def filled_teacher(self) -> TeacherConfig:
        """The teacher with every default filled in (unchecked: ``resolve`` checks it)."""
        from agents.registry import get_entry  # startup time (above)

        cls = get_entry(self.agent).cls
        teacher = self._teacher(cls, get_preset(self.preset) if self.preset is not None else None)
        return teacher.filled(self.env_id, cls.assumes_resolution)

    def _teacher(self, cls: type[Agent], preset: Preset | None) -> TeacherConfig:
        """The teacher as given (or the default rule's), with the preset's fields where it leaves them None."""
        teacher = self.teacher or TeacherConfig(kind=default_kind(cls.takes_feedback))
        if preset is not None and teacher.kind not in ("none", HUMAN_KIND):
            fields = preset.teacher_fields(self.env_id, cls.config_cls)
            unset = {k: v for k, v in fields.items() if getattr(teacher, k) is None}
            teacher = dataclasses.replace(teacher, **unset)
        return teacher

    def resolved_settings(self) -> dict[str, Any]:
        """The fully resolved configuration (every default filled in) as plain data."""
        return self.resolve(check_machine=False).as_dict()

    def cell_key(self) -> str:
        """The hash of the resolved config, without fields at their ``implicit`` value (see below)."""
        return self.resolve(check_machine=False).key


@dataclass(frozen=True)
class ResolvedRun:
    """A RunConfig checked and resolved once (``RunConfig.resolve``); the loop, tracker and grid only read it."""

    config: RunConfig
    """The settings as given."""
    agent_config: Any
    """The agent's config dataclass: the paper's defaults, the registered agent's (AgentEntry.defaults), the
    preset's, then ``agent_overrides``."""
    teacher: ResolvedTeacher
    """The teacher with every None filled in for the env and agent, checked (``TeacherConfig.resolve``)."""
    key: str
    """``cell_key``: the stable hash of the resolved settings that makes a grid resumable."""
    data: dict[str, Any] = field(repr=False)
    """The resolved settings as plain data; read them through ``as_dict``, which copies."""

    def as_dict(self) -> dict[str, Any]:
        """The resolved settings as plain data (a fresh copy): env, agent fields, teacher, budget, compute."""
        return copy.deepcopy(self.data)


#: The RunConfig fields that ``resolve`` writes into the resolved settings in a shape of their own (``env``,
#: ``agent.name``, ``eval.every``, ...); every other field goes in as it is.
_RESHAPED_FIELDS = frozenset({"env_id", "agent", "teacher", "agent_overrides", "seed", "episodes", "eval_every",
                              "eval_episodes"})


def _check_ranges(config: RunConfig) -> None:
    bad = out_of_range(config)
    if bad is not None:
        raise ConfigError(f"{bad[0]}: {bad[1]}", bad[0])


def file_settings() -> tuple[dataclasses.Field, ...]:
    """The RunConfig fields that grid and study files set by name (all but ``metadata["file"] = False``)."""
    return tuple(f for f in dataclasses.fields(RunConfig) if f.metadata.get("file", True))


def _hashed_key(resolved: dict[str, Any], agent_config_cls: type) -> str:
    """``cell_key`` of resolved settings, without fields at their ``implicit`` value (see below)."""
    resolved = copy.deepcopy(resolved)
    for section, cls in (("agent", agent_config_cls), ("teacher", TeacherConfig)):
        for name, value in implicit_values(cls).items():
            if resolved[section].get(name, value) == value:
                resolved[section].pop(name, None)
    for f in dataclasses.fields(RunConfig):
        if not f.metadata.get("cell_key", True) or \
                ("implicit" in f.metadata and resolved.get(f.name) == f.metadata["implicit"]):
            resolved.pop(f.name, None)
    return cell_key(resolved)


def implicit_values(config_cls: type) -> dict[str, Any]:
    """Fields declared with ``metadata={"implicit": v}``: how the code behaved before the field existed.

    A resolved config at that value hashes as it did before, so adding a field
    does not rerun the cells of grids already stored.
    """
    return {f.name: f.metadata["implicit"] for f in dataclasses.fields(config_cls) if "implicit" in f.metadata}


def cell_key(resolved: dict[str, Any]) -> str:
    """Stable 16-hex-digit hash of a resolved config (key order and tuple/list do not matter)."""
    blob = json.dumps(resolved, sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


def flatten(d: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    """{'a': {'b': 1}} -> {'a.b': 1}."""
    out: dict[str, Any] = {}
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict):
            out.update(flatten(v, key + "."))
        else:
            out[key] = v
    return out
