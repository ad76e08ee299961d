"""A ppmp checkpoint: what a tracked run saves at its end, and the agent rebuilt from it (SB3's save/load).

``save_checkpoint`` writes the agent's name, the run's resolved config and the agent's state; the run loop,
the conformance check and the tests write through it. ``read_checkpoint`` loads one with
``torch.load(weights_only=True)``: only tensors and plain data (dicts, lists, tuples, numbers, strings)
unpickle, so a checkpoint from someone else's store cannot run code here. ``rebuild_agent`` makes the agent
from the stored config and compares every tensor's shape with a fresh agent's before anything loads;
``ppmp play`` and the policy teacher read checkpoints through it.
"""

from __future__ import annotations

import dataclasses
import pickle
import re
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch

from agents import Agent, make_agent
from agents.registry import get_entry

#: The artifact name a run's checkpoint has.
CHECKPOINT = "checkpoint.pt"


class CheckpointError(ValueError):
    """A file that is no ppmp checkpoint, or one that does not fit the agent and env; the message names what
    and what was expected."""


@dataclass(frozen=True)
class Checkpoint:
    """What ``harness.loop`` saves at the end of a tracked run."""

    agent: str
    """The registered agent name."""
    config: dict[str, Any]
    """The run's resolved config (``RunConfig.resolved_settings()``): env, agent fields, teacher, budget."""
    state: dict[str, Any]
    """``agent.state_dict(include_optimizers=False)``: networks and counters."""
    source: str = CHECKPOINT
    """Where it came from, for messages (a path or ``run ID``)."""

    @property
    def env_id(self) -> str:
        return str(self.config.get("env"))

    @property
    def max_episode_steps(self) -> int | None:
        value = self.config.get("max_episode_steps")
        return int(value) if value is not None else None

    @property
    def env_kwargs(self) -> dict[str, Any]:
        return dict(self.config.get("env_kwargs") or {})


def save_checkpoint(path: Path, agent_name: str, config: dict[str, Any], agent: Agent) -> None:
    """Write ``agent``'s networks and counters (no optimizer state) with its name and the run's resolved
    config (``ResolvedRun.as_dict()``) to ``path``: what ``read_checkpoint`` reads back."""
    torch.save({"agent": agent_name, "config": config, "state": agent.state_dict(include_optimizers=False)}, path)


def read_checkpoint(path: Path, source: str | None = None) -> Checkpoint:
    """Load a checkpoint file safely; a one-line PlayError for anything but a ppmp checkpoint."""
    source = source or str(path)
    try:
        data = torch.load(path, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError as exc:
        # weights_only refuses any global it does not know (a class, a function): name it.
        text = str(exc)
        found = re.search(r"unsupported global:? (?:GLOBAL )?([\w.]+)", text, re.IGNORECASE)
        if found:
            raise CheckpointError(f"{source} holds a reference to {found.group(1)}; refused (checkpoints load "
                            "with weights_only=True: tensors and plain data only)") from None
        detail = text.split("WeightsUnpickler error:")[-1].strip().splitlines()[0] if "WeightsUnpickler" in text \
            else type(exc).__name__
        raise CheckpointError(f"{source} is not a torch checkpoint ({detail})") from None
    except (RuntimeError, EOFError, OSError, ValueError) as exc:
        first = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise CheckpointError(f"{source} is not a torch checkpoint ({first})") from None
    if not isinstance(data, dict) or not {"agent", "config", "state"} <= set(data):
        keys = sorted(data) if isinstance(data, dict) else type(data).__name__
        raise CheckpointError(f"{source} is not a ppmp checkpoint: expected the keys agent, config, state, got {keys}")
    config, state = data["config"], data["state"]
    if not isinstance(config, dict) or not isinstance(config.get("agent"), dict) or "env" not in config:
        raise CheckpointError(f"{source}: its config has no env or no agent section")
    if not isinstance(state, dict):
        raise CheckpointError(f"{source}: its state is a {type(state).__name__}, expected a dict")
    return Checkpoint(str(data["agent"]), config, state, source)


def agent_fields(ckpt: Checkpoint) -> dict[str, Any]:
    """The agent's config fields from the checkpoint, for ``make_agent``.

    A field this version does not know is an error (the weights may need it);
    a field the checkpoint lacks takes today's default (the shape check below
    catches a default that changes the networks).
    """
    section = dict(ckpt.config["agent"])
    name = section.pop("name", ckpt.agent)
    if name != ckpt.agent:
        raise CheckpointError(f"{ckpt.source} is for agent {ckpt.agent!r} but its config says {name!r}")
    try:
        config_cls = get_entry(ckpt.agent).cls.config_cls
    except ValueError as exc:
        raise CheckpointError(f"{ckpt.source}: {exc}") from None
    known = {f.name for f in dataclasses.fields(config_cls)}
    unknown = sorted(set(section) - known)
    if unknown:
        raise CheckpointError(f"{ckpt.source}: {ckpt.agent} config field(s) {', '.join(unknown)} unknown to this "
                        "version of ppmp (the checkpoint was made by a newer or older version)")
    return section


def state_mismatch(expected: Mapping[str, Any], got: Mapping[str, Any], prefix: str = "") -> str | None:
    """None if ``got`` has the keys and tensor shapes of ``expected`` (a fresh agent's state), else the first
    difference in words."""
    missing = [k for k in expected if k not in got]
    if missing:
        return f"no {prefix}{missing[0]}"
    extra = [k for k in got if k not in expected]
    if extra:
        return f"an unexpected {prefix}{extra[0]}"
    for key, want in expected.items():
        have = got[key]
        if isinstance(want, torch.Tensor):
            if not isinstance(have, torch.Tensor):
                return f"{prefix}{key} is a {type(have).__name__}, expected a tensor"
            if tuple(have.shape) != tuple(want.shape):
                return f"{prefix}{key} has shape {tuple(have.shape)}, expected {tuple(want.shape)}"
        elif isinstance(want, Mapping):
            if not isinstance(have, Mapping):
                return f"{prefix}{key} is a {type(have).__name__}, expected a dict"
            inner = state_mismatch(want, have, f"{prefix}{key}.")
            if inner:
                return inner
    return None


def rebuild_agent(ckpt: Checkpoint, observation_space: gym.spaces.Box, action_space: gym.spaces.Box,
                  seed: int = 0) -> Agent:
    """A fresh agent for these spaces (those of ``ckpt.env_id``) with the checkpoint's config and weights."""
    fields = agent_fields(ckpt)
    try:
        agent = make_agent(ckpt.agent, observation_space, action_space, rng=np.random.default_rng(seed), **fields)
    except (ValueError, TypeError) as exc:
        raise CheckpointError(f"{ckpt.source}: {str(exc).splitlines()[0]}") from None
    problem = state_mismatch(agent.state_dict(include_optimizers=False), ckpt.state)
    if problem:
        raise CheckpointError(f"{ckpt.source} does not fit a {ckpt.agent} on {ckpt.env_id} (obs "
                              f"{observation_space.shape}, actions {action_space.shape}): {problem}")
    agent.load_state_dict(ckpt.state)
    return agent
