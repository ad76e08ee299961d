"""The PPMP actor issue: saturation and G-collapse diagnostics, the deployed policy, bn_affine and actor_bc."""

from __future__ import annotations

import copy

import numpy as np
import pytest
import torch

from agents import losses, make_agent
from agents.actor_critic import SATURATION_THRESHOLD, probe_indices, saturation
from agents.networks import Affine
from agents.ppmp import COLLAPSE_EPSILON, PREDICTOR, Q_FILTER, STANDBY
from agents.reference import ReferenceUpdate
from harness import names
from harness.config import RunConfig
from harness.loop import train
from harness.presets import get_preset
from tests.conftest import TINY
from tests.test_fused import ACT, OBS, assert_same, filled, nets

BC = {"bc": {"actor_bc": 1.0}, "bc-qfilter": {"actor_bc": 1.0, "actor_bc_filter": True}}


def saturate(actor, scale: float = 50.0) -> None:
    """Push every head's output far beyond the tanh knee: one large bias on the actor's output layer."""
    with torch.no_grad():
        actor.out.bias.fill_(scale)


# -- the diagnostics ---------------------------------------------------------------------------------

def test_saturation_is_the_share_of_states_where_any_head_passes_the_threshold():
    pre = np.zeros((4, 3, 2))
    pre[0, 2, 1] = SATURATION_THRESHOLD + 0.1  # one head, one channel is enough
    pre[1, 0, 0] = -(SATURATION_THRESHOLD + 5.0)  # either sign
    pre[2, 1, 1] = SATURATION_THRESHOLD  # at the threshold is not beyond it
    share, largest = saturation(pre)
    assert share == 0.5 and largest == pytest.approx(SATURATION_THRESHOLD + 5.0)
    assert list(probe_indices(3)) == [0, 1, 2] and len(probe_indices(10_000)) == 256
    assert probe_indices(10_000)[[0, -1]].tolist() == [0, 9999]  # the whole buffer, oldest to newest


@pytest.mark.parametrize("name", ["ppmp", "pmp", "ddpg"])
def test_every_actor_critic_reports_its_saturation_each_episode_without_drawing_from_its_rng(name):
    agent = filled(name)
    state = copy.deepcopy(agent.rng.bit_generator.state)
    healthy = agent.diagnostics()
    assert healthy["actor/saturated"] == 0.0 and healthy["actor/pre_tanh_max"] < 1.0
    assert healthy["actor/share"] == 1.0 if name != "ppmp" else 0.0 <= healthy["actor/share"] <= 1.0
    saturate(agent.actor)
    sick = agent.diagnostics()
    assert sick["actor/saturated"] == 1.0 and sick["actor/pre_tanh_max"] > 40
    assert agent.rng.bit_generator.state == state


def test_g_collapses_when_the_heads_agree_and_not_at_the_start():
    agent = filled("ppmp", hidden=[400, 300])  # the paper's sizes: with tiny nets the heads start nearly equal
    obs = np.full(3, 0.9, np.float32)
    agent.diagnostics()
    agent.correct(agent.propose(obs), np.array([1.0, 0.0], np.float32))
    assert agent.diagnostics()["selector/collapsed"] == 0.0  # G about 0.1 here: the heads differ
    saturate(agent.actor_target)  # Sigma_p comes from the target heads: all at the bound, identical
    agent.correct(agent.propose(obs), np.array([1.0, 0.0], np.float32))
    d = agent.diagnostics()
    assert d["selector/collapsed"] == 1.0 and d["selector/gain"] < COLLAPSE_EPSILON


# -- the deployed policy -----------------------------------------------------------------------------

def test_the_deployed_policy_follows_the_stage_and_the_q_filter():
    agent = filled("ppmp", steps=80)
    obs = np.full(3, 0.2, np.float32)
    assert agent.stage() == STANDBY and agent.deploys_greedy()
    np.testing.assert_array_equal(agent.act_deployed(obs), agent.act_greedy(obs))
    with torch.no_grad():
        agent.predictor.out.bias.fill_(2.0)  # the predictor now says "high" everywhere, far from the actor
    predicted = agent.clip(agent.predictor(agent.obs_tensor(obs))[0].detach().numpy())
    agent.uncorrected = agent.config.n_p
    assert agent.stage() == PREDICTOR and not agent.deploys_greedy()
    np.testing.assert_array_equal(agent.act_deployed(obs), predicted)
    agent.samples = agent.config.n_q
    assert agent.stage() == Q_FILTER
    a_p = agent.act_greedy(obs)
    q = agent.q_filter(agent.obs_tensor(obs), np.stack([a_p, predicted]))
    np.testing.assert_array_equal(agent.act_deployed(obs), predicted if q[1] > q[0] else a_p)
    with torch.no_grad():  # the critic turned upside down (Q -> -Q) makes the other choice
        agent.critic.rest[-1].weight.neg_()
        agent.critic.rest[-1].bias.neg_()
    np.testing.assert_array_equal(agent.act_deployed(obs), a_p if q[1] > q[0] else predicted)


def test_a_run_logs_the_deployed_return_beside_the_greedy_one():
    config = RunConfig(env_id="MountainCarContinuous-v0", agent="ppmp", seed=0, episodes=4, eval_every=2,
                       eval_episodes=1, max_episode_steps=40,
                       agent_overrides={**TINY, "n_p": 40, "n_q": 100})
    result = train(config.resolve())
    metrics = [r.metrics() for r in result.records]
    for m in metrics:  # the four diagnostics, every episode
        assert {names.ACTOR_SATURATED, names.ACTOR_PRE_TANH_MAX, names.ACTOR_SHARE, names.SELECTOR_COLLAPSED} <= set(m)
    evals = [m for m in metrics if names.EVAL_RETURN in m]
    assert len(evals) == 2 and all(names.DEPLOYED_RETURN in m for m in evals)
    assert [r.extra["agent/stage"] for r in result.records][-1] == 2.0  # the Q-filter was deployed at the end
    # the predictor acted in some steps, so the actor's share fell below 1
    assert min(m[names.ACTOR_SHARE] for m in metrics) < 1.0
    ddpg = train(RunConfig(env_id="MountainCarContinuous-v0", agent="ddpg", seed=0, episodes=2, eval_every=1,
                           eval_episodes=1, max_episode_steps=20, agent_overrides=dict(TINY)).resolve())
    assert all(r.deployed_return == r.eval_return for r in ddpg.records)


# -- bn_affine ---------------------------------------------------------------------------------------

@pytest.mark.parametrize("name", ["ppmp", "ddpg"])
def test_bn_affine_puts_a_learnable_scale_and_shift_where_the_authors_had_batch_norm(name):
    agent = filled(name, bn_affine=True)
    affines = {n: [m for m in getattr(agent, n).modules() if isinstance(m, Affine)] for n in nets(name)}
    assert [len(affines[n]) for n in ("actor", "critic")] == [2, 1]
    if name == "ppmp":
        assert len(affines["predictor"]) == 2
    gamma = affines["actor"][0].weight.detach().clone()
    assert 0.98 < float(gamma.min()) and float(gamma.max()) < 1.02 and float(gamma.std()) > 0  # N(1, 0.002^2)
    slow = copy.deepcopy(agent)
    ref = ReferenceUpdate(slow)
    for _ in range(10):
        got, expected = agent.update(), ref.update()
        assert got == pytest.approx(expected, rel=1e-5, abs=1e-6)
    assert_same(agent, slow, nets(name))
    assert not torch.equal(affines["actor"][0].weight, gamma)  # the scale learns
    state = agent.state_dict()
    fresh = filled(name, seed=3, bn_affine=True)
    fresh.load_state_dict(state)
    obs = np.full(3, 0.3, np.float32)
    np.testing.assert_array_equal(fresh.act_greedy(obs), agent.act_greedy(obs))


def test_the_authors_preset_sets_bn_affine():
    assert get_preset("authors").agent["bn_affine"] is True
    resolved = RunConfig(env_id="Pendulum-v1", agent="ddpg", preset="authors").resolved_settings()
    assert resolved["agent"]["bn_affine"] is True


# -- actor_bc ----------------------------------------------------------------------------------------

@pytest.mark.parametrize("hidden", [[16, 16], [12], [16, 12, 8]])
@pytest.mark.parametrize("variant", list(BC))
@pytest.mark.parametrize("name", ["ppmp", "pmp"])
def test_actor_bc_hand_written_equals_autograd(name, variant, hidden):
    fast = filled(name, hidden=hidden, **BC[variant])
    slow = copy.deepcopy(fast)
    ref = ReferenceUpdate(slow)
    for _ in range(15):
        got, expected = fast.update(), ref.update()
        assert set(got) == set(expected) and "loss/actor_bc" in got
        for k in expected:
            assert got[k] == pytest.approx(expected[k], rel=1e-5, abs=1e-6), k
    assert_same(fast, slow, nets(name))
    assert fast.rng.bit_generator.state == slow.rng.bit_generator.state


def test_actor_bc_pulls_the_actor_toward_b_c_and_its_q_filter_drops_pairs_the_critic_rejects():
    fast = {"steps": 120, "lr_actor": 1e-2}  # a quick actor, so 40 updates move it visibly
    base = filled("pmp", **fast)
    cloned = filled("pmp", **fast, actor_bc=5.0)
    filtered = filled("pmp", **fast, actor_bc=5.0, actor_bc_filter=True)
    assert base.demonstrations() is None and cloned.demonstrations() is not None
    demo_obs = torch.as_tensor(cloned.corrections.obs[:len(cloned.corrections)])
    target = torch.as_tensor(cloned.corrections.action[:len(cloned.corrections)]).unsqueeze(1)

    def gap(agent) -> float:
        with torch.no_grad():
            return float(((agent.actor(demo_obs) - target) / agent.actor.bound.half_range).square().mean())

    start = gap(base)
    for a in (base, cloned):
        a.rng = np.random.default_rng(7)  # the same batches for both
        assert ("loss/actor_bc" in a.update()) == (a is cloned)
        for _ in range(40):
            a.update()
    assert gap(cloned) < 0.9 * start and gap(cloned) < gap(base)
    # the Q-filter: the same demo batch with and without it, as the critic learns
    demo = filtered.corrections.sample(32, np.random.default_rng(1))
    c, half = filtered.critic, filtered.actor.bound.half_range
    shares = []
    for _ in range(40):
        with torch.no_grad():
            plain, masked = (float(losses.actor_bc_loss(filtered.actor, c.state_features, c.q_many, demo, half,
                                                        1.0, f)) for f in (False, True))
        shares.append(masked / plain)
        filtered.update()
    assert all(0 <= s <= 1 for s in shares) and any(0 < s < 1 for s in shares)


def test_actor_bc_must_be_non_negative_and_seeds_in_lockstep_update_one_by_one():
    from agents.vectorized import batchable

    with pytest.raises(ValueError, match="actor_bc must be a number >= 0"):
        make_agent("ppmp", OBS, ACT, seed=0, actor_bc=-1.0, **TINY)
    assert batchable(filled("ppmp")) and not batchable(filled("ppmp", actor_bc=1.0))
    assert RunConfig(env_id="Pendulum-v1", agent="ppmp").cell_key() == \
        RunConfig(env_id="Pendulum-v1", agent="ppmp",
                  agent_overrides={"actor_bc": 0.0, "actor_bc_filter": False, "bn_affine": False}).cell_key()
    assert RunConfig(env_id="Pendulum-v1", agent="ppmp").cell_key() != \
        RunConfig(env_id="Pendulum-v1", agent="ppmp", agent_overrides={"actor_bc": 1.0}).cell_key()



def test_variants_compare_with_the_baseline_a_report_names():
    import pandas as pd

    from reports.variants import primary, variant_table

    rows = [{"env": "Pendulum-v1", "agent": "ppmp", "variant": v, "teacher": "oracle", "error_rate": 0.0,
             "final_eval_return": r + i, "eval_auc": r} for v, r in (("none", -300.0), ("bc", -150.0))
            for i in range(4)]
    summaries = pd.DataFrame(rows)
    table = variant_table(summaries, reps=200, baseline="none").set_index("variant")
    assert table.loc["none", "poi"] == 0.5 and table.loc["bc", "poi"] == 1.0
    assert set(primary(summaries, "none")["variant"]) == {"none"}
    assert variant_table(summaries, reps=200)["poi"].isna().all()  # no "default" variant to compare with
