"""R_random and R_oracle per env: the two ends of the normalised score (R - R_random) / (R_oracle - R_random).

Both are measured by the harness, never copied from elsewhere:

- R_random: actions drawn uniformly from the env's action box; episode i
  resets with seed i and draws its actions from ``numpy.random.default_rng([ACTION_SEED, i])``,
  so episode i's return does not depend on how many episodes are measured.
- R_oracle: the env's oracle expert (``harness.teachers.experts.EXPERTS``,
  the controller the synthetic teacher compares against) choosing every
  action; deterministic given the reset seed.

Each is the mean return over ``episodes`` episodes from reset seeds 0 .. episodes-1,
with the same episode cap as the runs it normalises (a run cut at 30 steps is
measured against 30-step references). The table for full-length episodes of
the paper's envs is committed (``TABLE``, written by ``python -m reports.normalization``),
so a report reads it instead of measuring; a capped report measures and caches.
"""

from __future__ import annotations

import argparse
import json
import logging
import re
import sys
from collections.abc import Iterable, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from harness.teachers.experts import EXPERTS
from reports.teacher_returns import Policy, expert_returns, policy_returns

log = logging.getLogger(__name__)

#: The committed table: full-length episodes of the paper's envs.
TABLE = Path(__file__).with_name("normalization.json")
#: Episodes per reference in the committed table (and for references measured on the fly).
EPISODES = 100
#: First entry of the random policy's per-episode seed sequence.
ACTION_SEED = 0
KINDS = ("random", "oracle")
HOW = {
    "random": "actions uniform in the action box; episode i resets with seed i and draws its actions from "
              f"numpy.random.default_rng([{ACTION_SEED}, i])",
    "oracle": "every action from the env's oracle expert (harness.teachers.experts.EXPERTS); episode i resets "
              "with seed i",
}


@dataclass(frozen=True)
class Reference:
    """One env's two reference returns at one episode cap, and how they were measured."""

    env: str
    max_episode_steps: int | None
    """Episode cap the rollouts ran under; None = the env's own time limit."""
    random: float
    """R_random: mean return of the random policy."""
    oracle: float
    """R_oracle: mean return of the oracle expert."""
    episodes: int
    """Rollouts behind each mean (reset seeds 0 .. episodes-1)."""
    random_returns: tuple[float, ...]
    oracle_returns: tuple[float, ...]
    source: str = "measured"
    """``table``: from the committed table (``TABLE``); ``measured``: rolled out for these runs (now or cached)."""

    def normalize(self, returns):
        """(R - R_random) / (R_oracle - R_random)."""
        from reports.metrics import normalized_score  # pandas, scipy: python -m reports.normalization needs neither

        return normalized_score(returns, self.random, self.oracle)

    def to_json(self) -> dict:
        out = asdict(self)
        out["random_returns"], out["oracle_returns"] = list(self.random_returns), list(self.oracle_returns)
        return out

    @classmethod
    def from_json(cls, d: dict, source: str | None = None) -> Reference:
        cap = d["max_episode_steps"]
        return cls(env=str(d["env"]), max_episode_steps=None if cap is None else int(cap), random=float(d["random"]),
                   oracle=float(d["oracle"]), episodes=int(d["episodes"]),
                   random_returns=tuple(map(float, d["random_returns"])),
                   oracle_returns=tuple(map(float, d["oracle_returns"])), source=source or d.get("source", "measured"))


def random_returns(env_id: str, episodes: int, max_episode_steps: int | None = None) -> np.ndarray:
    from harness.envs import make_env  # gymnasium: only to measure, as reports/teacher_returns.py's rollouts

    env = make_env(env_id)
    low, high = env.action_space.low.astype(np.float64), env.action_space.high.astype(np.float64)
    env.close()

    def policy_for(i: int) -> Policy:
        rng = np.random.default_rng([ACTION_SEED, i])
        return lambda obs: rng.uniform(low, high).astype(np.float32)

    return policy_returns(env_id, policy_for, episodes, max_episode_steps)


def oracle_returns(env_id: str, episodes: int, max_episode_steps: int | None = None) -> np.ndarray:
    return expert_returns(env_id, "oracle", episodes, max_episode_steps)


def has_oracle(env_id: str) -> bool:
    return env_id in EXPERTS


def measure(env_id: str, episodes: int = EPISODES, max_episode_steps: int | None = None) -> Reference:
    """Roll out both policies; a ValueError when the env has no oracle or they score the same."""
    if not has_oracle(env_id):
        raise ValueError(f"no oracle expert for {env_id!r}, so no normalised score; "
                         f"there is one for: {', '.join(EXPERTS)}")
    rand = random_returns(env_id, episodes, max_episode_steps)
    orac = oracle_returns(env_id, episodes, max_episode_steps)
    ref = Reference(env_id, max_episode_steps, float(rand.mean()), float(orac.mean()), episodes,
                    tuple(rand.tolist()), tuple(orac.tolist()))
    if not ref.oracle > ref.random:
        raise ValueError(f"{env_id}: the oracle's mean return {ref.oracle:g} is not above the random policy's "
                         f"{ref.random:g} (cap {max_episode_steps}), so (R - R_random) / (R_oracle - R_random) "
                         "means nothing")
    return ref


def write_table(refs: Sequence[Reference], path: Path) -> Path:
    import gymnasium  # its version, for a table just measured (which loaded it); a report reads tables without

    doc = {"what": "R_random and R_oracle per env for the normalised score (R - R_random) / (R_oracle - R_random)",
           "how": HOW, "gymnasium": gymnasium.__version__,
           "regenerate": "python -m reports.normalization --episodes N --out PATH",
           "references": [r.to_json() for r in refs]}
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(dump(doc))
    return path


def dump(doc: dict) -> str:
    """JSON, indented, with each list of returns on one line (the table stays a screenful per env)."""
    text = json.dumps(doc, indent=1)
    return re.sub(r"\[\s+([-0-9.,\se]+?)\s+\]", lambda m: "[" + " ".join(m.group(1).split()) + "]", text) + "\n"


def read_table(path: Path = TABLE, source: str = "table") -> dict[tuple[str, int | None], Reference]:
    """(env, cap) -> Reference from a table file; an unreadable file is an empty table (and a warning)."""
    try:
        doc = json.loads(path.read_text())
        refs = [Reference.from_json(d, source=source) for d in doc["references"]]
    except FileNotFoundError:
        return {}
    except (ValueError, KeyError, TypeError, OSError) as exc:
        log.warning("ignoring unreadable normalisation table %s: %s", path, exc)
        return {}
    return {(r.env, r.max_episode_steps): r for r in refs}


def references(keys: Iterable[tuple[str, int | None]], cache_dir: Path | None = None,
               episodes: int = EPISODES, table: Path = TABLE) -> tuple[dict, dict[str, str]]:
    """Reference per (env, cap): the committed table's where it has that env and cap, else measured
    (and cached in ``cache_dir``). Returns (references, env -> why it has none)."""
    known = read_table(table)
    cached = read_table(cache_dir / "normalization.json", "measured") if cache_dir is not None else {}
    out, missing, new = {}, {}, False
    for key in sorted(set(keys), key=lambda k: (k[0], k[1] or 0)):
        env, cap = key
        hit = known.get(key) or cached.get(key)
        if hit is not None and hit.episodes == episodes:
            out[key] = hit
            continue
        try:
            out[key] = cached[key] = measure(env, episodes, cap)
            new = True
        except ValueError as exc:
            missing[env] = str(exc)
    if new and cache_dir is not None:
        write_table(list(cached.values()), cache_dir / "normalization.json")
    return out, missing


def main(argv: Sequence[str] | None = None) -> int:
    from harness.envs import PAPER_ENVS  # gymnasium: as random_returns (the command measures anyway)

    p = argparse.ArgumentParser(prog="python -m reports.normalization",
                                description="Measure R_random and R_oracle per env and write the table that "
                                            "ppmp report normalises scores with.")
    p.add_argument("--episodes", type=int, default=EPISODES, help=f"rollouts per reference (default {EPISODES})")
    p.add_argument("--envs", nargs="+", default=list(PAPER_ENVS), help="envs (default: the paper's three)")
    p.add_argument("--max-episode-steps", type=int, default=None, help="episode cap (default: the env's own)")
    p.add_argument("--out", type=Path, default=TABLE, help=f"table file (default {TABLE})")
    args = p.parse_args(argv)
    if args.episodes < 1 or (args.max_episode_steps is not None and args.max_episode_steps < 1):
        print("error: --episodes and --max-episode-steps must be positive", file=sys.stderr)
        return 2
    refs = []
    for env in args.envs:
        try:
            ref = measure(env, args.episodes, args.max_episode_steps)
        except ValueError as exc:
            print(f"error: {exc}", file=sys.stderr)
            return 2
        refs.append(ref)
        print(f"{env}: R_random {ref.random:.1f}, R_oracle {ref.oracle:.1f} ({ref.episodes} episodes each)")
    write_table(refs, args.out)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
