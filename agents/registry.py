"""Name -> agent class (+ preset overrides). Adding an agent is one file plus one line here."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym
import numpy as np

from agents.base import Agent
from agents.compute import Compute
from agents.dcoach import AUTHORS_DCOACH, DCOACH
from agents.ddpg import DDPG
from agents.ppmp import PPMP


@dataclass(frozen=True)
class AgentEntry:
    """A registered agent: its class and the config overrides that define the variant."""

    cls: type[Agent]
    preset: dict[str, Any] = field(default_factory=dict)
    summary: str = ""


REGISTRY: dict[str, AgentEntry] = {
    "ppmp": AgentEntry(PPMP, {}, "PPMP: multihead actor-critic, Selector, Predictor and Q-filter"),
    "pmp": AgentEntry(PPMP, {"use_predictor": False}, "PMP: PPMP without predictor and Q-filter"),
    "ddpg": AgentEntry(DDPG, {}, "DDPG with PPMP's learning rates, tau and noise (fair baseline)"),
    "ddpg-authors": AgentEntry(DDPG, {"lr_critic": 1e-3, "tau": 1e-3},
                               "DDPG as in the authors' baseline: critic lr 0.001, tau 0.001"),
    "dcoach": AgentEntry(DCOACH, {}, "D-COACH: policy regressed on corrections only (teacher d = 0)"),
    "dcoach-authors": AgentEntry(DCOACH, AUTHORS_DCOACH,
                                 "D-COACH as its cited code: SGD, 64x64 layer-norm net, replay on each correction"),
}


class UnknownAgentError(ValueError):
    pass


def agent_names() -> list[str]:
    return list(REGISTRY)


def get_entry(name: str) -> AgentEntry:
    try:
        return REGISTRY[name]
    except KeyError:
        raise UnknownAgentError(
            f"unknown agent {name!r}; expected one of: {', '.join(REGISTRY)}") from None


def resolve_config(name: str, overrides: dict[str, Any] | None = None) -> Any:
    """The agent's config dataclass with the variant's preset, then ``overrides``, applied."""
    entry = get_entry(name)
    config_cls = entry.cls.config_cls  # type: ignore[attr-defined]
    values = {**entry.preset, **(overrides or {})}
    known = {f.name: f for f in dataclasses.fields(config_cls)}
    unknown = sorted(set(values) - set(known))
    if unknown:
        raise ValueError(f"unknown {name} config field(s) {', '.join(unknown)}; "
                         f"expected some of: {', '.join(known)}")
    cleaned = {}
    for key, value in values.items():
        default = known[key].default
        # YAML/CLI give lists where the dataclass holds tuples.
        value = tuple(value) if isinstance(default, tuple) and isinstance(value, list) else value
        if not _same_kind(default, value):
            raise ValueError(f"{name} config field {key} expects {type(default).__name__} "
                             f"(default {default!r}), got {value!r}")
        cleaned[key] = value
    config = config_cls(**cleaned)
    hidden = getattr(config, "hidden", (1,))
    if not hidden or not all(isinstance(h, int) and h > 0 for h in hidden):
        raise ValueError(f"{name} config field hidden must be a non-empty list of positive layer sizes, got {hidden!r}")
    return config


def _same_kind(default: Any, value: Any) -> bool:
    """A value fits a field if it has the default's type (an int is fine where a float is)."""
    if default is None or isinstance(default, bool):
        return default is None or isinstance(value, bool)
    if isinstance(default, float):
        return isinstance(value, (int, float)) and not isinstance(value, bool)
    if isinstance(default, int):
        return isinstance(value, int) and not isinstance(value, bool)
    return isinstance(value, type(default))


def make_agent(name: str, observation_space: gym.spaces.Box, action_space: gym.spaces.Box,
               rng: np.random.Generator | None = None, seed: int | None = None,
               compute: Compute | None = None, config: Any | None = None, **overrides: Any) -> Agent:
    """Build a registered agent; randomness from ``rng`` (or a fresh stream from ``seed``).

    ``config`` is the agent's config already resolved (``ResolvedRun.agent_config``), in place of
    resolving the variant's preset and ``overrides`` again.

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
