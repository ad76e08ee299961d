"""Run configuration: what one training run is, resolved to concrete values and hashed."""

from __future__ import annotations

import dataclasses
import hashlib
import json
from dataclasses import dataclass, field
from typing import Any

from agents.compute import DEVICES, PRECISIONS, Compute, check
from agents.registry import get_entry, resolve_config
from harness.envs import check_env_id
from harness.presets import get_preset
from harness.teachers.factory import HUMAN_KIND, TeacherConfig


class ConfigError(ValueError):
    """A run or grid configuration that cannot run; the message names what and what was expected."""


@dataclass(frozen=True)
class RunConfig:
    """One run: env x agent x teacher x seed x budget."""

    env_id: str
    """A gymnasium id with a continuous Box action space."""
    agent: str
    """A registered agent name (see ``ppmp agents``)."""
    seed: int = 0
    """Master seed; env, agent, teacher and evaluation streams are spawned from it."""
    episodes: int = 100
    """Number of training episodes."""
    teacher: TeacherConfig | None = None
    """The teacher; None = the env's oracle for agents that take feedback, else none."""
    agent_overrides: dict[str, Any] = field(default_factory=dict)
    """Agent config fields that differ from the paper's defaults."""
    eval_every: int = 5
    """Greedy evaluation after every this many training episodes (0: never)."""
    eval_episodes: int = 3
    """Episodes per greedy evaluation (fixed start states, shared by all agents)."""
    max_episode_steps: int | None = None
    """The episodes' time limit, in place of the env's registered one (shorter or longer; gymnasium's
    ``max_episode_steps``); None: the env's own."""
    checkpoint: bool = True
    """Save the final networks as an artifact."""
    preset: str | None = None
    """A named set of fidelity switches (``authors``) under ``agent_overrides`` and the teacher's set fields."""
    env_kwargs: dict[str, Any] = field(default_factory=dict, metadata={"implicit": {}})
    """Keyword arguments of ``gymnasium.make`` for the env's constructor (e.g. Pendulum's ``g``)."""
    precision: str = field(default="fp32", metadata={"implicit": "fp32"})
    """Matrix products of the learning step in fp32, or bf16 (fp32 master weights and Adam state;
    AMX CPUs or GPUs). Part of ``cell_key`` when not fp32: bf16 rounds differently."""
    device: str = field(default="cpu", metadata={"implicit": "cpu", "cell_key": False})
    """The torch device the agent computes on (cpu, cuda, cuda:N). Never part of ``cell_key``: a cell's
    result is the same on every device up to float rounding."""

    def compute(self) -> Compute:
        return Compute(self.device, self.precision)

    def validate(self) -> None:
        """Raise ConfigError with a one-line reason for any bad value."""
        try:
            if not isinstance(self.env_kwargs, dict) or not all(isinstance(k, str) for k in self.env_kwargs):
                raise ConfigError(f"env_kwargs must be a mapping of keyword names to values, got "
                                  f"{self.env_kwargs!r}")
            check_env_id(self.env_id, self.env_kwargs)
            entry = get_entry(self.agent)
            resolve_config(self.agent, self.effective_agent_overrides())
            self.resolved_teacher().validate(self.env_id)
            envs = get_preset(self.preset).envs if self.preset is not None else ()
            if envs and self.env_id not in envs:
                raise ValueError(f"preset {self.preset} is defined for {', '.join(envs)} only, got {self.env_id}")
            cls = entry.cls
            check(self.compute(), self.agent, getattr(cls, "devices", DEVICES), getattr(cls, "precisions", PRECISIONS))
        except (ValueError, TypeError) as exc:
            raise ConfigError(str(exc)) from None
        if not isinstance(self.episodes, int) or self.episodes <= 0:
            raise ConfigError(f"episodes must be a positive integer, got {self.episodes!r}")
        if self.eval_every < 0 or self.eval_episodes < 0:
            raise ConfigError("eval_every and eval_episodes must be >= 0")
        if self.max_episode_steps is not None and self.max_episode_steps <= 0:
            raise ConfigError(f"max_episode_steps must be positive, got {self.max_episode_steps}")
        del entry

    def effective_agent_overrides(self) -> dict[str, Any]:
        """The preset's agent fields, then ``agent_overrides`` over them (explicit settings win)."""
        if self.preset is None:
            return dict(self.agent_overrides)
        config_cls = get_entry(self.agent).cls.config_cls  # type: ignore[attr-defined]
        return {**get_preset(self.preset).agent_fields(config_cls), **self.agent_overrides}

    def resolved_teacher(self) -> TeacherConfig:
        cls = get_entry(self.agent).cls
        teacher = self.teacher or TeacherConfig(kind="oracle" if cls.takes_feedback else "none")
        if self.preset is not None and teacher.kind not in ("none", HUMAN_KIND):
            fields = get_preset(self.preset).teacher_fields(self.env_id, cls.config_cls)  # type: ignore[attr-defined]
            unset = {k: v for k, v in fields.items() if getattr(teacher, k) is None}
            teacher = dataclasses.replace(teacher, **unset)
        return teacher.resolved(self.env_id, cls.assumes_resolution)

    def resolved(self) -> dict[str, Any]:
        """The fully resolved configuration (every default filled in) as plain data."""
        agent_cfg = dataclasses.asdict(resolve_config(self.agent, self.effective_agent_overrides()))
        return {
            "env": self.env_id,
            "agent": {"name": self.agent, **agent_cfg},
            "teacher": dataclasses.asdict(self.resolved_teacher()),
            "seed": self.seed,
            "episodes": self.episodes,
            "eval": {"every": self.eval_every, "episodes": self.eval_episodes},
            "max_episode_steps": self.max_episode_steps,
            "env_kwargs": dict(self.env_kwargs),
            "precision": self.precision,
            "device": self.device,
        }

    def cell_key(self) -> str:
        """The hash of the resolved config, without fields at their ``implicit`` value (see below)."""
        resolved = self.resolved()
        agent_cls = get_entry(self.agent).cls.config_cls  # type: ignore[attr-defined]
        for section, cls in (("agent", agent_cls), ("teacher", TeacherConfig)):
            for name, value in implicit_values(cls).items():
                if resolved[section].get(name, value) == value:
                    resolved[section].pop(name, None)
        for f in dataclasses.fields(RunConfig):
            if "implicit" in f.metadata and (not f.metadata.get("cell_key", True)
                                             or resolved.get(f.name) == f.metadata["implicit"]):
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
