"""Each LunarLander, Pendulum and MountainCar teacher flown on its own, beside the authors' logged oracle band.

    python -m studies.derive.teacher_returns [--episodes 30] [--out docs/fidelity/authors-teachers]

Rolls out every expert an oracle can compare against (the analytic experts, the analytic partial oracle, the
authors' networks, and the authors' PID ``LunarOracle``, which floors the main engine at 0.2) in every env it can
fly, episode i from reset seed i, to the env's own time limit; writes ``teacher_returns.csv`` (one row per
rollout) and ``teacher_returns.md`` (mean, s.d., mean length, how many came to rest, the authors' band). The
authors' band is the pair of return levels their figure script drew for the oracle (``Algorithm == oracle`` in
their analysis_batch/csv/oracledata.csv; reports/authors/PROVENANCE.json names the file).
"""

from __future__ import annotations

import argparse
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pandas as pd

from harness.envs import AUTHORS_LANDER, make_env
from harness.teachers.authors import authors_expert
from harness.teachers.experts import EXPERTS, PARTIAL_EXPERTS, lunar_lander_expert

OUT = Path("docs/fidelity/authors-teachers")
V3 = "LunarLanderContinuous-v3"
#: The authors' oracle band (their figure's two oracle levels, oracledata.csv), by our env id.
AUTHORS_BAND = {"Pendulum-v1": "Pendulum-v0", "MountainCarContinuous-v0": "MountainCarContinuous-v0",
                V3: "LunarLanderContinuous-v2", AUTHORS_LANDER: "LunarLanderContinuous-v2"}


def pid_lunar_oracle(obs: np.ndarray) -> np.ndarray:
    """The authors' ``LunarOracle``: gymnasium's heuristic (the same PD law) with the main engine floored at 0.2."""
    action = lunar_lander_expert(obs)
    action[0] = max(action[0], 0.2)
    return action


def teachers() -> list[tuple[str, str, Callable[[np.ndarray], np.ndarray]]]:
    """(env, teacher, expert) for every pair measured."""
    rows = []
    for env_id in ("Pendulum-v1", "MountainCarContinuous-v0"):
        rows += [(env_id, "analytic oracle", EXPERTS[env_id]), (env_id, "authors' network", authors_expert(env_id))]
    for env_id in (V3, AUTHORS_LANDER):
        rows += [(env_id, "analytic oracle", EXPERTS[V3]), (env_id, "analytic partial oracle", PARTIAL_EXPERTS[V3]),
                 (env_id, "authors' network", authors_expert(env_id)),
                 (env_id, "authors' PID LunarOracle", pid_lunar_oracle)]
    return rows


def rollouts(env_id: str, expert: Callable[[np.ndarray], np.ndarray], episodes: int) -> list[dict]:
    env = make_env(env_id)
    out = []
    try:
        for seed in range(episodes):
            obs, _ = env.reset(seed=seed)
            total, steps, rest = 0.0, 0, False
            while True:
                obs, reward, terminated, truncated, _ = env.step(expert(obs))
                total += float(reward)
                steps += 1
                if terminated or truncated:
                    rest = bool(terminated and reward == 100)  # at rest: the +100 of a lander gone to sleep
                    break
            out.append({"seed": seed, "return": total, "steps": steps, "at_rest": rest})
    finally:
        env.close()
    return out


def authors_bands(logs: Path | None) -> dict[str, str]:
    """'low .. high' of the authors' oracle levels per their env id (from oracledata.csv), if given."""
    if logs is None:
        return {}
    data = pd.read_csv(logs)
    oracle = data[data["Algorithm"] == "oracle"]
    return {env: f"{g['Reward'].min():g} .. {g['Reward'].max():g}" for env, g in oracle.groupby("Environment")}


def table(rows: pd.DataFrame, bands: dict[str, str]) -> str:
    lines = ["| env | teacher | rollouts | return, mean +- s.d. | steps, mean | at rest | the authors' oracle band |",
             "|---|---|---|---|---|---|---|"]
    for (env_id, teacher), g in rows.groupby(["env", "teacher"], sort=False):
        band = bands.get(AUTHORS_BAND[env_id], "-")
        lines.append(f"| {env_id} | {teacher} | {len(g)} | {g['return'].mean():.1f} +- {g['return'].std(ddof=1):.1f} "
                     f"| {g['steps'].mean():.0f} | {int(g['at_rest'].sum())}/{len(g)} | {band} |")
    return "\n".join(lines) + "\n"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=30)
    parser.add_argument("--out", type=Path, default=OUT)
    parser.add_argument("--authors-logs", type=Path, default=None,
                        help="the authors' analysis_batch/csv/oracledata.csv, for their oracle band")
    args = parser.parse_args()
    rows = [{"env": env_id, "teacher": name, **r} for env_id, name, expert in teachers()
            for r in rollouts(env_id, expert, args.episodes)]
    frame = pd.DataFrame(rows)
    args.out.mkdir(parents=True, exist_ok=True)
    frame.to_csv(args.out / "teacher_returns.csv", index=False)
    (args.out / "teacher_returns.md").write_text(table(frame, authors_bands(args.authors_logs)))
    print((args.out / "teacher_returns.md").read_text(), end="")


if __name__ == "__main__":
    main()
