"""The conformance checks (harness/tools/conformance.py) over every registered agent, and each one failing on purpose.

As SB3 runs its tests over every model: a new built-in agent is checked here with no new test.
"""

from __future__ import annotations

import pytest

from agents.registry import BUILT_IN, REGISTRY
from harness.tools.conformance import CHECKS, run_checks
from tests.conftest import run_main

BUILT_INS = [name for name, entry in REGISTRY.items() if entry.source == BUILT_IN]


@pytest.mark.parametrize("name", [*BUILT_INS, "tests.custom_agent:TinyDDPG"])
def test_every_agent_passes_every_check(name):
    results = run_checks(name)
    assert [c.name for c, _ in results] == [c.name for c in CHECKS]
    assert {c.name: p for c, p in results if p is not None} == {}


@pytest.mark.parametrize("agent, check, says", [
    ("tests.broken_agents:NoUpdate", "interface", "the agent cannot be built (Can't instantiate abstract class"),
    ("tests.broken_agents:Noisy", "determinism", "two runs with seed 0 differ from episode 1; draw every random"),
    ("tests.broken_agents:Unbounded", "bounds", "correct gave"),
    ("tests.broken_agents:Amnesiac", "checkpoint", "a fresh agent loaded from state_dict() acts differently"),
])
def test_a_broken_agent_fails_its_check_with_one_line_and_exit_1(agent, check, says):
    res = run_main("check-agent", agent, "--only", check)
    assert res.returncode == 1, res.stderr
    line = res.stdout.strip()
    assert "\n" not in line and line.startswith(f"FAIL  {check}") and says in line, line


def test_check_agent_bad_input_is_exit_2():
    res = run_main("check-agent", "no-such-agent")
    assert res.returncode == 2 and "unknown agent 'no-such-agent'" in res.stderr
    res = run_main("check-agent", "ddpg", "--only", "speed")
    assert res.returncode == 2 and "--only speed: no such check; expected one of: config," in res.stderr


def test_the_lockstep_check_catches_an_agent_whose_update_the_batch_would_replace(monkeypatch):
    # TD3 before agents.vectorized.batchable refused subclasses with their own update: batched as DDPG
    import agents.vectorized
    from agents.actor_critic import ActorCriticAgent
    from harness.tools.conformance import check_lockstep

    assert check_lockstep("td3") is None
    monkeypatch.setattr(agents.vectorized, "batchable", lambda a: isinstance(a, ActorCriticAgent))
    problem = check_lockstep("td3")
    assert problem is not None and problem.startswith("seed 1 in lockstep with seed 0 differs from seed 1 alone")
