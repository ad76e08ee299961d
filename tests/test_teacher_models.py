"""Teacher models: statistics over >= 10,000 events each, no-op settings, CRN across agents, config."""

from __future__ import annotations

import dataclasses

import gymnasium as gym
import numpy as np
import pytest

from agents.registry import resolve_config
from harness.config import ConfigError, RunConfig
from harness.human.playback import ReplayTeacher
from harness.human.session import FeedbackEvent
from harness.loop import Run, run_tags, train
from harness.teachers import FeedbackContext, TeacherConfig, make_teacher
from harness.teachers.experts import EXPERTS
from harness.teachers.models import MODEL_ORDER, DelayTeacher, LapsesTeacher, fatigue_factor, model_rng, parse_models
from harness.teachers.oracle import oracle_feedback
from harness.tracking import MemoryTracker
from tests.conftest import TINY

PENDULUM = "Pendulum-v1"
SPACE = gym.spaces.Box(-2.0, 2.0, (1,), np.float32)
#: The oracle speaks at every step where it disagrees (no schedule decay): every step is a chance.
ALWAYS = dict(amount=1.0, end=1e9, span=1.0)


def teacher(model=None, seed=0, env_id=PENDULUM, space=SPACE, **kw):
    cfg = TeacherConfig(model=model, **{**ALWAYS, **kw}).resolve(env_id)
    return make_teacher(cfg, space, np.random.default_rng(np.random.SeedSequence(seed)))


def pendulum_obs(rng: np.random.Generator, n: int) -> np.ndarray:
    theta, thdot = rng.uniform(-np.pi, np.pi, n), rng.uniform(-8, 8, n)
    return np.stack([np.cos(theta), np.sin(theta), thdot], axis=1).astype(np.float32)


def drive(t, obs, actions, episode_len=200, returns=None):
    """Ask ``t`` once per step; episodes of ``episode_len`` steps; ``returns(i)`` is episode i's return."""
    out, past = [], ()
    for n, (o, a) in enumerate(zip(obs, actions, strict=True)):
        episode, step = n // episode_len + 1, n % episode_len
        if step == 0 and episode > 1 and returns is not None:
            past = (*past, returns(episode - 1))
        out.append(t.feedback(o, a, FeedbackContext(episode, step, 0.0, past)))
    return out


def off_by_one(obs):
    """Actions a full unit below the expert's (d = 0.25): the always-on oracle says +1 every step."""
    return np.array([EXPERTS[PENDULUM](o) - 1.0 for o in obs], np.float32)


def given(hs) -> np.ndarray:
    return np.array([h is not None for h in hs])


def runs_of(mask: np.ndarray, value: bool) -> np.ndarray:
    """Lengths of the maximal runs of ``value`` in ``mask``, the first and last (censored) ones dropped."""
    edges = np.flatnonzero(np.diff(mask.astype(np.int8))) + 1
    bounds = np.concatenate([[0], edges, [mask.size]])
    lengths = np.diff(bounds)[1:-1]
    values = mask[bounds[1:-2]]
    return lengths[values == value]


# -- config ----------------------------------------------------------------------------------------


def test_config_without_model_keeps_its_cell_key():
    """A config that names no model hashes as before the model field existed (grids resume)."""
    from harness.config import cell_key, implicit_values

    config = RunConfig(env_id=PENDULUM, agent="ppmp", seed=3, episodes=5)
    assert implicit_values(TeacherConfig)["model"] is None
    # the hash of the resolved config as it was before the field existed (and without the other implicit ones)
    resolved = config.resolved_settings()
    assert resolved["teacher"].pop("model") is None
    for section, cls in (("teacher", TeacherConfig), ("agent", type(resolve_config("ppmp", {})))):
        for name, value in implicit_values(cls).items():
            if resolved[section].get(name, value) == value:
                resolved[section].pop(name, None)
    for f in dataclasses.fields(RunConfig):  # env_kwargs, precision, device at their defaults here; checkpoint
        if "implicit" in f.metadata or not f.metadata.get("cell_key", True):  # and preset never hashed
            resolved.pop(f.name)
    assert config.cell_key() == cell_key(resolved)
    with_model = dataclasses.replace(config, teacher=TeacherConfig(model={"delay": 8}))
    assert with_model.cell_key() != config.cell_key()
    # shorthand and full spec are the same teacher, the same cell
    full = dataclasses.replace(config, teacher=TeacherConfig(model={"delay": {"k_min": 8, "k_max": 8}}))
    assert with_model.cell_key() == full.cell_key()


def test_model_is_a_tag_and_params():
    config = RunConfig(env_id=PENDULUM, agent="ppmp", teacher=TeacherConfig(model={"lapses": {"on": 0.9},
                                                                                   "delay": [4, 12]}))
    tags = run_tags(config.resolve(check_machine=False))
    assert tags["teacher"] == "oracle" and tags["teacher.model"] == "delay+lapses"
    from harness.config import flatten
    params = flatten(config.resolved_settings())
    assert params["teacher.model.delay.k_min"] == 4 and params["teacher.model.delay.k_max"] == 12
    assert params["teacher.model.lapses.off"] == 0.8
    assert run_tags(RunConfig(env_id=PENDULUM, agent="ppmp").resolve(check_machine=False))["teacher.model"] == "none"


@pytest.mark.parametrize("model, message", [
    ({"delay": -1}, "teacher.model.delay: expected 0 <= k_min <= k_max, got k_min=-1, k_max=-1"),
    ({"delay": "x"}, "teacher.model.delay: expected a number of steps, [k_min, k_max] or a mapping, got 'x'"),
    ({"lapses": {"on": 1.5}}, "teacher.model.lapses.on: expected a probability in [0, 1], got 1.5"),
    ({"lapses": {"of": 0.5}}, "teacher.model.lapses.of: unknown key; expected one of: on, off"),
    ({"fatigue": 0}, "teacher.model.fatigue.half_life: expected a positive number, got 0.0"),
    ({"bias": {"dim": 1}}, "teacher.model.bias.dim: expected an action dimension of Pendulum-v1 (0..0), got 1"),
    ({"bias": {"kind": "swap"}}, "teacher.model.bias.kind: expected flip or prefer, got 'swap'"),
    ({"coarse": True}, "teacher.model.coarse.resolution: expected a number, got True"),
    ({"quit": {"window": 0}}, "teacher.model.quit.window: expected a positive integer, got 0"),
    ({"patience": 3}, "teacher.model.patience: unknown teacher model; expected one of: " + ", ".join(MODEL_ORDER)),
])
def test_bad_model_is_a_one_line_config_error(model, message):
    with pytest.raises(ConfigError) as err:
        RunConfig(env_id=PENDULUM, agent="ppmp", teacher=TeacherConfig(model=model)).validate()
    assert str(err.value) == message


def test_model_streams_leave_the_teacher_stream_alone():
    rng = np.random.default_rng(np.random.SeedSequence(7))
    before = rng.bit_generator.state
    a, b = model_rng(rng, "delay"), model_rng(rng, "lapses")
    assert rng.bit_generator.state == before
    assert a.random() != b.random()
    assert model_rng(rng, "delay").random() == model_rng(np.random.default_rng(np.random.SeedSequence(7)),
                                                         "delay").random()


@pytest.mark.parametrize("model", [{"delay": 0}, {"lapses": {"on": 1.0, "off": 0.5}}, {"fatigue": 1e300},
                                   {"bias": {"rate": 0.0}}, {"coarse": 0.125}, {"quit": 1e300}])
def test_no_op_model_gives_exactly_the_inner_oracles_feedback(model):
    rng = np.random.default_rng(1)
    obs, actions = pendulum_obs(rng, 3000), rng.uniform(-2, 2, (3000, 1)).astype(np.float32)
    plain = drive(teacher(amount=0.3, end=30, span=20), obs, actions, episode_len=100, returns=lambda i: 0.0)
    wrapped = drive(teacher(model, amount=0.3, end=30, span=20), obs, actions, episode_len=100,
                    returns=lambda i: 0.0)
    assert sum(h is not None for h in plain) > 300
    assert all((p is None and w is None) or (p is not None and w is not None and np.array_equal(p, w))
               for p, w in zip(plain, wrapped, strict=True))


# -- statistics, >= 10,000 events each -------------------------------------------------------------


def test_delay_distribution_and_the_pair_it_judges():
    rng = np.random.default_rng(2)
    n = 14_000
    obs, actions = pendulum_obs(rng, n), rng.uniform(-2, 2, (n, 1)).astype(np.float32)
    t = teacher({"delay": [4, 12]})
    assert isinstance(t, DelayTeacher)
    ks, hs = [], []
    for i in range(n):
        ctx = FeedbackContext(i // 500 + 1, i % 500)
        hs.append(t.feedback(obs[i], actions[i], ctx))
        ks.append(t.last_k)
    ks = np.array(ks)
    assert set(ks) == set(range(4, 13))
    assert abs(ks.mean() - 8.0) < 0.1  # uniform on 4..12: mean 8, sd of the mean 0.022
    counts = np.bincount(ks, minlength=13)[4:]
    assert np.all(np.abs(counts / n - 1 / 9) < 0.013)  # sd 0.0027 each
    d = 0.125 * 4.0
    events = 0
    for i, (h, k) in enumerate(zip(hs, ks, strict=True)):
        step = i % 500
        if step < k:
            assert h is None  # nothing k steps back within this episode
            continue
        expected = oracle_feedback(EXPERTS[PENDULUM](obs[i - k]), actions[i - k], d)
        assert (h is None) == (not expected.any())
        if h is not None:
            assert np.array_equal(h, expected)
            events += 1
    assert events >= 10_000


def test_delay_over_a_replayed_session_gives_what_was_pressed_k_steps_earlier():
    events = [FeedbackEvent(1, s, (1.0 if s % 3 else -1.0,), s / 20) for s in range(0, 12_000)]
    from harness.teachers.models import apply_models
    replay = apply_models(ReplayTeacher(events), parse_models({"delay": 5}),
                          np.random.default_rng(np.random.SeedSequence(0)))
    hs = [replay.feedback(np.zeros(3), np.zeros(1), FeedbackContext(1, s)) for s in range(12_000)]
    assert all(h is None for h in hs[:5])
    assert all(h[0] == (1.0 if (s - 5) % 3 else -1.0) for s, h in enumerate(hs) if s >= 5)


def test_lapses_bursts_and_silences_are_geometric():
    n = 60_000
    rng = np.random.default_rng(3)
    obs = pendulum_obs(rng, n)
    t = teacher({"lapses": {"on": 0.7, "off": 0.5}})
    assert isinstance(t, LapsesTeacher)
    mask = given(drive(t, obs, off_by_one(obs)))
    bursts, silences = runs_of(mask, True), runs_of(mask, False)
    assert len(bursts) >= 10_000 and len(silences) >= 10_000
    assert abs(bursts.mean() - 1 / (1 - 0.7)) < 0.1  # sd of the mean about 0.027
    assert abs(silences.mean() - 1 / (1 - 0.5)) < 0.06  # about 0.014
    assert abs(np.mean(bursts == 1) - 0.3) < 0.015  # geometric: P(length 1) = 1 - on
    assert abs(np.mean(silences == 1) - 0.5) < 0.025
    assert abs(mask.mean() - (1 - 0.5) / ((1 - 0.7) + (1 - 0.5))) < 0.01  # stationary share attentive


def test_fatigue_rate_decays_with_the_feedback_given():
    n, half_life = 16_000, 10_000.0
    rng = np.random.default_rng(4)
    obs = pendulum_obs(rng, n)
    mask = given(drive(teacher({"fatigue": half_life}), obs, off_by_one(obs)))
    count = np.cumsum(mask)
    assert count[-1] >= 10_000
    # dn/dt = 0.5 ** (n / h)  ->  n(t) = h / ln 2 * ln(1 + t ln 2 / h)
    t = np.array([2_000, 6_000, 11_000, 16_000])
    expected = half_life / np.log(2) * np.log1p(t * np.log(2) / half_life)
    assert np.all(np.abs(count[t - 1] - expected) / expected < 0.02)
    # the rate per step, binned by the feedback already given, follows the factor
    before = np.concatenate([[0], count[:-1]])
    for lo in (0, 3000, 6000, 9000):
        sel = (before >= lo) & (before < lo + 1000)
        assert abs(mask[sel].mean() - fatigue_factor(before[sel], half_life).mean()) < 0.02


def test_bias_flip_share_and_prefer_share():
    n = 16_000
    rng = np.random.default_rng(5)
    obs, actions = pendulum_obs(rng, n), rng.uniform(-2, 2, (n, 1)).astype(np.float32)
    plain = drive(teacher(), obs, actions)
    flipped = teacher({"bias": {"rate": 0.3}})
    hs = drive(flipped, obs, actions)
    pairs = [(p[0], h[0]) for p, h in zip(plain, hs, strict=True) if p is not None]
    assert len(pairs) >= 10_000 and all(h is not None for p, h in zip(plain, hs, strict=True) if p is not None)
    share = np.mean([h == -p for p, h in pairs])
    assert abs(share - 0.3) < 0.015  # sd about 0.0045
    preferred = drive(teacher({"bias": {"kind": "prefer", "direction": -1, "rate": 0.5}}), obs, actions)
    pairs = [(p[0], h[0]) for p, h in zip(plain, preferred, strict=True) if p is not None]
    assert all(h == -1 for p, h in pairs if p == -1)
    ups = [h for p, h in pairs if p == 1]
    assert len(pairs) >= 10_000 and abs(np.mean(np.array(ups) == -1) - 0.5) < 0.02


def test_coarse_teacher_is_silent_within_its_larger_resolution():
    n = 14_000
    rng = np.random.default_rng(6)
    obs, actions = pendulum_obs(rng, n), rng.uniform(-2, 2, (n, 1)).astype(np.float32)
    diff = np.abs(np.array([EXPERTS[PENDULUM](o) for o in obs]) - actions)[:, 0]
    fine, coarse = given(drive(teacher(), obs, actions)), given(drive(teacher({"coarse": 0.3}), obs, actions))
    assert fine.sum() >= 10_000
    assert np.array_equal(fine, diff > 0.5)
    assert np.array_equal(coarse, diff > 1.2)
    assert 0 < coarse.sum() < fine.sum()


def test_quit_after_success_stops_for_the_rest_of_the_run():
    n, window, threshold = 16_000, 5, 60.0
    rng = np.random.default_rng(7)
    obs = pendulum_obs(rng, n)
    t = teacher({"quit": {"threshold": threshold, "window": window}})
    mask = given(drive(t, obs, off_by_one(obs), episode_len=200, returns=lambda i: float(i)))
    # episode e sees returns 1..e-1; the mean of the last 5 is e - 3 >= 60 from episode 63 on
    assert t.quit_at == 63
    episodes = np.arange(n) // 200 + 1
    assert mask[episodes < 63].all() and mask[episodes < 63].sum() >= 10_000
    assert not mask[episodes >= 63].any()


def test_quit_in_the_loop_reads_the_finished_episodes_returns():
    config = RunConfig(env_id=PENDULUM, agent="ppmp", episodes=3, agent_overrides=dict(TINY), max_episode_steps=30,
                       eval_every=0, teacher=TeacherConfig(model={"quit": -1e9}, **ALWAYS))
    tracker = MemoryTracker()
    train(config.resolve(), tracker)
    counts = tracker.history("feedback/count")
    assert counts[0] > 0 and counts[1:] == [0, 0]  # satisfied by the first episode's return, silent after


# -- common random numbers across agents -----------------------------------------------------------


def _layers(t):
    while t is not None:
        yield t
        t = getattr(t, "inner", None)


def _draw_trace(agent: str, model: dict, steps: int = 120):
    """Per step: every stream state in the teacher stack and each model's own state; the obs seen."""
    tiny = {k: v for k, v in TINY.items() if agent != "dcoach" or k != "learning_starts"}
    config = RunConfig(env_id=PENDULUM, agent=agent, seed=11, episodes=10, agent_overrides=tiny,
                       max_episode_steps=40, eval_every=0, checkpoint=False,
                       teacher=TeacherConfig(model=model, amount=1.0, end=1e9, span=1.0))
    run = Run(config.resolve())
    trace, seen = [], []
    for _ in range(steps):
        run.step()
        trace.append(tuple((str(layer.rng.bit_generator.state["state"]) if hasattr(layer, "rng") else None,
                            getattr(layer, "last_k", None), getattr(layer, "attentive", None))
                           for layer in _layers(run.teacher)))
        seen.append(run.obs.copy())
    run.close()
    return trace, np.array(seen)


@pytest.mark.parametrize("model", [{"delay": [4, 12]}, {"lapses": {"on": 0.8, "off": 0.7}}, {"fatigue": 20},
                                   {"bias": {"rate": 0.5}}, {"coarse": 0.25}, {"quit": -1e9}])
def test_two_agents_at_one_seed_meet_the_same_draws(model):
    ppmp, ppmp_obs = _draw_trace("ppmp", model)
    dcoach, dcoach_obs = _draw_trace("dcoach", model)
    assert not np.allclose(ppmp_obs, dcoach_obs)  # the agents act differently...
    assert ppmp == dcoach  # ...and the teacher stack draws the same numbers at every step
    assert len({step[-1][0] for step in ppmp}) == len(ppmp)  # the oracle's stream moves every step


# -- the grid's teachers axis ----------------------------------------------------------------------

GRID = """agents: [ppmp, ddpg]
envs: [Pendulum-v1]
error_rates: [0.0, 0.1]
seeds: [0, 1]
episodes: 2
"""


def test_grid_teachers_axis_crosses_feedback_agents_only(tmp_path):
    from harness.grid.spec import load_grid

    plain = tmp_path / "plain.yaml"
    plain.write_text(GRID)
    oracle_only = tmp_path / "oracle.yaml"
    oracle_only.write_text(GRID + "teachers: [oracle]\n")
    assert [c.key for c in load_grid(plain).cells] == [c.key for c in load_grid(oracle_only).cells]
    axis = tmp_path / "axis.yaml"
    axis.write_text(GRID + "teachers: [oracle, {delay: 8}, {lapses: {on: 0.9, off: 0.8}}]\n")
    cells = load_grid(axis).cells
    ppmp = [c for c in cells if c.config.agent == "ppmp"]
    assert len(ppmp) == 3 * 2 * 2 and len(cells) - len(ppmp) == 2  # DDPG: once per seed, no teacher
    assert [c.tags()["teacher.model"] for c in ppmp[::4]] == ["none", "delay", "lapses"]
    # YAML's on/off are keys here, not booleans
    assert ppmp[-1].config.resolved_settings()["teacher"]["model"] == {"lapses": {"on": 0.9, "off": 0.8}}
    assert len({c.key for c in cells}) == len(cells)


@pytest.mark.parametrize("axis, message", [
    ("[orcle]", "teachers[0]: expected oracle or a mapping of teacher models (e.g. {delay: 8}), got 'orcle'"),
    ("[oracle, {delay: [4]}]", "teachers[1].delay: expected a number of steps, [k_min, k_max] or a mapping, "
                               "got [4]"),
    ("[{lapses: {on: 0.9, of: 0.8}}]", "teachers[0].lapses.of: unknown key; expected one of: on, off"),
    ("[{delay: 8}, {delay: [8, 8]}]", "teachers[1]: {'delay': [8, 8]} is listed twice (the same teacher as an "
                                      "earlier entry)"),
    ("3", "teachers: expected a list, got 3"),
])
def test_grid_teachers_axis_errors_are_one_line(tmp_path, axis, message):
    from harness.grid.spec import GridError, load_grid

    path = tmp_path / "g.yaml"
    path.write_text(GRID + f"teachers: {axis}\n")
    with pytest.raises(GridError) as err:
        load_grid(path)
    assert str(err.value) == f"{path}: {message}"
