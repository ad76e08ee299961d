"""Learning agents behind one two-phase interface (see agents.base)."""

from agents.base import Agent, Proposal, Transition
from agents.registry import REGISTRY, UnknownAgentError, agent_names, make_agent, resolve_config

__all__ = ["Agent", "Proposal", "Transition", "REGISTRY", "UnknownAgentError", "agent_names",
           "make_agent", "resolve_config"]
