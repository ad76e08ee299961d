"""Overrides from the command line and env options: ``ppmp grid --set``, per-(agent, env) overrides,
``env_kwargs``, ``max_episode_steps`` through gymnasium.make, ``module:id`` env ids. Real gymnasium, real
MLflow stores in tmp_path, the real CLI in a subprocess where the process boundary matters."""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import yaml
from mlflow.tracking import MlflowClient

from harness.config import RunConfig
from harness.envs import make_env
from harness.grid.spec import GridError, load_grid
from harness.loop import Run, train
from harness.teachers.factory import TeacherConfig
from tests.conftest import TINY, run_cli, run_main

GRID = {
    "agents": ["ppmp", "ddpg"], "envs": ["Pendulum-v1"], "error_rates": [0.0], "seeds": [0, 1], "episodes": 3,
    "max_episode_steps": 20, "eval_every": 0, "checkpoint": False,
    "overrides": {"ppmp": dict(TINY), "ddpg": dict(TINY)},
}
SETS = ["seeds=[0,1,2]", "episodes.Pendulum-v1=50", "overrides.ppmp.n_q=2000"]


def write(path: Path, data: dict) -> Path:
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def edited() -> dict:
    """GRID as a user would edit it to say what SETS say."""
    return {**GRID, "seeds": [0, 1, 2], "episodes": {"Pendulum-v1": 50},
            "overrides": {**GRID["overrides"], "ppmp": {**TINY, "n_q": 2000}}}


def cells(grid) -> list[tuple[str, RunConfig]]:
    return [(c.key, c.config) for c in grid.cells]


def test_set_gives_the_cells_of_the_edited_file(tmp_path):
    by_set = load_grid(write(tmp_path / "g.yaml", GRID), SETS)
    by_edit = load_grid(write(tmp_path / "edited.yaml", edited()))
    assert cells(by_set) == cells(by_edit)
    assert len(by_set.cells) == 6 and {c.config.episodes for c in by_set.cells} == {50}
    assert {c.config.agent_overrides.get("n_q") for c in by_set.cells} == {2000, None}  # ppmp's only
    # what the parent run logs as grid.yaml is a grid file that gives the same cells again
    again = tmp_path / "again.yaml"
    again.write_text(by_set.text)
    assert cells(load_grid(again)) == cells(by_edit)
    assert by_set.text.startswith(f"# {tmp_path / 'g.yaml'} with --set seeds=[0,1,2] ")


def test_set_on_the_command_line_plans_the_edited_files_cells(tmp_path, new_store):
    store = ["--tracking-uri", new_store(tmp_path / "mlflow.db")]
    write(tmp_path / "g.yaml", GRID)
    by_set = run_main("grid", str(tmp_path / "g.yaml"), "--dry-run", *[a for s in SETS for a in ("--set", s)],
                      *store)
    (tmp_path / "g2").mkdir()
    write(tmp_path / "g2" / "g.yaml", edited())
    by_edit = run_main("grid", str(tmp_path / "g2" / "g.yaml"), "--dry-run", *store)
    assert by_set.returncode == by_edit.returncode == 0, by_set.stderr + by_edit.stderr

    def new_keys(out: str) -> list[str]:
        return [ln.split()[-1] for ln in out.splitlines()[1:] if ln.split()[1:2] == ["new"]]

    assert new_keys(by_set.stdout) == new_keys(by_edit.stdout) and len(new_keys(by_set.stdout)) == 6


@pytest.mark.parametrize("item, message", [
    ("seeds=[0,-1]", "g.yaml: seeds[1]: expected an integer >= 0, got -1"),
    ("seeds", "g.yaml: --set expects KEY.PATH=VALUE (e.g. seeds=[0,1,2]), got 'seeds'"),
    ("=3", "g.yaml: --set expects KEY.PATH=VALUE"),
    ("seeds=[0,", "g.yaml: --set seeds: '[0,' is not a YAML value"),
    ("seeds.x=1", "g.yaml: --set seeds.x=1: seeds is [0, 1], not a mapping; expected a path into mappings"),
    ("overrides.ppmp.n_qq=3", "g.yaml: overrides.ppmp: unknown ppmp config field(s) n_qq"),
    ("overrides.ppmp.n_q=many", "g.yaml: overrides.ppmp.n_q: expected an integer, got 'many'"),
    ("episodes.Foo-v0=5", "g.yaml: episodes.Foo-v0: not one of the grid's envs"),
    ("eval_evry=2", "g.yaml: eval_evry: unknown key; did you mean eval_every?"),
    ('overrides."Pendulum-v1.max_episode_steps=5', "g.yaml: --set overrides.\"Pendulum-v1.max_episode_steps=5: "
                                                   "unclosed quote"),
])
def test_a_bad_set_is_one_line_naming_the_key_path(tmp_path, item, message):
    path = write(tmp_path / "g.yaml", GRID)
    with pytest.raises(GridError) as err:
        load_grid(path, [item])
    assert str(err.value).startswith(f"{tmp_path}/{message}"), str(err.value)
    assert "\n" not in str(err.value)


def test_a_bad_set_on_the_command_line_is_one_line_exit_2_and_stores_nothing(tmp_path):
    proc = run_main("grid", str(write(tmp_path / "g.yaml", GRID)), "--set", "seeds=[a]",
                   "--tracking-uri", f"sqlite:///{tmp_path / 'mlflow.db'}")
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 2 and len(lines) == 1, proc.stderr
    assert lines[0].endswith("g.yaml: seeds[0]: expected an integer >= 0, got 'a'")
    assert not (tmp_path / "mlflow.db").exists()


def test_quoted_and_dotted_keys_reach_env_overrides(tmp_path):
    path = write(tmp_path / "g.yaml", {**GRID, "envs": ["tests.custom_env:ShortPendulum-v0"], "agents": ["ddpg"]})
    grid = load_grid(path, ['overrides."tests.custom_env:ShortPendulum-v0".eval_every=2'])
    assert {c.config.eval_every for c in grid.cells} == {2}
    # an existing dotted key is matched whole, without quotes
    grid = load_grid(path, ['overrides."tests.custom_env:ShortPendulum-v0".eval_every=2',
                            "overrides.tests.custom_env:ShortPendulum-v0.eval_episodes=4"])
    assert {(c.config.eval_every, c.config.eval_episodes) for c in grid.cells} == {(2, 4)}


# -- per-(agent, env) overrides -------------------------------------------------------------------

TWO_ENVS = {**GRID, "envs": ["Pendulum-v1", "MountainCarContinuous-v0"], "seeds": [0],
            "overrides": {"ppmp": {**TINY, "n_q": 2000, "MountainCarContinuous-v0": {"n_p": 100, "n_q": 50}},
                          "ddpg": dict(TINY)}}


def test_agent_overrides_per_env_apply_to_that_envs_cells_over_the_agents_own(tmp_path):
    grid = load_grid(write(tmp_path / "g.yaml", TWO_ENVS))
    over = {(c.config.agent, c.config.env_id): c.config.agent_overrides for c in grid.cells}
    assert over[("ppmp", "Pendulum-v1")] == {**TINY, "n_q": 2000}
    assert over[("ppmp", "MountainCarContinuous-v0")] == {**TINY, "n_q": 50, "n_p": 100}
    assert over[("ddpg", "MountainCarContinuous-v0")] == TINY
    # the same cells as a grid per env with the fields written out
    for env_id, fields in (("Pendulum-v1", {"n_q": 2000}), ("MountainCarContinuous-v0", {"n_q": 50, "n_p": 100})):
        single = load_grid(write(tmp_path / f"{env_id}.yaml", {**TWO_ENVS, "envs": [env_id], "overrides": {
            "ppmp": {**TINY, **fields}, "ddpg": dict(TINY)}}))
        assert cells(single) == [kc for kc in cells(grid) if kc[1].env_id == env_id]


@pytest.mark.parametrize("ppmp, message", [
    ({"NoSuchEnv-v9": {"n_p": 1}}, "overrides.ppmp.NoSuchEnv-v9: not a field of ppmp's config or an env id"),
    ({"Pendulum-v1": {"n_pp": 1}}, "overrides.ppmp.Pendulum-v1: unknown ppmp config field(s) n_pp"),
    ({"Pendulum-v1": {"n_p": "x"}}, "overrides.ppmp.Pendulum-v1.n_p: expected an integer, got 'x'"),
    ({"CartPole-v1": {"n_p": 1}}, "overrides.ppmp.CartPole-v1: not a field of ppmp's config or an env id"),
])
def test_bad_per_env_agent_overrides_are_one_line(tmp_path, ppmp, message):
    with pytest.raises(GridError) as err:
        load_grid(write(tmp_path / "g.yaml", {**GRID, "overrides": {"ppmp": ppmp}}))
    assert message in str(err.value) and "\n" not in str(err.value)


# -- env_kwargs and max_episode_steps -------------------------------------------------------------


def test_env_kwargs_reach_gymnasium_make_and_the_cell_key_only_when_set(tmp_path):
    plain = load_grid(write(tmp_path / "plain.yaml", {**GRID, "agents": ["ddpg"]}))
    heavy = load_grid(write(tmp_path / "heavy.yaml", {**GRID, "agents": ["ddpg"],
                                                      "overrides": {"Pendulum-v1": {"env_kwargs": {"g": 25.0}}}}))
    assert {c.config.env_kwargs["g"] for c in heavy.cells} == {25.0}
    assert not {c.key for c in plain.cells} & {c.key for c in heavy.cells}
    # without env_kwargs a cell keeps the key it had before the field existed (stored grids are not rerun)
    before = RunConfig("Pendulum-v1", "ppmp", seed=3, episodes=30, max_episode_steps=50,
                       teacher=TeacherConfig(kind="oracle", error_rate=0.2))
    assert before.cell_key() == "01b755d72cba3fe9"  # computed by the code before env_kwargs
    run = Run(heavy.cells[0].run)
    try:
        assert run.env.unwrapped.g == run.eval_env.unwrapped.g == 25.0
    finally:
        run.close()
    # gravity changes the dynamics: the same seed and actions give other returns
    returns = [train(c.run).train_returns for c in (plain.cells[0], heavy.cells[0])]
    assert returns[0] != returns[1]


def test_bad_env_kwargs_are_one_line(tmp_path):
    with pytest.raises(GridError) as err:
        load_grid(write(tmp_path / "g.yaml", {**GRID, "overrides": {"Pendulum-v1": {"env_kwargs": {"gg": 1}}}}))
    assert "g.yaml: overrides.Pendulum-v1.env_kwargs: cannot make env 'Pendulum-v1' with env_kwargs {'gg': 1}: " \
           "PendulumEnv.__init__() got an unexpected keyword argument 'gg'" in str(err.value)
    with pytest.raises(GridError, match=r"overrides.Pendulum-v1.env_kwargs: expected a mapping, got 3"):
        load_grid(write(tmp_path / "g.yaml", {**GRID, "overrides": {"Pendulum-v1": {"env_kwargs": 3}}}))


def test_max_episode_steps_lengthens_episodes_as_well_as_shortening_them():
    lengths = {}
    for limit in (20, 350, None):
        config = RunConfig("Pendulum-v1", "ddpg", episodes=2, eval_every=1, eval_episodes=1,
                           max_episode_steps=limit, agent_overrides=dict(TINY))
        lengths[limit] = [r.steps for r in train(config.resolve()).records]
    assert lengths == {20: [20, 20], 350: [350, 350], None: [200, 200]}  # None: Pendulum's own 200


def test_a_shortened_episode_is_the_one_the_old_cut_gave():
    """The time limit is now gymnasium's TimeLimit, where the loop used to cut the env's own 200-step episode:
    the same states, rewards and truncation step, so stored cells' results stand."""
    actions = np.random.default_rng(0).uniform(-2, 2, size=(30, 1)).astype(np.float32)
    new, old = make_env("Pendulum-v1", max_episode_steps=20), gym.make("Pendulum-v1")
    for episode in range(2):
        a, b = new.reset(seed=episode)[0], old.reset(seed=episode)[0]
        np.testing.assert_array_equal(a, b)
        for k, action in enumerate(actions, 1):
            oa, ra, ta, tra, _ = new.step(action)
            ob, rb, tb, trb, _ = old.step(action)
            np.testing.assert_array_equal(oa, ob)
            assert (ra, ta) == (rb, tb)
            cut = trb or k >= 20  # the old loop's rule
            assert tra == cut
            if cut:
                break
        assert k == 20


# -- module:id env ids ----------------------------------------------------------------------------


def test_run_with_a_module_env_id_imports_the_module(tmp_path, new_store):
    store = new_store(tmp_path / "mlflow.db")
    proc = run_cli("run", "--agent", "ddpg", "--env", "tests.custom_env:ShortPendulum-v0", "--episodes", "2",
                   "--eval-every", "0", "--set", "hidden=[8, 8]", "--json", "--tracking-uri", store)
    assert proc.returncode == 0, proc.stderr
    run = MlflowClient(store).get_run(yaml.safe_load(proc.stdout.splitlines()[-1])["run_id"])
    assert run.data.tags["env"] == "tests.custom_env:ShortPendulum-v0"
    assert MlflowClient(store).get_metric_history(run.info.run_id, "episode/length")[0].value == 30  # its limit


def test_a_grid_with_a_module_env_id_runs_in_worker_processes(tmp_path, new_store):
    store = new_store(tmp_path / "mlflow.db")
    grid = write(tmp_path / "g.yaml", {**GRID, "agents": ["ddpg"], "envs": ["tests.custom_env:ShortPendulum-v0"],
                                       "max_episode_steps": 40})
    proc = run_cli("grid", str(grid), "-j", "2", "--tracking-uri", store)
    assert proc.returncode == 0, proc.stderr
    client = MlflowClient(store)
    runs = client.search_runs([client.get_experiment_by_name("g").experiment_id], "tags.cell_key LIKE '%'")
    assert len(runs) == 2 and {r.info.status for r in runs} == {"FINISHED"}
    # max_episode_steps replaces the registered 30-step limit: longer episodes
    assert {m.value for r in runs for m in client.get_metric_history(r.info.run_id, "episode/length")} == {40}


@pytest.mark.parametrize("env_id, message", [
    ("no_such_module_x:Foo-v0", "ppmp run: error: env 'no_such_module_x:Foo-v0': cannot import module "
                                "'no_such_module_x' (ModuleNotFoundError: No module named 'no_such_module_x'); "
                                "expected a module on the Python path (PYTHONPATH) that registers 'Foo-v0'"),
    ("tests.custom_env:Nope-v0", "ppmp run: error: unknown env 'Nope-v0' (module 'tests.custom_env' did not "
                                 "register it); supported: Pendulum-v1"),
])
def test_a_missing_module_or_id_is_one_line(tmp_path, env_id, message):
    proc = run_main("run", "--agent", "ddpg", "--env", env_id, "--tracking-uri", f"sqlite:///{tmp_path / 'm.db'}")
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 2 and len(lines) == 1 and lines[0].startswith(message), proc.stderr
