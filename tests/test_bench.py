"""``ppmp bench --json`` writes the throughput figures in a stable shape (no timing asserted)."""

from __future__ import annotations

import json

from agents.compute import cpu_has_bf16
from harness.tools.bench import floor_shapes
from tests.conftest import run_cli, run_main


def test_bench_times_the_papers_three_envs_unless_told_otherwise():
    from ppmp.cli import build_parser

    args = build_parser("bench").parse_args(["bench"])
    assert args.envs == ["Pendulum-v1", "MountainCarContinuous-v0", "LunarLanderContinuous-v3"]


def test_bench_json_shape(tmp_path):
    out = tmp_path / "bench.json"
    proc = run_cli("bench", "--agents", "ddpg", "dcoach", "--envs", "Pendulum-v1", "--steps", "60", "--warmup", "40",
                   "--updates", "10",
                   "--rounds", "1", "--json", str(out), timeout=300)
    assert proc.returncode == 0, proc.stderr
    data = json.loads(out.read_text())
    rows = data["results"]
    assert [(r["agent"], r["env"]) for r in rows] == [("ddpg", "Pendulum-v1"), ("dcoach", "Pendulum-v1")]
    for r in rows:
        assert set(r) == {"agent", "env", "loop_steps_per_s", "update_limit_per_s", "ratio", "steps", "floor_per_s",
                          "share_of_floor", "bf16_update_per_s", "bf16_speedup", "loop_share_of_floor"}
        assert r["loop_steps_per_s"] > 0 and r["steps"] >= 60
    ddpg, dcoach = rows
    assert ddpg["update_limit_per_s"] > 0
    assert abs(ddpg["ratio"] - ddpg["loop_steps_per_s"] / ddpg["update_limit_per_s"]) < 1e-9
    assert ddpg["floor_per_s"] > 0
    assert abs(ddpg["share_of_floor"] - ddpg["update_limit_per_s"] / ddpg["floor_per_s"]) < 1e-9
    assert abs(ddpg["loop_share_of_floor"] - ddpg["loop_steps_per_s"] / ddpg["floor_per_s"]) < 1e-9
    if cpu_has_bf16():
        assert abs(ddpg["bf16_speedup"] - ddpg["bf16_update_per_s"] / ddpg["update_limit_per_s"]) < 1e-9
    else:
        assert ddpg["bf16_update_per_s"] is None and ddpg["bf16_speedup"] is None
    assert dcoach["update_limit_per_s"] is None and dcoach["ratio"] is None  # learns only on corrections
    assert dcoach["floor_per_s"] is None and dcoach["bf16_speedup"] is None and dcoach["loop_share_of_floor"] is None
    sb3 = data["sb3_ddpg"]
    assert sb3["env"] == "Pendulum-v1" and sb3["steps_per_s"] > 0 and sb3["ppmp_over_sb3"] is None  # no ppmp row


def test_bench_rejects_unknown_agent_in_one_line():
    proc = run_main("bench", "--agents", "nope")
    assert proc.returncode == 2 and len(proc.stderr.strip().splitlines()) == 1
    assert "unknown agent 'nope'" in proc.stderr


def test_floor_counts_the_big_products_of_each_update():
    import gymnasium as gym

    from agents import make_agent

    env = gym.make("Pendulum-v1")
    shapes = {n: floor_shapes(make_agent(n, env.observation_space, env.action_space, seed=0))
              for n in ("ppmp", "pmp", "ddpg")}
    assert shapes["ppmp"] == (64, 400, 300, 6, 3, 3)  # the predictor adds one of each
    assert shapes["pmp"] == shapes["ddpg"] == (64, 400, 300, 5, 2, 2)
    assert floor_shapes(make_agent("ddpg", env.observation_space, env.action_space, seed=0, hidden=(8,))) is None


def test_the_dry_runs_rates_come_from_the_measurement_script_and_estimate_a_real_run_within_2x():
    from harness.config import RunConfig
    from harness.loop import train
    from harness.rates import MEASURED_RATES_FILE, MEASURED_STEPS_PER_S, estimated_seconds
    from harness.threads import one_torch_thread
    from harness.tools.bench import BENCH_OVERRIDES

    measured = json.loads(MEASURED_RATES_FILE.read_text())
    # the command as it was run (the script now lives at studies/bench/measure_rates.py)
    assert measured["steps_per_s"] == MEASURED_STEPS_PER_S and measured["command"].startswith(
        "python -m studies.") and "measure_rates" in measured["command"] and len(measured["commit"]) == 40
    assert set(MEASURED_STEPS_PER_S) >= {"ppmp", "pmp", "ddpg", "ddpg-authors", "dcoach", "dcoach-authors"}
    # real runs at the paper's sizes, as a grid worker trains them (one torch thread, no evaluations)
    one_torch_thread()
    steps: dict[str, int] = {}
    seconds = 0.0
    for agent in ("ppmp", "ddpg"):
        result = train(RunConfig("Pendulum-v1", agent, episodes=2, eval_every=0, checkpoint=False,
                                 agent_overrides=BENCH_OVERRIDES.get(agent, {})).resolve())
        steps[agent] = result.records[-1].env_steps
        seconds += result.records[-1].wall_seconds
    estimate = estimated_seconds(steps, workers=1)
    assert 0.5 < estimate / seconds < 2.0, (estimate, seconds, steps)


def test_an_added_agents_rate_keeps_the_others_and_says_where_it_was_measured(tmp_path):
    from harness.rates import MEASURED_RATES_FILE
    from studies.bench.measure_rates import main

    out = tmp_path / "rates.json"
    before = json.loads(MEASURED_RATES_FILE.read_text())
    out.write_text(json.dumps({**before, "steps_per_s": {**before["steps_per_s"], "dcoach": -1.0}}))
    assert main(["--agents", "dcoach", "--envs", "Pendulum-v1", "--steps", "200", "--workers", "1", "--add",
                 "--out", str(out)]) == 0
    after = json.loads(out.read_text())
    assert after["steps_per_s"]["dcoach"] > 0  # measured again: the stale -1 is replaced
    assert {a: r for a, r in after["steps_per_s"].items() if a != "dcoach"} == \
        {a: r for a, r in before["steps_per_s"].items() if a != "dcoach"}
    assert (after["commit"], after["command"]) == (before["commit"], before["command"])  # the others' provenance
    assert set(after["added"]) == set(before.get("added", {})) | {"dcoach"}
    assert "--add" in after["added"]["dcoach"]["command"]
    assert after["per_env"]["dcoach"].keys() == {"Pendulum-v1"}
