"""PPMP on TD3 through the harness's own conformance checks and entry point, and TD3's own rules."""

from __future__ import annotations

import copy

import gymnasium as gym
import numpy as np
import pytest
import torch
from ppmp_td3 import PPMPTD3, TD3

from agents import Transition, make_agent
from agents.registry import get_entry
from harness.tools.conformance import run_checks

OBS = gym.spaces.Box(-1.0, 1.0, (3,), np.float32)
ACT = gym.spaces.Box(np.array([-2.0], np.float32), np.array([2.0], np.float32))
SMALL = {"hidden": [16, 16], "batch_size": 8, "learning_starts": 8}


def filled(name: str, steps: int = 60):
    agent = make_agent(name, OBS, ACT, rng=np.random.default_rng(0), **SMALL)
    rng = np.random.default_rng(1)
    for k in range(steps):
        obs = rng.uniform(-1, 1, 3).astype(np.float32)
        proposal = agent.propose(obs)
        h = np.array([1.0], np.float32) if agent.takes_feedback and k % 2 else None
        action = agent.correct(proposal, h)
        agent.observe(Transition(obs, action, float(rng.normal()), rng.uniform(-1, 1, 3).astype(np.float32),
                                 False, False, h, proposal))
    return agent


@pytest.mark.parametrize("name, cls", [("ppmp-td3", PPMPTD3), ("td3", TD3)])
def test_the_plugin_is_found_through_its_entry_point_and_passes_every_check(name, cls):
    entry = get_entry(name)
    assert entry.cls is cls and entry.source.startswith("ppmp-td3==")
    assert {c.name: p for c, p in run_checks(name) if p is not None} == {}


def test_the_actor_moves_every_policy_delay_updates_and_the_critics_every_update():
    agent = filled("ppmp-td3")
    actor = [p.detach().clone() for p in agent.actor.parameters()]
    critic2 = [p.detach().clone() for p in agent.twin.critic2.parameters()]
    first = agent.update()
    assert "loss/actor" not in first and "loss/critic" in first  # update 1 of policy_delay = 2
    assert all(torch.equal(p, q) for p, q in zip(agent.actor.parameters(), actor, strict=True))
    assert not all(torch.equal(p, q) for p, q in zip(agent.twin.critic2.parameters(), critic2, strict=True))
    second = agent.update()
    assert "loss/actor" in second
    assert not all(torch.equal(p, q) for p, q in zip(agent.actor.parameters(), actor, strict=True))


def test_a_copy_learns_exactly_as_its_original():
    agent = filled("ppmp-td3")
    for _ in range(4):
        agent.update()
    twin = copy.deepcopy(agent)
    for _ in range(6):
        assert agent.update() == twin.update()
    for a, b in zip(agent.actor.parameters(), twin.actor.parameters(), strict=True):
        assert torch.equal(a, b)


def test_a_grid_runs_the_plugin_beside_the_built_in_agents(tmp_path):
    import subprocess
    import sys

    from mlflow import MlflowClient

    grid = tmp_path / "g.yaml"
    grid.write_text("agents: [ppmp, ppmp-td3, td3]\nenvs: [Pendulum-v1]\nerror_rates: [0.0]\nseeds: [0]\n"
                    "episodes: 2\nmax_episode_steps: 20\n"
                    "overrides: {ppmp: {hidden: [16, 16]}, ppmp-td3: {hidden: [16, 16]}, td3: {hidden: [16, 16]}}\n")
    store = f"sqlite:///{tmp_path / 'm.db'}"
    res = subprocess.run([sys.executable, "-m", "ppmp.cli", "grid", str(grid), "-j", "2", "--tracking-uri", store],
                         capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    client = MlflowClient(store)
    runs = client.search_runs([client.get_experiment_by_name("g").experiment_id], "attributes.status = 'FINISHED'")
    agents = {r.data.tags.get("agent") for r in runs} - {None}
    assert agents == {"ppmp", "ppmp-td3", "td3"}
