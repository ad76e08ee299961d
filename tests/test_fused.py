"""The hand-written update (agents/fused.py) against the autograd reference (agents/reference.py)."""

from __future__ import annotations

import copy
import pickle

import gymnasium as gym
import numpy as np
import pytest
import torch

from agents import make_agent
from agents.base import Transition
from agents.compute import Compute, capability_error, cpu_has_bf16
from agents.reference import ReferenceUpdate
from tests.conftest import TINY

OBS = gym.spaces.Box(-1.0, 1.0, (3,), np.float32)
ACT = gym.spaces.Box(np.array([-2.0, -1.0], np.float32), np.array([2.0, 1.0], np.float32))


def nets(name: str) -> list[str]:
    return ["actor", "critic", "actor_target", "critic_target"] + (["predictor"] if name == "ppmp" else [])


def filled(name: str, seed: int = 0, steps: int = 60, compute: Compute | None = None, **over):
    """An agent with fixed weights and a filled buffer (and B_c): the fixed start of both paths."""
    agent = make_agent(name, OBS, ACT, rng=np.random.default_rng(seed), compute=compute, **{**TINY, **over})
    rng = np.random.default_rng(100 + seed)
    for k in range(steps):
        obs = rng.uniform(-1, 1, 3).astype(np.float32)
        proposal = agent.propose(obs)
        h = np.array([1.0, -1.0], np.float32) if k % 2 else None
        action = agent.correct(proposal, h)
        agent.observe(Transition(obs, action, float(rng.normal()), rng.uniform(-1, 1, 3).astype(np.float32),
                                 bool(k % 7 == 0), False, h, proposal))
    return agent


def assert_same(a, b, names, **tol):
    tol = tol or {"atol": 1e-6, "rtol": 1e-5}
    for name in names:
        pairs = zip(getattr(a, name).named_parameters(), getattr(b, name).named_parameters(), strict=True)
        for (n, p), (_, q) in pairs:
            torch.testing.assert_close(p, q, msg=f"{name}.{n}", **tol)


@pytest.mark.parametrize("hidden", [[16, 16], [12], [16, 12, 8]])
@pytest.mark.parametrize("name", ["ppmp", "pmp", "ddpg"])
def test_fused_update_equals_the_reference_on_a_fixed_sequence_of_batches(name, hidden):
    fast = filled(name, hidden=hidden)
    slow = copy.deepcopy(fast)
    ref = ReferenceUpdate(slow)
    before = copy.deepcopy(fast)
    for _ in range(25):  # the same rng draws, so the same batches in both
        got, expected = fast.update(), ref.update()
        assert set(got) == set(expected) and ("loss/predictor" in got) == (name == "ppmp")
        for k in expected:
            assert got[k] == pytest.approx(expected[k], rel=1e-5, abs=1e-6), k
    assert_same(fast, slow, nets(name))
    assert fast.rng.bit_generator.state == slow.rng.bit_generator.state
    # it did learn: every network moved (a test that compares two frozen agents would pass too)
    for n in nets(name):
        pairs = zip(getattr(fast, n).parameters(), getattr(before, n).parameters(), strict=True)
        moved = [not torch.equal(p, q) for p, q in pairs]
        assert any(moved), n


def test_acting_and_checkpoints_see_the_flat_parameters():
    agent = filled("ppmp")
    obs = np.full(3, 0.3, np.float32)
    a0 = agent.act_greedy(obs)
    for _ in range(20):
        agent.update()
    assert not np.allclose(agent.act_greedy(obs), a0)  # the module reads the updated flat tensor
    state = agent.state_dict()
    fresh = filled("ppmp", seed=5)
    fresh.load_state_dict(state)
    np.testing.assert_array_equal(fresh.act_greedy(obs), agent.act_greedy(obs))
    # optimiser state travels in torch.optim.Adam's format: the two then step alike
    assert set(state["actor_opt"]["state"][0]) == {"step", "exp_avg", "exp_avg_sq"}
    fresh.rng = copy.deepcopy(agent.rng)
    fresh.buffer, fresh.corrections = copy.deepcopy(agent.buffer), copy.deepcopy(agent.corrections)
    for _ in range(3):
        assert fresh.update() == agent.update()
    assert_same(fresh, agent, nets("ppmp"), atol=0.0, rtol=0.0)


@pytest.mark.parametrize("clone", [copy.deepcopy, lambda a: pickle.loads(pickle.dumps(a))])
def test_a_copied_agent_learns_apart_from_its_original(clone):
    agent = filled("ppmp")
    twin = clone(agent)
    frozen = copy.deepcopy(agent.actor)
    for _ in range(5):
        twin.update()
    assert_same(agent, type("A", (), {"actor": frozen})(), ["actor"], atol=0.0, rtol=0.0)
    obs = np.full(3, 0.3, np.float32)
    assert not np.allclose(twin.act_greedy(obs), agent.act_greedy(obs))


@pytest.mark.skipif(not cpu_has_bf16(), reason="this CPU has no native bf16 matrix products")
@pytest.mark.parametrize("name", ["ppmp", "ddpg"])
def test_bf16_products_stay_close_to_fp32_with_fp32_master_weights(name):
    fp32 = filled(name)
    bf16 = filled(name, compute=Compute(precision="bf16"))
    ref = ReferenceUpdate(copy.deepcopy(fp32), precision="bf16")  # autocast's version of the same step
    assert_same(fp32, bf16, nets(name), atol=0.0, rtol=0.0)  # same weights at the start
    for _ in range(10):
        a, b, r = fp32.update(), bf16.update(), ref.update()
        for k in a:
            assert b[k] == pytest.approx(a[k], rel=0.05, abs=1e-3), k
            assert b[k] == pytest.approx(r[k], rel=0.05, abs=1e-3), k
    assert all(p.dtype == torch.float32 for p in bf16.actor.parameters())
    assert bf16.learner.critic_opt.exp_avg.dtype == torch.float32
    assert_same(fp32, bf16, nets(name), atol=2e-3, rtol=0.05)
    pairs = zip(fp32.critic.parameters(), bf16.critic.parameters(), strict=True)
    diff = max(float((p - q).abs().max()) for p, q in pairs)
    assert diff > 0  # the products really ran in bf16


def test_devices_and_precisions_that_cannot_run_are_one_line_errors():
    if not torch.cuda.is_available():
        assert "no CUDA GPU" in capability_error("cuda")
        with pytest.raises(ValueError, match="no CUDA GPU"):
            make_agent("ppmp", OBS, ACT, seed=0, compute=Compute(device="cuda"), **TINY)
    assert "device must be" in capability_error("tpu")
    assert "precision must be" in capability_error("cpu", "fp16")
    with pytest.raises(ValueError, match="precision bf16 is not supported by agent 'dcoach'"):
        make_agent("dcoach", OBS, ACT, seed=0, compute=Compute(precision="bf16"))


def test_grid_device_and_precision_flags_rekey_only_for_precision():
    from pathlib import Path

    from harness.grid.spec import GridError, parse_grid, with_compute

    text = "agents: [ppmp, ddpg]\nenvs: [Pendulum-v1]\nerror_rates: [0.0]\nseeds: [0, 1]\nepisodes: 2\n"
    grid = parse_grid(text, Path("g.yaml"))
    assert with_compute(grid) is grid
    if not torch.cuda.is_available():
        with pytest.raises(GridError, match="no CUDA GPU"):
            with_compute(grid, device="cuda")
    if cpu_has_bf16():
        bf16 = with_compute(grid, precision="bf16")
        assert all(c.config.precision == "bf16" for c in bf16.cells)
        assert not {c.key for c in bf16.cells} & {c.key for c in grid.cells}
        with pytest.raises(GridError, match="not supported by agent 'dcoach'"):
            with_compute(parse_grid(text.replace("ddpg", "dcoach"), Path("g.yaml")), precision="bf16")
