"""Each fidelity switch against a hand computation, the ``authors`` preset, and grid variants."""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math

import gymnasium as gym
import numpy as np
import pytest
import torch

from agents import make_agent
from agents.base import Proposal, Transition
from agents.networks import AUTHORS_HIDDEN_SIGMA
from agents.ppmp import PREDICTOR, STANDBY
from harness.config import ConfigError, RunConfig, implicit_values
from harness.grid.spec import GridError, parse_grid
from harness.loop import train
from harness.presets import get_preset
from harness.teachers.base import FeedbackContext
from harness.teachers.factory import TeacherConfig, make_teacher
from tests.conftest import TINY, run_cli, run_main

OBS = gym.spaces.Box(-1.0, 1.0, (3,), np.float32)
ACT = gym.spaces.Box(np.array([-2.0], np.float32), np.array([2.0], np.float32))


def _linears(module: torch.nn.Module) -> list[torch.nn.Linear]:
    return [m for m in module.modules() if isinstance(m, torch.nn.Linear)]


# -- network initialisation -----------------------------------------------------------------------

def test_authors_init_truncated_normal_hidden_zero_biases_uniform_outputs():
    assert make_agent("ddpg", OBS, ACT, seed=0, **TINY).config.init == "authors"  # the default
    agent = make_agent("ppmp", OBS, ACT, rng=np.random.default_rng(0), hidden=[400, 300], init="authors")
    for net, out_bound in ((agent.actor, 0.001), (agent.critic, 0.003), (agent.predictor, 0.003)):
        layers = _linears(net)
        hidden, out = layers[:-1], layers[-1]
        for lin in hidden:
            w = lin.weight.detach()
            assert float(w.abs().max()) <= 2 * AUTHORS_HIDDEN_SIGMA + 1e-7  # truncated at 2 sigma
            # the std of N(0, s^2) truncated at +-2s is 0.880 s
            assert abs(float(w.std()) - 0.880 * AUTHORS_HIDDEN_SIGMA) < 0.05 * AUTHORS_HIDDEN_SIGMA
            assert torch.count_nonzero(lin.bias) == 0
        top = float(out.weight.detach().abs().max())
        assert top <= out_bound and top > 0.9 * out_bound
        assert torch.count_nonzero(out.bias) == 0


def test_lillicrap_init_fan_in_uniform_with_biases():
    agent = make_agent("ddpg", OBS, ACT, rng=np.random.default_rng(0), hidden=[400, 300], init="lillicrap")
    first = _linears(agent.actor)[0]
    bound = 1 / math.sqrt(first.in_features)
    assert float(first.weight.abs().max()) <= bound and float(first.bias.abs().max()) > 0.5 * bound
    assert torch.count_nonzero(_linears(agent.actor)[-1].bias) > 0


def test_authors_init_heads_nearly_equal_so_gain_is_not_near_one():
    """The heads' spread sets Sigma_p and G: near 1 under Lillicrap's init, well below under the authors'."""
    obs = np.array([0.3, -0.5, 0.8], np.float32)
    gains = {}
    for init in ("lillicrap", "authors"):
        agent = make_agent("ppmp", OBS, ACT, rng=np.random.default_rng(3), hidden=[400, 300], init=init)
        agent.correct(Proposal(np.zeros(1, np.float32), obs), np.ones(1, np.float32))
        gains[init] = agent.diagnostics()["selector/gain"]
    assert gains["lillicrap"] > 0.99 and gains["authors"] < 0.9


# -- OU noise, time limits -------------------------------------------------------------------------

@pytest.mark.parametrize("reset", [True, False])
def test_ou_reset_switch(reset):
    agent = make_agent("ddpg", OBS, ACT, rng=np.random.default_rng(0), ou_reset=reset, **TINY)
    for _ in range(20):
        agent.noise()
    before = agent.noise.state.copy()
    agent.reset_episode()
    assert np.array_equal(agent.noise.state, np.zeros(1)) == reset
    if not reset:
        assert np.array_equal(agent.noise.state, before)


def _transition(terminated: bool, truncated: bool, reward: float = -1.5) -> Transition:
    obs = np.zeros(3, np.float32)
    a = np.zeros(1, np.float32)
    return Transition(obs, a, reward, obs, terminated, truncated, None, Proposal(a, obs))


@pytest.mark.parametrize("timeout_terminal", [False, True])
def test_timeout_terminal_sets_the_stored_done_flag_and_the_target(timeout_terminal):
    agent = make_agent("ddpg", OBS, ACT, rng=np.random.default_rng(0), timeout_terminal=timeout_terminal, **TINY)
    agent.observe(_transition(terminated=False, truncated=True))
    agent.observe(_transition(terminated=True, truncated=False))
    agent.observe(_transition(terminated=False, truncated=False))
    assert agent.buffer.done[:3, 0].tolist() == [float(timeout_terminal), 1.0, 0.0]
    batch = {k: torch.from_numpy(v[:3]) for k, v in (("obs", agent.buffer.obs), ("next_obs", agent.buffer.next_obs),
             ("reward", agent.buffer.reward), ("done", agent.buffer.done), ("head", agent.buffer.head))}
    y = agent.td_target(batch)
    with torch.no_grad():
        q_next = agent.critic_target(batch["next_obs"], agent.actor_target(batch["next_obs"])[:, 0])
    expected_first = -1.5 if timeout_terminal else -1.5 + 0.99 * float(q_next[0])
    assert float(y[0]) == pytest.approx(expected_first, abs=1e-6)
    assert float(y[1]) == pytest.approx(-1.5)


# -- the predictor's noise --------------------------------------------------------------------------

@pytest.mark.parametrize("kind", ["gaussian", "uniform"])
def test_predictor_noise_distribution(kind):
    agent = make_agent("ppmp", OBS, ACT, rng=np.random.default_rng(5), predictor_noise=kind, **TINY)
    twin = np.random.default_rng(5)
    make_agent("ppmp", OBS, ACT, rng=twin, predictor_noise=kind, **TINY)  # same construction draws
    width = 0.025 * 4.0  # predictor_sigma x range
    draws = np.array([agent.predictor_noise() for _ in range(20000)])[:, 0]
    unit = twin.random((20000, 1)) - 0.5 if kind == "uniform" else twin.standard_normal((20000, 1))
    expected = width * unit
    np.testing.assert_allclose(draws, expected[:, 0])
    if kind == "uniform":
        assert draws.min() >= -width / 2 and draws.max() <= width / 2
        assert np.std(draws) == pytest.approx(width / math.sqrt(12), rel=0.03)
    else:
        assert np.std(draws) == pytest.approx(width, rel=0.03)


# -- what enters B_c ---------------------------------------------------------------------------------

@pytest.mark.parametrize("unclipped", [False, True])
def test_store_unclipped(unclipped):
    agent = make_agent("ppmp", OBS, ACT, rng=np.random.default_rng(0), store_unclipped=unclipped, **TINY)
    obs = np.zeros(3, np.float32)
    proposal = Proposal(np.array([1.9], np.float32), obs)
    executed = agent.correct(proposal, np.array([1.0], np.float32))
    gain = agent.diagnostics()["selector/gain"]
    raw = 1.9 + gain * 0.5 * 4.0 + 2 * 0.125 * 4.0  # a + (G c_s + c_o) h
    assert float(executed[0]) == pytest.approx(2.0)
    assert float(agent.corrections.action[0, 0]) == pytest.approx(raw if unclipped else 2.0, rel=1e-5)


def test_authors_gain_is_g_cs_plus_co_over_every_step():
    agent = make_agent("ppmp", OBS, ACT, rng=np.random.default_rng(0), **TINY)
    obs = np.array([0.1, 0.2, 0.3], np.float32)
    agent.correct(Proposal(np.zeros(1, np.float32), obs), None)  # no feedback: logged all the same
    agent.correct(Proposal(np.zeros(1, np.float32), obs), np.ones(1, np.float32))
    d = agent.diagnostics()
    assert d["selector/authors_gain"] == pytest.approx(d["selector/gain"] * 2.0 + 1.0, rel=1e-6)


def test_standby_rule_buffers_counts_buffer_minus_corrections():
    kw = {**TINY, "n_p": 5, "n_q": 1000, "buffer_corrections": 3}
    agents = {rule: make_agent("ppmp", OBS, ACT, rng=np.random.default_rng(0), standby_rule=rule, **kw)
              for rule in ("uncorrected", "buffers")}
    h = np.ones(1, np.float32)
    obs, a = np.zeros(3, np.float32), np.zeros(1, np.float32)
    # 6 corrected steps (B_c holds only 3), then 3 uncorrected ones.
    for k in range(9):
        fb = h if k < 6 else None
        for agent in agents.values():
            if fb is not None:
                agent.correct(Proposal(a, obs), fb)
            agent.observe(Transition(obs, a, 0.0, obs, False, False, fb, Proposal(a, obs)))
    assert agents["uncorrected"].uncorrected_count() == 3 and agents["uncorrected"].stage() == STANDBY
    assert agents["buffers"].uncorrected_count() == 9 - 3 and agents["buffers"].stage() == PREDICTOR


# -- zero-h feedback events --------------------------------------------------------------------------

def _oracle(zero: bool, seed: int = 0):
    cfg = TeacherConfig(zero_feedback=zero, amount=1.0).resolve("Pendulum-v1")
    return make_teacher(cfg, gym.make("Pendulum-v1").action_space, np.random.default_rng(seed))


def test_zero_feedback_returns_h_zero_within_d_and_draws_alike():
    plain, zero = _oracle(False), _oracle(True)
    obs = np.array([1.0, 0.0, 0.0], np.float32)  # upright, at rest: the expert's torque is near 0
    ctx = FeedbackContext(episode=1, step=0)
    for action, expect_zero in ((np.array([0.0], np.float32), True), (np.array([2.0], np.float32), False)):
        h_plain, h_zero = plain.feedback(obs, action, ctx), zero.feedback(obs, action, ctx)
        if expect_zero:
            assert h_plain is None and h_zero is not None and not h_zero.any()
        else:
            assert np.array_equal(h_plain, h_zero) and h_zero.any()
    assert plain.rng.random() == zero.rng.random()  # the same draws per step either way


def test_zero_feedback_events_counted_apart_from_corrections_and_enter_bc():
    base = dict(env_id="Pendulum-v1", agent="ppmp", seed=0, episodes=2, eval_every=0, max_episode_steps=30,
                checkpoint=False, agent_overrides=dict(TINY))
    plain = train(RunConfig(**base, teacher=TeacherConfig(amount=1.0)).resolve())
    zero = train(RunConfig(**base, teacher=TeacherConfig(amount=1.0, zero_feedback=True)).resolve())
    for rec in plain.records:
        assert rec.feedback_events == rec.feedback_count
    assert all(r.feedback_events == r.steps for r in zero.records)  # amount 1: an event every step
    assert sum(r.feedback_count for r in zero.records) < sum(r.feedback_events for r in zero.records)
    assert len(zero.agent.corrections) == sum(r.steps for r in zero.records)
    assert len(plain.agent.corrections) == sum(r.feedback_count for r in plain.records)


# -- the preset ---------------------------------------------------------------------------------------

def test_authors_preset_sets_every_switch_and_explicit_settings_win():
    cfg = RunConfig(env_id="MountainCarContinuous-v0", agent="ppmp", preset="authors",
                    agent_overrides={"ou_reset": True})
    r = cfg.resolved_settings()
    assert (r["agent"]["init"], r["agent"]["predictor_noise"], r["agent"]["store_unclipped"],
            r["agent"]["standby_rule"], r["agent"]["timeout_terminal"]) == ("authors", "uniform", True, "buffers", True)
    assert r["agent"]["ou_reset"] is True  # explicit wins
    assert r["teacher"]["zero_feedback"] is True and r["teacher"]["amount"] == 0.17
    lillicrap = RunConfig(env_id="Pendulum-v1", agent="pmp", preset="authors", agent_overrides={"init": "lillicrap"})
    assert lillicrap.resolved_settings()["agent"]["init"] == "lillicrap"
    explicit = RunConfig(env_id="Pendulum-v1", agent="pmp", preset="authors", teacher=TeacherConfig(amount=0.5))
    assert explicit.resolved_settings()["teacher"]["amount"] == 0.5
    ddpg = RunConfig(env_id="Pendulum-v1", agent="ddpg", preset="authors").resolved_settings()
    assert ddpg["agent"]["init"] == "authors" and "predictor_noise" not in ddpg["agent"]
    assert ddpg["teacher"]["kind"] == "none" and ddpg["teacher"]["zero_feedback"] is False


def test_unknown_preset_is_one_line_error():
    with pytest.raises(ValueError, match=r"unknown preset 'nope'; expected one of: authors"):
        get_preset("nope")
    with pytest.raises(ConfigError, match="unknown preset"):
        RunConfig(env_id="Pendulum-v1", agent="ppmp", preset="nope").validate()


def test_new_fields_at_their_implicit_value_keep_the_old_cell_key():
    """A config as it was before the new fields (init lillicrap) hashes as its resolved config did then."""
    cfg = RunConfig(env_id="Pendulum-v1", agent="ppmp", seed=4, teacher=TeacherConfig(error_rate=0.1),
                    agent_overrides={"init": "lillicrap"})
    old = cfg.resolved_settings()
    for section, cls in (("agent", type(make_agent("ppmp", OBS, ACT, seed=0, **TINY).config)),
                         ("teacher", TeacherConfig)):
        for name in implicit_values(cls):
            old[section].pop(name)
    for f in dataclasses.fields(RunConfig):  # run-level fields added since (precision, device), and those
        if "implicit" in f.metadata or not f.metadata.get("cell_key", True):  # never hashed (checkpoint, preset)
            old.pop(f.name)
    blob = json.dumps(old, sort_keys=True, separators=(",", ":"), default=str)
    assert cfg.cell_key() == hashlib.sha256(blob.encode()).hexdigest()[:16]
    # the device never enters the key (same result on every device); a precision other than fp32 does
    assert dataclasses.replace(cfg, device="cuda:1").cell_key() == cfg.cell_key()
    assert dataclasses.replace(cfg, precision="bf16").cell_key() != cfg.cell_key()
    # the default init (authors) is a change of behaviour, so it has a key of its own
    assert dataclasses.replace(cfg, agent_overrides={}).cell_key() != cfg.cell_key()


# -- grid variants ------------------------------------------------------------------------------------

GRID = """
agents: [ppmp, pmp, ddpg]
envs: [Pendulum-v1]
error_rates: [0.0]
seeds: [0, 1]
episodes: 3
variants:
  default: {}
  init=lillicrap: {agent: {init: lillicrap}, seeds: [0, 1, 2]}
  noise=uniform: {agent: {predictor_noise: uniform}, agents: [ppmp]}
  bc=authors: {agent: {store_unclipped: true}, teacher: {zero_feedback: true}, agents: [ppmp, pmp]}
  authors: {preset: authors}
"""


def test_grid_variants_expand_with_their_own_agents_seeds_and_tags(tmp_path):
    grid = parse_grid(GRID, tmp_path / "g.yaml")
    by_variant: dict[str, list] = {}
    for cell in grid.cells:
        by_variant.setdefault(cell.variant, []).append(cell)
    assert {k: len(v) for k, v in by_variant.items()} == \
        {"default": 6, "init=lillicrap": 9, "noise=uniform": 2, "bc=authors": 4, "authors": 6}
    noise = by_variant["noise=uniform"][0]
    assert noise.tags()["variant"] == "noise=uniform"
    assert noise.config.resolved_settings()["agent"]["predictor_noise"] == "uniform"
    bc = by_variant["bc=authors"][0].config.resolved_settings()
    assert bc["teacher"]["zero_feedback"] is True and bc["agent"]["store_unclipped"] is True
    authors = [c for c in by_variant["authors"] if c.config.agent == "ppmp"][0]
    assert authors.tags()["preset"] == "authors" and authors.config.resolved_settings()["teacher"]["amount"] == 0.27
    assert len({c.key for c in grid.cells}) == len(grid.cells)


@pytest.mark.parametrize("change, message", [
    ("  x: {agent: {nope: 1}}", "variants.x.agent.nope: no agent of this variant has that field"),
    ("  x: {preset: nope}", "variants.x.preset: unknown preset 'nope'; expected one of: authors"),
    # a variant may name its oracle cells' teacher kind (a trained policy, a plugin), but not a person
    ("  x: {teacher: {kind: human}}", "variants.x.teacher.kind: expected 'oracle', 'partial', 'none', 'policy', a "
     "registered teacher or module:factory (a person teaches with ppmp teach), got 'human'"),
    ("  x: {teacher: {error_rate: 0.1}}", "variants.x.teacher.error_rate: unknown key; did you mean error_model?"),
    ("  x: {teacher: {zero_feedback: 1}}", "variants.x.teacher.zero_feedback: expected true or false, got 1"),
    ("  x: {agent: {init: 3}}", "variants.x.agent.init: expected a string, got 3"),
    ("  x: {agents: [dcoach]}", "variants.x.agents[0]: 'dcoach' is not one of the grid's agents"),
])
def test_grid_variant_errors_are_one_line(tmp_path, change, message):
    text = GRID.split("variants:")[0] + "variants:\n" + change + "\n"
    with pytest.raises(GridError) as err:
        parse_grid(text, tmp_path / "g.yaml")
    assert message in str(err.value) and "\n" not in str(err.value)


def test_grid_preset_key_and_unknown_preset(tmp_path):
    grid = parse_grid(GRID.split("variants:")[0] + "preset: authors\n", tmp_path / "g.yaml")
    assert all(c.config.resolved_settings()["agent"]["init"] == "authors" for c in grid.cells)
    with pytest.raises(GridError, match="g.yaml: preset: unknown preset 'x'"):
        parse_grid(GRID.split("variants:")[0] + "preset: x\n", tmp_path / "g.yaml")


# -- CLI ---------------------------------------------------------------------------------------------

def test_cli_preset_and_yaml12_set(tmp_path, new_store):
    uri = f"sqlite:///{tmp_path / 'mlflow.db'}"
    bad = run_main("run", "--agent", "ppmp", "--env", "Pendulum-v1", "--preset", "nope", "--tracking-uri", uri)
    assert bad.returncode == 2 and "--preset: unknown preset 'nope'" in bad.stderr and "authors" in bad.stderr
    assert len(bad.stderr.strip().splitlines()) == 1 and not (tmp_path / "mlflow.db").exists()
    store = new_store(tmp_path / "mlflow.db")
    ok = run_cli("run", "--agent", "pmp", "--env", "Pendulum-v1", "--episodes", "1", "--max-episode-steps", "10",
                 "--preset", "authors", "--set", "lr_actor=1e-4", "--set", "hidden=[8,8]", "--set", "init=lillicrap",
                 "--eval-every", "0", "--tracking-uri", store)
    assert ok.returncode == 0, ok.stderr
    from mlflow import MlflowClient

    run = MlflowClient(store).search_runs([MlflowClient(store).get_experiment_by_name("Default").experiment_id])[0]
    assert run.data.params["agent.lr_actor"] == "0.0001" and run.data.params["agent.init"] == "lillicrap"
    assert run.data.params["agent.ou_reset"] == "False" and run.data.tags["preset"] == "authors"
    assert run.data.params["teacher.zero_feedback"] == "True"
