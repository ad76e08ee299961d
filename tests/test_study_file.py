"""Study files: the StudyFile schema and its one-line errors, the search space as Optuna distributions,
the fingerprint that existing study storages compare, and registry.coerce_field (the one config value check).

No trial trains here: a real Optuna SQLite storage in tmp_path, real agents built by the validation.
"""

from __future__ import annotations

import json
from pathlib import Path

import optuna
import pytest
import yaml
from optuna.distributions import CategoricalDistribution, FloatDistribution, IntDistribution

from agents.ppmp import PPMPConfig
from agents.registry import coerce_field, resolve_config
from harness.config import RunConfig
from harness.grid.spec import parse_grid
from harness.study.config import StudyConfigError, load_config, suggest
from harness.study.storage import CONFIG_ATTR, StudyLock, open_storage, open_study
from harness.teachers.factory import TeacherConfig
from ppmp.cli import main as ppmp
from tests.conftest import ROOT, TINY


def write(path: Path, space=None, study=None, run=None) -> Path:
    body = {
        "study": {"name": "t", "sampler": "grid", "seeds": 1, "pruner": "none", **(study or {})},
        "run": {"env": "Pendulum-v1", "agent": "ppmp", "budget_steps": 40, "max_episode_steps": 20,
                "overrides": dict(TINY), **(run or {})},
        "search_space": {"n_q": [30, 60]} if space is None else space,
    }
    path.write_text(yaml.safe_dump(body, sort_keys=False))
    return path


# -- malformed files -----------------------------------------------------------------------------

TPE = {"sampler": "tpe"}


@pytest.mark.parametrize("space, study, run, message", [
    (None, None, {"teacher": {"error_rate": "x"}}, "run.teacher.error_rate: expected a number in [0, 1], got 'x'"),
    (None, None, {"teacher": {"error_rate": 1.5}}, "run.teacher.error_rate: expected a number in [0, 1], got 1.5"),
    (None, None, {"teacher": {"kind": "human"}},
     "run.teacher.kind: expected 'oracle', 'partial', 'none', 'policy', a registered teacher or module:factory "
     "(a person teaches with ppmp teach), got 'human'"),
    (None, None, {"teacher": {"kind": "wizard"}}, "run.teacher: unknown teacher 'wizard'; expected one of: oracle"),
    (None, None, {"teacher": {"kind": "partial"}}, "run.teacher: no partial oracle for 'Pendulum-v1'"),
    (None, None, {"teacher": {"model": {"delay": -1}}}, "run.teacher.model.delay: expected 0 <= k_min"),
    (None, None, {"teacher": {"noise": 0.1}}, "run.teacher.noise: unknown key; expected one of: kind, error_rate,"),
    (None, None, {"overrides": {"lr_actor": "fast"}}, "run.overrides.lr_actor: expected a number, got 'fast'"),
    (None, None, {"overrides": {"n_q": 40}}, "run.overrides.n_q: also searched (search_space.n_q)"),
    (None, None, {"agent": "ppmq"}, "run.agent: unknown agent 'ppmq'"),
    (None, None, {"budget_steps": 0}, "run.budget_steps: expected a positive integer, got 0"),
    (None, {"seeds": [1, 1]}, None, "study.seeds: expected a positive count of seeds or a non-empty list of distinct"),
    (None, {"pruner": "hyperband"}, None, "study.pruner: expected 'median' or 'none', got 'hyperband'"),
    ({"n_q": {"low": 0, "high": 10, "log": True}}, TPE, None,
     "search_space.n_q: optuna's IntDistribution(low=0, high=10, log=True, step=1) refuses it: `low >= 1` must hold"),
    ({"lr_actor": {"low": 1e-4, "high": 1e-2, "log": True, "step": 1e-4}}, TPE, None,
     "search_space.lr_actor: optuna's FloatDistribution(low=0.0001, high=0.01, log=True, step=0.0001) refuses it: "
     "The parameter `step` is not supported when `log` is true"),
    ({"n_q": {"low": 0, "high": 10, "step": 3}}, TPE, None,
     "search_space.n_q: optuna's IntDistribution(low=0, high=10, log=False, step=3) refuses it: The distribution "
     "is specified by [0, 10] and step=3, but the range is not divisible by `step`"),
    ({"n_q": {"values": [30, 60], "low": 40}}, None, None,
     "search_space.n_q.values: [30] outside [low, high] = [40, 60]"),
    ({"c_s": [1, 1.0]}, None, None, "search_space.c_s.values: 1.0 is listed twice"),
    ({"n_q": {"low": 10.5, "high": 20}}, TPE, None, "search_space.n_q.low: expected an integer, got 10.5"),
    ({"use_predictor": [True, 1]}, None, None, "search_space.use_predictor.values[1]: expected true or false, got 1"),
    ({"use_predictor": {"values": [True, False], "log": False}}, None, None,
     "search_space.use_predictor: a categorical takes values only; expected no log"),
    ({"n_q": {"type": "categorical"}}, None, None, "search_space.n_q: a categorical needs its choices"),
    ({"n_q": {"high": 10}}, TPE, None, "search_space.n_q: no range; expected low and high (or values)"),
    ({"n_q": 5}, None, None, "search_space.n_q: expected a mapping, got 5"),
    ({}, None, None, "search_space: empty; expected at least one agent config field"),
])
def test_a_malformed_study_file_is_one_line_at_its_key_path(tmp_path, monkeypatch, capsys, space, study, run,
                                                              message):
    monkeypatch.chdir(tmp_path)  # the default stores (./optuna.db, ./mlflow.db) must not appear
    path = write(tmp_path / "s.yaml", space, study, run)
    status = ppmp(["study", str(path)])
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert status == 2 and len(lines) == 1, err
    assert lines[0].startswith(f"ppmp study: error: {path}: {message}"), lines[0]
    assert not (tmp_path / "optuna.db").exists() and not (tmp_path / "mlflow.db").exists()


@pytest.mark.parametrize("text, message", [
    ("study: {name: t}\n", "search_space: missing; expected a mapping from agent config field"),
    ("search_space: {n_q: [30]}\ncolour: red\n", "colour: unknown key; expected one of: study, run, search_space"),
    ("- 1\n", "expected a mapping with the keys search_space, got a list"),
    ("search_space: {n_q: [30, 60\n", "not valid YAML (line 2, column 1)"),
    ("study:\nrun:\nsearch_space: {n_q: [30, 60]}\nstudy: {trials: 0}\n", "study.trials: expected a positive integer"),
])
def test_a_study_file_that_is_not_a_study_is_one_line(tmp_path, text, message):
    path = tmp_path / "s.yaml"
    path.write_text(text)
    with pytest.raises(StudyConfigError) as err:
        load_config(path)
    assert str(err.value).startswith(f"{path}: {message}") and "\n" not in str(err.value), str(err.value)
    with pytest.raises(StudyConfigError, match=r"no such study file"):
        load_config(tmp_path / "none.yaml")


def test_a_study_teacher_has_every_teacher_config_field_and_keeps_its_defaults():
    import dataclasses

    from harness.schema import TeacherSpec

    assert list(TeacherSpec.model_fields) == [f.name for f in dataclasses.fields(TeacherConfig)]
    assert TeacherSpec().to_config() == TeacherConfig()
    assert TeacherSpec(error_rate=0, amount=1).to_config() == TeacherConfig(error_rate=0.0, amount=1.0)


# -- the search space as Optuna distributions ------------------------------------------------------


def test_the_shipped_study_is_searched_over_optuna_int_distributions_with_its_grid_points():
    config = load_config(ROOT / "studies" / "sensitivity.yaml")
    assert config.space == {"n_q": IntDistribution(1000, 4000), "n_p": IntDistribution(500, 3000)}
    assert config.grid_values == {"n_q": [1000, 2500, 4000], "n_p": [500, 1500, 3000]}
    assert config.log_params == set() and config.discrete_params == {"n_q", "n_p"}


def test_every_kind_of_dimension_becomes_its_distribution_and_trials_draw_from_it(tmp_path):
    space = {"n_q": {"low": 100, "high": 1000, "step": 30}, "predictor_sigma": {"low": 0.01, "high": 0.1, "log": True},
             "c_s": {"low": 1, "high": 2, "step": 0.25}, "use_predictor": [True, False],
             "n_p": {"type": "categorical", "values": [10, 20]}, "offset_mode": ["paper", "diagonal"]}
    config = load_config(write(tmp_path / "s.yaml", space, {"sampler": "random", "trials": 3}))
    assert config.space == {
        "n_q": IntDistribution(100, 1000, step=30), "predictor_sigma": FloatDistribution(0.01, 0.1, log=True),
        "c_s": FloatDistribution(1.0, 2.0, step=0.25), "use_predictor": CategoricalDistribution([True, False]),
        "n_p": CategoricalDistribution([10, 20]), "offset_mode": CategoricalDistribution(["paper", "diagonal"])}
    assert config.log_params == {"predictor_sigma"}
    assert config.discrete_params == {"use_predictor", "n_p", "offset_mode"}
    study = optuna.create_study(storage=f"sqlite:///{tmp_path / 'optuna.db'}", study_name="t",
                                sampler=optuna.samplers.RandomSampler(seed=3))
    for _ in range(5):
        trial = study.ask()
        params = {name: suggest(trial, name, dist) for name, dist in config.space.items()}
        assert all(config.space[name]._contains(config.space[name].to_internal_repr(v)) for name, v in params.items())
        study.tell(trial, 0.0)
    stored = study.trials[-1]  # read back from the storage: the distributions as built, unchanged
    assert stored.distributions == config.space
    assert stored.params["n_q"] % 30 == 100 % 30 and isinstance(stored.params["c_s"], float)


def test_set_edits_a_study_file_at_its_key_paths_and_values_read_as_yaml_1_2(tmp_path, capsys):
    path = write(tmp_path / "s.yaml")
    config = load_config(path, ["search_space.n_q=[30, 90]", "run.teacher.error_rate=0.1",
                                  "run.overrides.lr_actor=1e-4", "study.seeds=[3, 4]"], trials=1)
    assert config.grid_values == {"n_q": [30, 90]} and config.seeds == (3, 4) and config.trial_cap == 1
    assert config.teacher == TeacherConfig(error_rate=0.1) and config.overrides["lr_actor"] == 1e-4
    path.write_text(path.read_text().replace("search_space:", "search_space:\n  lr_critic: [1e-4, 1e-3]\n", 1))
    assert load_config(path).grid_values["lr_critic"] == [1e-4, 1e-3]  # YAML 1.1 read "1e-4" as a string
    status = ppmp(["study", str(path), "--set", "run.teacher.error_rate=2", "--report-only"])
    err = capsys.readouterr().err.strip().splitlines()
    assert status == 2 and err == [f"ppmp study: error: {path}: run.teacher.error_rate: expected a number in "
                                   "[0, 1], got 2"]
    status = ppmp(["study", str(path), "--set", "run.budget_steps.x=2"])
    err = capsys.readouterr().err.strip().splitlines()
    assert status == 2 and len(err) == 1 and f"{path}: --set run.budget_steps.x=2: run.budget_steps is 40, " \
        "not a mapping" in err[0]


# -- the fingerprint -------------------------------------------------------------------------------

#: ``json.dumps(load_config(FILE).fingerprint())`` as the code before this schema (commit 9cad7e3, with
#: ParamSpec and parse_param) gave it, computed once and pasted here: a study storage stores it and refuses
#: to resume on any difference.
FINGERPRINTS = {
    "sensitivity.yaml": '{"env": "Pendulum-v1", "agent": "ppmp", "budget_steps": 6000, "max_episode_steps": null, '
    '"seeds": [0, 1], "overrides": {}, "sampler": "grid", "teacher": null, "space": [{"name": "n_q", "type": "int", '
    '"low": 1000, "high": 4000, "log": false, "step": null, "values": [1000, 2500, 4000]}, {"name": "n_p", "type": '
    '"int", "low": 500, "high": 3000, "log": false, "step": null, "values": [500, 1500, 3000]}]}',
    "sensitivity-paper.yaml": '{"env": "Pendulum-v1", "agent": "ppmp", "budget_steps": 15000, "max_episode_steps": '
    'null, "seeds": [0, 1, 2, 3, 4, 5, 6, 7, 8, 9], "overrides": {}, "sampler": "grid", "teacher": null, "space": '
    '[{"name": "n_q", "type": "int", "low": 1000, "high": 8000, "log": false, "step": null, "values": [1000, 2000, '
    '4000, 6000, 8000]}, {"name": "n_p", "type": "int", "low": 500, "high": 4500, "log": false, "step": null, '
    '"values": [500, 1000, 1500, 3000, 4500]}]}',
}

#: A file with every kind of dimension, a teacher and overrides; its fingerprint from commit 9cad7e3 too.
RICH = """\
study: {name: rich, sampler: tpe, trials: 5, seeds: [3, 5], pruner: none}
run:
  env: Pendulum-v1
  agent: ppmp
  budget_steps: 400
  max_episode_steps: 50
  overrides: {lr_critic: 0.001, hidden: [16, 16]}
  teacher: {error_rate: 0.1, resolution: 0.2}
search_space:
  n_q: {low: 100, high: 1000, step: 30}
  predictor_sigma: {low: 0.01, high: 0.1, log: true}
  c_s: {low: 1, high: 2, step: 0.25, values: [1, 1.5]}
  use_predictor: [true, false]
  n_p: {type: categorical, values: [10, 20]}
"""
RICH_FINGERPRINT = (
    '{"env": "Pendulum-v1", "agent": "ppmp", "budget_steps": 400, "max_episode_steps": 50, "seeds": [3, 5], '
    '"overrides": {"lr_critic": 0.001, "hidden": [16, 16]}, "sampler": "tpe", "teacher": {"kind": "oracle", '
    '"error_rate": 0.1, "error_model": "vector", "resolution": 0.2, "amount": null, "end": null, "span": null, '
    '"zero_feedback": null, "model": null}, "space": [{"name": "n_q", "type": "int", "low": 100, "high": 1000, '
    '"log": false, "step": 30, "values": null}, {"name": "predictor_sigma", "type": "float", "low": 0.01, '
    '"high": 0.1, "log": true, "step": null, "values": null}, {"name": "c_s", "type": "float", "low": 1.0, '
    '"high": 2.0, "log": false, "step": 0.25, "values": [1.0, 1.5]}, {"name": "use_predictor", "type": '
    '"categorical", "low": null, "high": null, "log": false, "step": null, "values": [true, false]}, {"name": '
    '"n_p", "type": "categorical", "low": null, "high": null, "log": false, "step": null, "values": [10, 20]}]}')


@pytest.mark.parametrize("name", list(FINGERPRINTS))
def test_the_fingerprint_of_a_shipped_study_is_byte_identical_to_the_one_stored_before(name):
    assert json.dumps(load_config(ROOT / "studies" / name).fingerprint()) == FINGERPRINTS[name]


def test_a_storage_made_before_the_schema_resumes(tmp_path):
    path = tmp_path / "rich.yaml"
    path.write_text(RICH)
    config = load_config(path)
    assert json.dumps(config.fingerprint()) == RICH_FINGERPRINT
    url = f"sqlite:///{tmp_path / 'optuna.db'}"
    old = optuna.create_study(storage=url, study_name="rich", direction="maximize")
    old.set_user_attr(CONFIG_ATTR, json.loads(RICH_FINGERPRINT))  # as the code before stored it
    lock = StudyLock(url, "rich")
    stored = open_study(config, open_storage(url), url, lock).user_attrs[CONFIG_ATTR]
    assert stored == json.loads(RICH_FINGERPRINT)
    changed = load_config(path, ["search_space.n_q.step=45"])
    with pytest.raises(StudyConfigError, match="was created with a different space"):
        open_study(changed, open_storage(url), url, lock)


# -- the one check of an agent config value ------------------------------------------------------


@pytest.mark.parametrize("name, value, expected", [
    ("batch_size", 8, 8), ("lr_actor", 1, 1.0), ("lr_actor", 2.5e-4, 2.5e-4), ("use_predictor", False, False),
    ("hidden", [16, 16], [16, 16]), ("hidden", (8,), [8]), ("init", "authors", "authors"),
])
def test_coerce_field_keeps_a_fitting_value_in_the_form_the_config_holds(name, value, expected):
    got = coerce_field("ppmp", name, value)
    assert got == expected and type(got) is type(expected)
    assert coerce_field(PPMPConfig, name, value) == expected  # by config class as by agent name


@pytest.mark.parametrize("name, value, message", [
    ("batch_size", 8.0, "expected an integer, got 8.0"), ("batch_size", True, "expected an integer, got True"),
    ("lr_actor", "1e-4", "expected a number, got '1e-4'"), ("lr_actor", False, "expected a number, got False"),
    ("use_predictor", 1, "expected true or false, got 1"), ("hidden", 16, "expected a list, got 16"),
    ("hidden", [16, "wide"], "expected a list of integers, got [16, 'wide']"),
    ("init", 3, "expected a string, got 3"), ("n_z", 1, "not a field of the ppmp config; expected one of: hidden,"),
])
def test_coerce_field_names_what_a_value_should_have_been(name, value, message):
    with pytest.raises(ValueError) as err:
        coerce_field("ppmp", name, value)
    assert str(err.value).startswith(message), str(err.value)


GRID = """\
agents: [ppmp]
envs: [Pendulum-v1]
error_rates: [0.1]
seeds: [0]
episodes: 3
overrides: {ppmp: {lr_actor: 1, tau: 0, n_q: 30}}
"""


def test_an_int_given_to_a_float_field_keeps_the_grid_cell_key_and_run_and_grid_agree():
    (cell,) = parse_grid(GRID, Path("g.yaml")).cells
    assert cell.config.agent_overrides == {"lr_actor": 1.0, "tau": 0.0, "n_q": 30}
    assert cell.key == "a7a9587838720aaa"  # computed by the code before coerce_field (commit 9cad7e3)
    # resolve_config now types the values as the grid did, so `ppmp run --set lr_actor=1` is the same cell
    run = RunConfig("Pendulum-v1", "ppmp", episodes=3, teacher=TeacherConfig(error_rate=0.1),
                    agent_overrides={"lr_actor": 1, "tau": 0, "n_q": 30})
    assert run.cell_key() == cell.key
    assert type(resolve_config("ppmp", {"lr_actor": 1}).lr_actor) is float
    with pytest.raises(ValueError, match=r"^ppmp config field batch_size: expected an integer, got 'big'$"):
        resolve_config("ppmp", {"batch_size": "big"})
