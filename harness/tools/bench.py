"""Throughput: env steps per second of the real training loop beside the update limit and its floor.

The update limit is the same agent's ``update()`` alone in a tight loop, in
the same process, right after the loop filled its buffers: the loop can
never be faster, so ``loop / limit`` says how much the rest of the loop
(acting, the teacher, the env, bookkeeping) costs. The fp32 matmul floor is
the time of the update's big matrix products alone (``floor_shapes``), timed
back to back: ``limit / floor`` says how much of the update is anything else.
Limit, floor and the bf16 limit are measured interleaved (``rounds`` times,
medians) so that load on a shared machine hits them alike. Figures are ratios
measured in one process; absolute numbers depend on the machine's load.
"""

from __future__ import annotations

import copy
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass

import numpy as np
import torch

from agents.actor_critic import ActorCriticAgent
from agents.compute import cpu_has_bf16
from agents.fused import ActorCriticLearner, Precision, RegressionLearner
from agents.ppmp import PPMP
from harness.config import RunConfig
from harness.loop import EpisodeRecord, train

#: PPMP's stages are shortened so that a short bench exercises predictor and Q-filter too.
BENCH_OVERRIDES: dict[str, dict] = {"ppmp": {"n_p": 300, "n_q": 700}}


@dataclass(frozen=True)
class BenchResult:
    """One agent x env throughput measurement."""

    agent: str
    env: str
    loop_steps_per_s: float
    """Env steps per second of ``harness.loop.train`` after the warm-up steps."""
    update_limit_per_s: float | None
    """``agent.update()`` calls per second in a tight loop (buffers filled); None for agents
    such as D-COACH that learn only when a correction arrives (no per-step update to time)."""
    ratio: float | None
    """loop / limit: 1.0 means the loop costs nothing beyond the learning update."""
    steps: int
    """Steps timed in the loop (after warm-up)."""
    floor_per_s: float | None = None
    """The fp32 matmul floor: the update's big matrix products alone, back to back, per second."""
    share_of_floor: float | None = None
    """limit / floor: 1.0 would be an update that is nothing but its big products."""
    bf16_update_per_s: float | None = None
    """The update limit with ``precision=bf16`` (None where this CPU has no bf16 matrix units)."""
    bf16_speedup: float | None = None
    """bf16 limit / fp32 limit."""
    loop_share_of_floor: float | None = None
    """loop / floor, end to end: (loop / limit) x (limit / floor)."""


def floor_shapes(agent: ActorCriticAgent) -> tuple[int, int, int, int, int, int] | None:
    """(N, h0, h1, forward, input-gradient, weight-gradient products) of the update's big layers.

    The big layer is h0 -> h1 (400 -> 300). A step has it forward in the target actor, target
    critic, critic, actor and the actor loss's state half of the critic (5), backward for the
    critic and the actor (2 + 2); PPMP's predictor adds 1 + 1 + 1. None for a one-layer net.
    """
    c = agent.config
    if len(c.hidden) < 2:
        return None
    pred = int(bool(getattr(c, "use_predictor", False)))
    return c.batch_size, c.hidden[0], c.hidden[1], 5 + pred, 2 + pred, 2 + pred


def floor_fn(n: int, h0: int, h1: int, nf: int, nx: int, nw: int) -> Callable[[], None]:
    g = torch.Generator().manual_seed(0)
    x, w, d = (torch.randn(*s, generator=g) for s in ((n, h0), (h0, h1), (n, h1)))

    def f() -> None:
        for _ in range(nf):
            x @ w
        for _ in range(nx):
            d @ w.T
        for _ in range(nw):
            x.T @ d
    return f


def with_precision(agent: ActorCriticAgent, precision: str) -> ActorCriticAgent:
    """A copy of ``agent`` (weights, buffers, rng) whose learning step runs in ``precision``."""
    twin = copy.deepcopy(agent)
    if not isinstance(twin.learner, ActorCriticLearner):
        raise ValueError("the precision benchmark times the hand-written step; bn_affine runs by autograd")
    twin.learner.p = Precision(precision)
    if isinstance(twin, PPMP) and isinstance(twin.predictor_learner, RegressionLearner):
        twin.predictor_learner.p = Precision(precision)
    return twin


def bench_agent(agent: str, env_id: str, steps: int = 2000, warmup: int = 800, updates: int = 300,
                rounds: int = 3) -> BenchResult:
    """Time ``steps`` loop steps after ``warmup`` steps, then the update limit.

    Episodes are cut to at most 100 steps so episode ends (the timing marks)
    come often; at least two fall in the timed window.
    """
    episode_steps = max(5, min(100, warmup // 2, steps // 2))
    episodes = int(np.ceil((warmup + steps) / episode_steps)) + 1
    marks: list[tuple[int, float]] = []

    def on_episode(rec: EpisodeRecord) -> None:
        marks.append((rec.env_steps, time.perf_counter()))

    config = RunConfig(env_id, agent, seed=0, episodes=episodes, eval_every=0, max_episode_steps=episode_steps,
                       agent_overrides=BENCH_OVERRIDES.get(agent, {}), checkpoint=False)
    result = train(config.resolve(), on_episode=on_episode)
    start = next(i for i, (s, _) in enumerate(marks) if s >= warmup)
    (s0, t0), (s1, t1) = marks[start], marks[-1]
    loop_rate = (s1 - s0) / (t1 - t0)
    if not isinstance(result.agent, ActorCriticAgent):
        return BenchResult(agent, env_id, loop_rate, None, None, s1 - s0)
    fp32 = result.agent
    shapes = floor_shapes(fp32)
    bf16 = with_precision(fp32, "bf16") if cpu_has_bf16() else None
    limits, floors, bf16s = [], [], []
    for _ in range(rounds):  # interleaved: load on the machine hits all three alike
        limits.append(update_limit(fp32.update, updates))
        if shapes is not None:
            floors.append(update_limit(floor_fn(*shapes), updates))
        if bf16 is not None:
            bf16s.append(update_limit(bf16.update, updates))
    limit = float(np.median(limits))
    floor = float(np.median(floors)) if floors else None
    b16 = float(np.median(bf16s)) if bf16s else None
    return BenchResult(agent, env_id, loop_rate, limit, loop_rate / limit, s1 - s0, floor,
                       None if floor is None else limit / floor, b16, None if b16 is None else b16 / limit,
                       None if floor is None else loop_rate / floor)


def update_limit(update: Callable[[], object], n: int) -> float:
    """Calls per second of ``update`` over ``n`` calls, after one untimed call (it may allocate)."""
    update()
    t0 = time.perf_counter()
    for _ in range(n):
        update()
    return n / (time.perf_counter() - t0)


def bench_sb3_ddpg(env_id: str = "Pendulum-v1", steps: int = 2000, warmup: int = 800) -> float | None:
    """Stable-Baselines3 DDPG with our sizes ((400, 300), batch 64, one update per step): steps/s.

    None when SB3 is not installed (``pip install .[bench]``).
    """
    try:
        # optional: SB3 is the bench extra (pip install .[bench]); without it there is no SB3 figure
        import gymnasium as gym
        from stable_baselines3 import DDPG
        from stable_baselines3.common.noise import OrnsteinUhlenbeckActionNoise
    except ImportError:
        return None
    env = gym.make(env_id)
    n = env.action_space.shape[0]
    model = DDPG("MlpPolicy", env, learning_rate=1e-4, buffer_size=1_000_000, learning_starts=64, batch_size=64,
                 tau=0.003, gamma=0.99, train_freq=1, gradient_steps=1,
                 action_noise=OrnsteinUhlenbeckActionNoise(np.zeros(n), 0.3 * np.ones(n), theta=0.15, dt=0.01),
                 policy_kwargs={"net_arch": [400, 300]}, seed=0, device="cpu", verbose=0)
    model.learn(total_timesteps=warmup)
    t0 = time.perf_counter()
    model.learn(total_timesteps=steps, reset_num_timesteps=False)
    return steps / (time.perf_counter() - t0)


def as_dict(results: list[BenchResult], sb3: float | None) -> dict:
    ours = next((r.loop_steps_per_s for r in results if r.agent == "ppmp" and r.env == "Pendulum-v1"), None)
    return {
        "results": [asdict(r) for r in results],
        "sb3_ddpg": None if sb3 is None else {
            "env": "Pendulum-v1", "steps_per_s": sb3,
            "ppmp_over_sb3": None if ours is None else ours / sb3,
        },
    }


