"""Throughput: env steps per second of the real training loop beside the update limit.

The update limit is the same agent's ``update()`` alone in a tight loop, in
the same process, right after the loop filled its buffers: the loop can
never be faster, so ``loop / limit`` says how much the rest of the loop
(acting, the teacher, the env, bookkeeping) costs. Figures are ratios
measured in one process; absolute numbers depend on the machine's load.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import asdict, dataclass

import numpy as np

from agents.actor_critic import ActorCriticAgent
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


def bench_agent(agent: str, env_id: str, steps: int = 2000, warmup: int = 800, updates: int = 300) -> BenchResult:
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
    result = train(config, on_episode=on_episode)
    start = next(i for i, (s, _) in enumerate(marks) if s >= warmup)
    (s0, t0), (s1, t1) = marks[start], marks[-1]
    loop_rate = (s1 - s0) / (t1 - t0)
    if not isinstance(result.agent, ActorCriticAgent):
        return BenchResult(agent, env_id, loop_rate, None, None, s1 - s0)
    limit = update_limit(result.agent.update, updates)
    return BenchResult(agent, env_id, loop_rate, limit, loop_rate / limit, s1 - s0)


def update_limit(update: Callable[[], object], n: int) -> float:
    update()  # first call may allocate
    t0 = time.perf_counter()
    for _ in range(n):
        update()
    return n / (time.perf_counter() - t0)


def bench_sb3_ddpg(env_id: str = "Pendulum-v1", steps: int = 2000, warmup: int = 800) -> float | None:
    """Stable-Baselines3 DDPG with our sizes ((400, 300), batch 64, one update per step): steps/s.

    None when SB3 is not installed (``pip install .[bench]``).
    """
    try:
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


#: Loop env steps/s of one worker (one torch thread) per agent on this project's 2-core reference machine,
#: from `make bench` (README, "Throughput"): what `ppmp grid --dry-run` estimates a grid's time with.
#: MountainCar and LunarLander run within 15 % of Pendulum's rate, so one figure per agent serves all envs.
MEASURED_STEPS_PER_S: dict[str, float] = {"ppmp": 90.0, "pmp": 130.0, "ddpg": 150.0, "ddpg-authors": 150.0,
                                          "dcoach": 1300.0}
#: For an agent the table does not know: the slowest one's rate, so the estimate stays an upper bound.
UNKNOWN_AGENT_STEPS_PER_S = min(MEASURED_STEPS_PER_S.values())


def estimated_seconds(steps_by_agent: dict[str, int], workers: int) -> float:
    """Wall seconds to train ``steps_by_agent`` env steps with ``workers`` processes at the measured rates.

    Work spreads evenly over the workers (a grid's cells are many and small next to its total), so the
    estimate is the one-worker time divided by ``workers``; greedy evaluations are left out (they act
    without learning, about 20x faster per step).
    """
    one = sum(steps / MEASURED_STEPS_PER_S.get(agent, UNKNOWN_AGENT_STEPS_PER_S)
              for agent, steps in steps_by_agent.items())
    return one / max(1, workers)
