"""Reference returns for the partial-oracle figure: the teachers flown on their own.

The teacher's own return is not in the tracking store (a run logs the agent,
not the teacher), so it is measured here: the expert controller from
``harness.teachers.experts`` rolled out on the env from ``episodes`` fixed
start states (reset seeds 0 .. episodes-1), with the same episode cap as the
runs it is compared with. Deterministic: the experts are analytic controllers.
"""

from __future__ import annotations

import json
import logging
from collections.abc import Callable
from pathlib import Path

import numpy as np

from harness.teachers.experts import EXPERTS, PARTIAL_EXPERTS

log = logging.getLogger(__name__)

#: A policy for one rollout: observation -> action.
Policy = Callable[[np.ndarray], np.ndarray]


def policy_returns(env_id: str, policy_for: Callable[[int], Policy], episodes: int,
                   max_episode_steps: int | None = None) -> np.ndarray:
    """Return of each of ``episodes`` rollouts; episode i resets with seed i and acts with ``policy_for(i)``."""
    from harness.envs import make_env  # gymnasium and torch (the loop): only where rollouts run
    from harness.loop import episode_return

    env = make_env(env_id)
    try:
        out = [episode_return(env, policy_for(i), i, max_episode_steps) for i in range(episodes)]
    finally:
        env.close()
    return np.asarray(out)


def expert_returns(env_id: str, kind: str = "partial", episodes: int = 10,
                   max_episode_steps: int | None = None) -> np.ndarray:
    """Return of each of ``episodes`` rollouts of the ``kind`` expert (oracle or partial)."""
    experts = PARTIAL_EXPERTS if kind == "partial" else EXPERTS
    if env_id not in experts:
        raise ValueError(f"no {kind} expert for {env_id!r}; there is one for: {', '.join(experts)}")
    return policy_returns(env_id, lambda _: experts[env_id], episodes, max_episode_steps)


def cached_expert_returns(cache_dir: Path | None, env_id: str, kind: str, episodes: int,
                          max_episode_steps: int | None) -> np.ndarray:
    """``expert_returns``, remembered in ``cache_dir`` (a LunarLander rollout set takes seconds)."""
    if cache_dir is None:
        return expert_returns(env_id, kind, episodes, max_episode_steps)
    path = cache_dir / f"expert-{env_id}-{kind}-{episodes}-{max_episode_steps or 'full'}.json"
    if path.is_file():
        try:
            return np.asarray(json.loads(path.read_text()), dtype=np.float64)
        except (ValueError, OSError) as exc:
            log.warning("ignoring unreadable %s: %s", path, exc)
    values = expert_returns(env_id, kind, episodes, max_episode_steps)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(values.tolist()))
    return values
