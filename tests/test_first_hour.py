"""A new user's mistakes and first commands: each message says what happened and what to do, with exit 2.

README "Quickstart"; the quickstart itself runs in tests/test_quickstart.py.
"""

from __future__ import annotations

import json
import re
import signal
import statistics
import subprocess
import sys
import time

import pytest

from tests.conftest import ROOT, run_cli, run_main

GRID = "agents: [ddpg]\nenvs: [Pendulum-v1]\nerror_rates: [0.0]\nseeds: [0, 1, 2]\nepisodes: 2\n" \
       "max_episode_steps: 20\noverrides: {ddpg: {hidden: [16, 16], batch_size: 8, learning_starts: 8}}\n"


def test_a_teacher_flag_for_an_agent_without_a_teacher_is_refused_not_dropped():
    res = run_main("run", "--agent", "ddpg", "--env", "Pendulum-v1", "--error-rate", "0.2")
    assert res.returncode == 2
    said = res.stderr.strip()
    assert said.startswith("ppmp run: error: --error-rate: ddpg takes no feedback, so its runs have no teacher; "
                           "drop --error-rate (agents that learn from a teacher: ppmp, pmp, ")
    assert "dcoach" in said and "ddpg" not in said.split("teacher: ")[-1]  # plugins' (ppmp-td3) too


def test_a_stray_argument_is_the_subcommands_error_with_the_fix_for_set():
    res = run_main("run", "--agent", "ppmp", "--env", "Pendulum-v1", "--set", "lr_actor", "1e-4")
    assert res.returncode == 2
    assert res.stderr.strip() == ("ppmp run: error: unrecognized arguments: 1e-4; --set takes KEY=VALUE as one "
                                  "argument: --set lr_actor=1e-4 (see ppmp run --help)")
    other = run_main("grid", "g.yaml", "--bogus")
    assert other.returncode == 2 and other.stderr.startswith("ppmp grid: error: unrecognized arguments: --bogus")


@pytest.mark.parametrize("uri, expected", [("/some/plain/path", "sqlite:////some/plain/path/mlflow.db"),
                                           ("file:///tmp/store.db", "sqlite:////tmp/store.db")])
def test_a_plain_path_as_tracking_uri_names_the_sqlite_uri_to_use(uri, expected):
    res = run_main("run", "--agent", "ddpg", "--env", "Pendulum-v1", "--tracking-uri", uri)
    assert res.returncode == 2
    assert res.stderr.strip() == (f"ppmp run: error: tracking URI {uri!r} is a plain path, which MLflow's file "
                                  f"store no longer takes; expected a SQLite store, {expected} (or a server's "
                                  "http:// URL)")


def test_a_key_typo_is_named_first_and_v_lists_every_problem(tmp_path):
    grid = tmp_path / "g.yaml"
    grid.write_text(GRID.replace("error_rates:", "error_rate:"))
    res = run_main("grid", str(grid), "--dry-run", "--tracking-uri", f"sqlite:///{tmp_path / 'm.db'}")
    assert res.returncode == 2
    assert res.stderr.strip() == (f"ppmp grid: error: {grid}: error_rate: unknown key; did you mean error_rates? "
                                  "(and 1 more problem; ppmp -v lists them)")
    verbose = run_main("-v", "grid", str(grid), "--dry-run", "--tracking-uri", f"sqlite:///{tmp_path / 'm.db'}")
    assert verbose.returncode == 2 and "Traceback" not in verbose.stderr
    problems = [ln for ln in verbose.stderr.splitlines() if ln.startswith(("ppmp ", "  - "))]  # not -v's log lines
    assert problems == [f"ppmp grid: error: {grid}: error_rate: unknown key; did you mean error_rates? "
                        "(and 1 more problem)",  # -v given: no word of -v
                        "  - error_rates: missing; expected a list of error rates in [0, 1]"]


def test_a_tiny_grid_estimates_its_time_in_seconds_not_zero_hours(tmp_path):
    grid = tmp_path / "g.yaml"
    grid.write_text(GRID)
    res = run_main("grid", str(grid), "--dry-run", "--tracking-uri", f"sqlite:///{tmp_path / 'm.db'}")
    assert res.returncode == 0, res.stderr
    line = next(ln for ln in res.stdout.splitlines() if ln.startswith("estimated at most"))
    assert line.split(" with ")[0].endswith(" s") and "0.0 h" not in res.stdout


def test_a_missing_store_says_how_to_make_one_whatever_was_passed(tmp_path):
    res = run_main("ui", "--tracking-uri", f"sqlite:///{tmp_path / 'none.db'}")
    assert res.returncode == 2
    assert "or pass --tracking-uri" not in res.stderr
    assert res.stderr.strip().endswith("make one with `ppmp run ...` (or `make run`) first, or name an existing "
                                       "store with --tracking-uri")


def test_ctrl_c_on_a_grid_says_what_finished_what_was_killed_and_how_to_resume(tmp_path, new_store):
    grid = tmp_path / "g.yaml"
    grid.write_text(GRID.replace("episodes: 2", "episodes: 60"))
    store = new_store(tmp_path / "m.db")
    cmd = [sys.executable, "-m", "ppmp.cli", "grid", str(grid), "-j", "1", "--tracking-uri", store]
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    lines = []
    for line in proc.stderr:  # the first cell done, the second running: then Ctrl-C
        lines.append(line)
        if line.startswith("done"):
            proc.send_signal(signal.SIGINT)
            break
    rest = proc.communicate(timeout=120)[1]
    assert proc.returncode == 130, "".join(lines) + rest
    last = rest.strip().splitlines()[-1]
    said = re.fullmatch(r"ppmp grid: error: interrupted: (\d+) cells finished in this run, (\d+) killed \(they "
                        r"run again\), (\d+) of 3 done in all; resume with: ppmp (.*)", last)
    assert said, last
    finished, killed, done = map(int, said.groups()[:3])
    assert finished >= 1 and done == finished and finished + killed <= 3
    assert said.group(4) == f"grid {grid} -j 1 --tracking-uri {store}"


def test_ppmp_play_replays_a_run_of_an_agent_that_only_the_grids_imports_register(tmp_path, new_store):
    grid = tmp_path / "g.yaml"
    grid.write_text("agents: [ddpg-tiny]\nenvs: [Pendulum-v1]\nerror_rates: [0.0]\nseeds: [0]\nepisodes: 2\n"
                    "max_episode_steps: 20\nimports: [tests.custom_agent]\n")
    store = new_store(tmp_path / "m.db")
    res = run_main("grid", str(grid), "-j", "1", "--tracking-uri", store)
    assert res.returncode == 0, res.stderr
    from mlflow import MlflowClient

    client = MlflowClient(store)
    exp = client.get_experiment_by_name("g")
    run = next(r for r in client.search_runs([exp.experiment_id]) if r.data.tags.get("agent") == "ddpg-tiny")
    assert run.data.tags["ppmp.imports"] == "tests.custom_agent"
    res = run_cli("play", run.info.run_id, "--episodes", "1", "--tracking-uri", store)
    assert res.returncode == 0, res.stderr
    assert f"played ddpg-tiny on Pendulum-v1 from run {run.info.run_id}'s checkpoint.pt" in res.stderr


@pytest.mark.parametrize("argv", [["--help"], ["run", "--help"]], ids=["ppmp", "run"])
def test_help_imports_no_heavy_library_and_starts_fast(argv):
    probe = ("import sys, contextlib, io\nfrom ppmp.cli import main\n"
             "with contextlib.redirect_stdout(io.StringIO()):\n"
             f"    try:\n        main({argv!r})\n    except SystemExit:\n        pass\n"
             "import json; print(json.dumps(sorted(m for m in ('torch', 'mlflow', 'pandas', 'gymnasium', 'ray')"
             " if m in sys.modules)))")
    res = subprocess.run([sys.executable, "-c", probe], cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert json.loads(res.stdout.strip().splitlines()[-1]) == [], res.stderr
    times = []
    for _ in range(3):
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-m", "ppmp.cli", *argv], cwd=ROOT, capture_output=True, timeout=60,
                       check=True)
        times.append(time.perf_counter() - t0)
    # medians measured here (docs/guide/cli.md, "Start-up time"): well under 0.3 s idle; 1.5-2 s when the subcommand's
    # imports (torch, MLflow, gymnasium) loaded before argparse. The bound is generous for a busy CI machine.
    assert statistics.median(times) < 1.0, times


def test_ppmp_version_is_the_distributions():
    from importlib import metadata

    res = run_main("--version")
    assert res.returncode == 0 and res.stdout.strip() == f"ppmp {metadata.version('ppmp-harness')}"
