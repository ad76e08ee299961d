"""``ppmp bench --json`` writes the throughput figures in a stable shape (no timing asserted)."""

from __future__ import annotations

import json

from tests.conftest import run_cli


def test_bench_json_shape(tmp_path):
    out = tmp_path / "bench.json"
    proc = run_cli("bench", "--agents", "ddpg", "dcoach", "--steps", "60", "--warmup", "40", "--json", str(out),
                   timeout=300)
    assert proc.returncode == 0, proc.stderr
    data = json.loads(out.read_text())
    rows = data["results"]
    assert [(r["agent"], r["env"]) for r in rows] == [("ddpg", "Pendulum-v1"), ("dcoach", "Pendulum-v1")]
    for r in rows:
        assert set(r) == {"agent", "env", "loop_steps_per_s", "update_limit_per_s", "ratio", "steps"}
        assert r["loop_steps_per_s"] > 0 and r["steps"] >= 60
    ddpg, dcoach = rows
    assert ddpg["update_limit_per_s"] > 0
    assert abs(ddpg["ratio"] - ddpg["loop_steps_per_s"] / ddpg["update_limit_per_s"]) < 1e-9
    assert dcoach["update_limit_per_s"] is None and dcoach["ratio"] is None  # learns only on corrections
    sb3 = data["sb3_ddpg"]
    assert sb3["env"] == "Pendulum-v1" and sb3["steps_per_s"] > 0 and sb3["ppmp_over_sb3"] is None  # no ppmp row


def test_bench_rejects_unknown_agent_in_one_line():
    proc = run_cli("bench", "--agents", "nope", timeout=60)
    assert proc.returncode == 2 and len(proc.stderr.strip().splitlines()) == 1
    assert "unknown agent 'nope'" in proc.stderr
