"""Name -> agent class (+ the config defaults that make it that agent): the built-in agents and everyone else's.

Three ways in, as gymnasium has for envs:

- ``register_agent(name, cls, defaults=..., summary=...)`` from your own code (a grid's ``imports:``
  module, say);
- an entry point in the group ``ppmp.agents`` of an installed distribution (``[project.entry-points."ppmp.agents"]
  my-agent = "my_pkg.agents:MyAgent"``, an Agent subclass or a function that registers), found the first time an
  unknown name is asked for or the agents are listed; a plugin that fails to load is one line naming its
  distribution, and every other agent keeps working;
- ``module:Class`` as the agent's name (``--agent my_pkg.agents:MyAgent``): the module is imported and the class
  registered under that name.
"""

from __future__ import annotations

import dataclasses
import logging
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym
import numpy as np

from agents.base import Agent
from agents.compute import Compute
from agents.dcoach import AUTHORS_DCOACH, DCOACH
from agents.ddpg import DDPG
from agents.plugins import EntryPoints, did_you_mean, import_named, lookup
from agents.ppmp import PPMP

log = logging.getLogger(__name__)

#: The entry-point group of plugin agents.
ENTRY_POINT_GROUP = "ppmp.agents"
BUILT_IN = "built-in"


@dataclass(frozen=True)
class AgentEntry:
    """A registered agent: its class and the config defaults that make it this agent (pmp: PPMP's class with
    ``use_predictor`` False)."""

    cls: type[Agent]
    defaults: dict[str, Any] = field(default_factory=dict)
    summary: str = ""
    source: str = BUILT_IN
    """Where it comes from: built-in, the distribution of its entry point (``name==version``), or the
    ``module:Class`` it was named by. Part of a run's resolved settings (and cell_key) when not built-in."""


REGISTRY: dict[str, AgentEntry] = {
    "ppmp": AgentEntry(PPMP, {}, "PPMP: multihead actor-critic, Selector, Predictor and Q-filter"),
    "pmp": AgentEntry(PPMP, {"use_predictor": False}, "PMP: PPMP without predictor and Q-filter"),
    # beyond the paper: studies/actor-bc.yaml's rule registered it (docs/guide/results.md, "PPMP's actor saturates")
    "ppmp-bc": AgentEntry(PPMP, {"actor_bc": 1.0},
                          "PPMP whose actor also regresses on B_c (actor_bc = 1): beyond the paper, docs/actor-bc/"),
    "ddpg": AgentEntry(DDPG, {}, "DDPG with PPMP's learning rates, tau and noise (fair baseline)"),
    "ddpg-authors": AgentEntry(DDPG, {"lr_critic": 1e-3, "tau": 1e-3},
                               "DDPG as in the authors' baseline: critic lr 0.001, tau 0.001"),
    "dcoach": AgentEntry(DCOACH, {}, "D-COACH: policy regressed on corrections only (teacher d = 0)"),
    "dcoach-authors": AgentEntry(DCOACH, AUTHORS_DCOACH,
                                 "D-COACH as its cited code: SGD, 64x64 layer-norm net, replay on each correction"),
}


class UnknownAgentError(ValueError):
    pass


def register_agent(name: str, cls: type[Agent], defaults: Mapping[str, Any] | None = None, summary: str = "",
                   source: str = "") -> AgentEntry:
    """Make ``cls`` (with its config's ``defaults`` changed, if given) an agent called ``name``.

    Registering the same class and defaults under a name again is a no-op (a module imported twice);
    another agent under a taken name is a ValueError, as are a class that is no Agent, one without a
    config dataclass, and defaults that are not its config's fields (each one line).
    """
    if not isinstance(name, str) or not name or any(c.isspace() for c in name):
        raise ValueError(f"agent name must be a non-empty string without spaces, got {name!r}")
    if not (isinstance(cls, type) and issubclass(cls, Agent)):
        raise ValueError(f"agent {name!r}: expected a subclass of agents.base.Agent, got {cls!r}")
    config_cls = getattr(cls, "config_cls", None)
    if not (isinstance(config_cls, type) and dataclasses.is_dataclass(config_cls)):
        raise ValueError(f"agent {name!r}: {cls.__name__}.config_cls must be a dataclass of its settings, "
                         f"got {config_cls!r}")
    known = config_fields(config_cls)
    for key, value in (defaults or {}).items():
        try:
            coerce_field(config_cls, key, value)
        except ValueError as exc:
            raise ValueError(f"agent {name!r}: default {key}: {exc}") from None
    entry = AgentEntry(cls, {k: tuple(v) if isinstance(known[k].default, tuple) else v
                             for k, v in (defaults or {}).items()},
                       summary or _first_line(cls.__doc__), source or f"{cls.__module__}:{cls.__qualname__}")
    old = REGISTRY.get(name)
    if old is not None and (old.cls, old.defaults) != (entry.cls, entry.defaults):
        raise ValueError(f"agent {name!r} is already registered ({old.source}); choose another name")
    REGISTRY.setdefault(name, entry)
    return REGISTRY[name]


def _first_line(doc: str | None) -> str:
    return (doc or "").strip().splitlines()[0] if (doc or "").strip() else ""


def _register_plugin(name: str, target: Any, dist: str) -> None:
    if isinstance(target, type) and issubclass(target, Agent):
        register_agent(name, target, source=dist)
    elif callable(target):
        target()
    else:
        raise TypeError(f"{target!r} is neither an Agent subclass nor a function that registers agents")


#: The agents of every installed distribution's ``ppmp.agents`` entry points, registered on first need.
PLUGINS = EntryPoints(ENTRY_POINT_GROUP, "agent", _register_plugin)
load_plugins = PLUGINS.load


def _from_module(name: str) -> AgentEntry:
    """``module:Class``: the module imported, the class registered under that name."""
    module, attr = import_named(name, "agent", "module:Class", UnknownAgentError)
    if name in REGISTRY:  # the module registered it under this very name
        return REGISTRY[name]
    cls = getattr(module, attr, None)
    if not (isinstance(cls, type) and issubclass(cls, Agent)):
        raise UnknownAgentError(f"agent {name!r}: {module.__name__} has no Agent subclass {attr!r}")
    return register_agent(name, cls, source=name)


def agent_names() -> list[str]:
    load_plugins()
    return list(REGISTRY)


def get_entry(name: str) -> AgentEntry:
    """The registered (or plugin, or ``module:Class``) agent ``name``; UnknownAgentError (one line) if none."""
    return lookup(name, REGISTRY, _from_module, PLUGINS, lambda: (
        f"unknown agent {name!r}{did_you_mean(name, REGISTRY)}; expected one of: {', '.join(REGISTRY)} "
        "(or module:Class, or a plugin's entry point)"), UnknownAgentError)


def resolve_config(name: str, overrides: dict[str, Any] | None = None) -> Any:
    """The agent's config dataclass with the agent's defaults, then ``overrides``, applied."""
    entry = get_entry(name)
    config_cls = entry.cls.config_cls
    values = {**entry.defaults, **(overrides or {})}
    known = config_fields(config_cls)
    unknown = sorted(set(values) - set(known))
    if unknown:
        raise ValueError(f"unknown {name} config field(s) {', '.join(unknown)}{did_you_mean(unknown[0], known)}; "
                         f"expected some of: {', '.join(known)}")
    cleaned = {}
    for key, value in values.items():
        try:
            value = coerce_field(config_cls, key, value)
        except ValueError as exc:
            raise ValueError(f"{name} config field {key}: {exc}") from None
        # YAML/CLI give lists where the dataclass holds tuples.
        cleaned[key] = tuple(value) if isinstance(known[key].default, tuple) else value
    config = config_cls(**cleaned)
    hidden = getattr(config, "hidden", (1,))
    if not hidden or not all(isinstance(h, int) and h > 0 for h in hidden):
        raise ValueError(f"{name} config field hidden must be a non-empty list of positive layer sizes, got {hidden!r}")
    return config


def config_fields(agent_or_config: str | type) -> dict[str, dataclasses.Field]:
    """The fields of a registered agent's config dataclass (by agent name), or of a config dataclass."""
    if isinstance(agent_or_config, str):
        agent_or_config = get_entry(agent_or_config).cls.config_cls
    return {f.name: f for f in dataclasses.fields(agent_or_config)}


def coerce_field(agent_or_config: str | type, name: str, value: Any) -> Any:
    """``value`` checked against the default of the config field ``name``, in the form a config holds.

    The one check of a config value (grid overrides, a study's search space, resolve_config):
    an int is fine where the default is a float and becomes a float (so ``lr: 1`` and ``lr: 1.0``
    give one cell_key), a tuple field takes a list (returned as a list; a list of integers where
    the default holds integers). Raises ValueError "expected an integer / a number / true or false /
    a list / a list of integers / a string, got ...", or one naming the fields for an unknown ``name``.
    """
    fields = config_fields(agent_or_config)
    if name not in fields:
        label = agent_or_config if isinstance(agent_or_config, str) else agent_or_config.__name__
        raise ValueError(f"not a field of the {label} config; expected one of: {', '.join(fields)}")
    default = fields[name].default
    if isinstance(default, tuple):
        return _as_list(default, value)
    expected = _expectation(default)
    if expected is not None and not expected[1](value):
        raise ValueError(f"expected {expected[0]}, got {value!r}")
    return float(value) if isinstance(default, float) else value


def _is_int(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _expectation(default: Any) -> tuple[str, Callable[[Any], bool]] | None:
    """What a scalar field with this default takes: its description and its check (None: anything)."""
    if isinstance(default, bool):
        return "true or false", lambda v: isinstance(v, bool)
    if isinstance(default, int):
        return "an integer", _is_int
    if isinstance(default, float):
        return "a number", lambda v: _is_int(v) or isinstance(v, float)
    if isinstance(default, str):
        return "a string", lambda v: isinstance(v, str)
    if default is None:
        return None
    return f"a {type(default).__name__}", lambda v: isinstance(v, type(default))


def _as_list(default: tuple, value: Any) -> list:
    """A tuple field's value as a list; integers where the default holds integers."""
    if not isinstance(value, (list, tuple)):
        raise ValueError(f"expected a list, got {value!r}")
    if {type(x) for x in default} <= {int} and not all(_is_int(x) for x in value):
        raise ValueError(f"expected a list of integers, got {value!r}")
    return list(value)


def make_agent(name: str, observation_space: gym.spaces.Box, action_space: gym.spaces.Box,
               rng: np.random.Generator | None = None, seed: int | None = None,
               compute: Compute | None = None, config: Any | None = None, **overrides: Any) -> Agent:
    """Build a registered agent; randomness from ``rng`` (or a fresh stream from ``seed``).

    ``config`` is the agent's config already resolved (``ResolvedRun.agent_config``), in place of
    resolving the agent's defaults and ``overrides`` again.

    ``compute`` (device, matmul precision; default cpu, fp32) is passed only when given, so an
    agent class that predates it still builds on the CPU.
    """
    if rng is None:
        rng = np.random.default_rng(seed)
    entry = get_entry(name)
    extra = {} if compute is None or compute == Compute() else {"compute": compute}
    if config is not None and overrides:
        raise ValueError("make_agent takes a resolved config or overrides, not both")
    config = resolve_config(name, overrides) if config is None else config
    return entry.cls(observation_space, action_space, config, rng, **extra)
