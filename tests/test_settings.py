"""One setting, written once: RunConfig's fields are the keys of grid and study files, with the field's
docstring, default and range (harness/schema.py ``settings_model``), and a value out of range is refused
with the same words by the dataclass, a file and a flag."""

from __future__ import annotations

import dataclasses
import re
from dataclasses import dataclass, field
from pathlib import Path

import pytest
import yaml
from pydantic import ValidationError

from harness.config import ConfigError, RunConfig, file_settings
from harness.fields import Range, field_docs
from harness.grid.spec import EnvOverrides, GridError, GridSpec, parse_grid
from harness.schema import Strict, describe, model_of
from harness.study.config import STUDY_SETTINGS, RunSection, StudyConfig, StudyConfigError, load_config
from harness.teachers.factory import TeacherConfig
from tests.conftest import ROOT, TINY

#: A value away from the default for every run setting a file may give. A new RunConfig field fails the
#: first test until it has one here, and then the rest check that it reaches grid cells and study runs.
AWAY = {"eval_every": 2, "eval_episodes": 1, "max_episode_steps": 17, "checkpoint": False, "preset": "authors",
        "env_kwargs": {"g": 9.0}}

GRID = """\
agents: [ppmp, ddpg]
envs: [Pendulum-v1]
error_rates: [0.0]
seeds: [0]
episodes: 2
"""


def _default(f: dataclasses.Field):
    return f.default_factory() if f.default_factory is not dataclasses.MISSING else f.default


def test_every_run_setting_is_a_key_of_grid_and_study_files_with_its_docstring_and_default():
    names = [f.name for f in file_settings()]
    assert set(names) == set(AWAY), "give the new setting a value in AWAY"
    assert not {"env_id", "agent", "seed", "episodes", "teacher", "agent_overrides", "device"} & set(names)
    docs = field_docs(RunConfig)
    for model, defaults in ((GridSpec, {}), (EnvOverrides, None), (RunSection, STUDY_SETTINGS)):
        for f in file_settings():
            key = model.model_fields[f.name]
            assert key.description == docs[f.name] and key.description, (model.__name__, f.name)
            expected = None if defaults is None else defaults.get(f.name, _default(f))
            assert key.get_default(call_default_factory=True) == expected, (model.__name__, f.name)


@pytest.mark.parametrize("name, bad, words", [
    ("eval_every", -1, "expected an integer >= 0, got -1"),
    ("eval_episodes", 1.5, "expected an integer >= 0, got 1.5"),
    ("max_episode_steps", 0, "expected a positive integer, got 0"),
])
def test_a_value_out_of_range_has_the_same_words_in_python_a_grid_and_a_study(tmp_path, name, bad, words):
    with pytest.raises(ConfigError, match=f"^{name}: {words}$"):
        RunConfig(env_id="Pendulum-v1", agent="ppmp", **{name: bad}).resolve()
    with pytest.raises(GridError) as grid:
        parse_grid(GRID + f"{name}: {bad}\n", tmp_path / "g.yaml")
    assert str(grid.value) == f"{tmp_path / 'g.yaml'}: {name}: {words}"
    with pytest.raises(GridError) as per_env:
        parse_grid(GRID + f"overrides: {{Pendulum-v1: {{{name}: {bad}}}}}\n", tmp_path / "g.yaml")
    assert str(per_env.value).endswith(f"overrides.Pendulum-v1.{name}: {words}")
    study = tmp_path / "s.yaml"
    study.write_text(yaml.safe_dump({"run": {name: bad}, "search_space": {"n_q": [30, 60]}}))
    with pytest.raises(StudyConfigError) as err:
        load_config(study)
    assert str(err.value) == f"{study}: run.{name}: {words}"


def test_a_teacher_value_out_of_range_is_refused_in_python_and_in_a_grid_variant(tmp_path):
    # Before the ranges were declared on TeacherConfig, span 0 (a division by zero in the schedule),
    # amount 5 or a negative end trained from `ppmp run`.
    for name, bad, words in (("span", 0.0, "expected a number > 0, got 0.0"),
                             ("amount", 5.0, "expected a number in [0, 1], got 5.0"),
                             ("end", -3.0, "expected a number >= 0, got -3.0")):
        with pytest.raises(ConfigError) as err:
            RunConfig(env_id="Pendulum-v1", agent="ppmp", teacher=TeacherConfig(**{name: bad})).resolve()
        assert (str(err.value), err.value.path) == (f"{name}: {words}", f"teacher.{name}")
    with pytest.raises(GridError, match=r"variants\.x\.teacher\.span: expected a number > 0, got 0$"):
        parse_grid(GRID + "variants: {x: {teacher: {span: 0}}}\n", tmp_path / "g.yaml")


def test_every_run_setting_reaches_the_cells_of_a_grid_top_level_and_per_env(tmp_path):
    top = parse_grid(GRID + yaml.safe_dump(AWAY), tmp_path / "g.yaml")
    for cell in top.cells:
        assert {k: getattr(cell.config, k) for k in AWAY} == AWAY, cell.name
    default = parse_grid(GRID, tmp_path / "g.yaml")
    assert {c.key for c in top.cells}.isdisjoint(c.key for c in default.cells)
    # A per-env block replaces the keys it gives and keeps the others; null resets max_episode_steps.
    block = {"eval_every": 3, "max_episode_steps": None}
    both = parse_grid(GRID + yaml.safe_dump({**AWAY, "overrides": {"Pendulum-v1": block}}), tmp_path / "g.yaml")
    for cell in both.cells:
        assert {k: getattr(cell.config, k) for k in AWAY} == {**AWAY, **block}, cell.name


def test_every_run_setting_reaches_each_run_of_a_study_and_its_fingerprint(tmp_path):
    def load(run: dict) -> StudyConfig:
        path = tmp_path / "s.yaml"
        path.write_text(yaml.safe_dump({"study": {"seeds": 1, "pruner": "none"},
                                        "run": {"budget_steps": 40, "overrides": dict(TINY), **run},
                                        "search_space": {"n_q": [30, 60]}}))
        return load_config(path)

    plain = load({})
    config = plain.run_config(0, {"n_q": 30})
    assert (config.eval_every, config.eval_episodes, config.checkpoint) == (0, 0, False)  # STUDY_SETTINGS
    values = {**AWAY, "checkpoint": True}  # a study's default is False
    away = load(values)
    config = away.run_config(0, {"n_q": 30})
    assert {k: getattr(config, k) for k in AWAY} == values
    # A setting at its default adds nothing to the fingerprint (so stored studies resume); away from it, it does.
    assert set(away.fingerprint()) - set(plain.fingerprint()) == set(AWAY) - {"max_episode_steps"}
    assert load({"eval_every": 0, "preset": None}).fingerprint() == plain.fingerprint()
    with pytest.raises(StudyConfigError, match=r"run\.preset: unknown preset 'nope'"):
        load({"preset": "nope"})


def test_a_new_dataclass_field_becomes_a_file_key_with_its_range_docstring_and_default():
    @dataclass(frozen=True)
    class Settings:
        warmup_steps: int = field(default=500, metadata={"range": Range(1, integer=True)})
        """Env steps of random actions before learning starts."""
        label: str | None = None
        """A free-text label."""
        noise: float = field(default=0.1, metadata={"range": Range(0.0, 1.0)})
        """Action noise."""

    class Base(Strict):
        """Base."""

    model = model_of(Settings, "SettingsFile", "A file of Settings.", base=Base)
    assert list(model.model_fields) == ["warmup_steps", "label", "noise"]
    assert model.model_fields["warmup_steps"].description == "Env steps of random actions before learning starts."
    assert model().model_dump() == {"warmup_steps": 500, "label": None, "noise": 0.1}
    assert model(noise=1).noise == 1.0 and isinstance(model(noise=1).noise, float)
    for data, message in (({"warmup_steps": 0}, "warmup_steps: expected a positive integer, got 0"),
                          ({"warmup_steps": True}, "warmup_steps: expected a positive integer, got True"),
                          ({"noise": 2}, "noise: expected a number in [0, 1], got 2"),
                          ({"nois": 2}, "nois: unknown key; did you mean noise?"),
                          ({"colour": 2}, "colour: unknown key; expected one of: warmup_steps, label, noise")):
        with pytest.raises(ValidationError) as err:
            model.model_validate(data)
        assert describe(err.value, model) == message
    optional = model_of(Settings, "Block", "Unset keys inherit.", base=Base, optional=True)
    block = optional.model_validate({"noise": 0.5})
    assert block.model_fields_set == {"noise"} and block.warmup_steps is None
    assert model.__module__ == Base.__module__


@pytest.mark.parametrize("text, message", [
    ("preset: nope\n", "g.yaml: preset: unknown preset 'nope'"),
    ("overrides: {Pendulum-v1: {preset: nope}}\n", "g.yaml: overrides.Pendulum-v1.preset: unknown preset 'nope'"),
    ("env_kwargs: {gravity: 3}\n", "g.yaml: env_kwargs: "),
    ("overrides: {Pendulum-v1: {env_kwargs: {gravity: 3}}}\n", "g.yaml: overrides.Pendulum-v1.env_kwargs: "),
])
def test_run_settings_that_name_something_are_checked_at_their_key_path(text, message):
    with pytest.raises(GridError) as err:
        parse_grid(GRID + text, Path("g.yaml"))
    assert str(err.value).startswith(message) and "\n" not in str(err.value), str(err.value)


def documented_keys(text: str) -> set[str]:
    """The keys a grid file's ``# Keys`` comment block names in its first column (``#   agents, envs, seeds   the
    axes``), not words anywhere in its prose."""
    lines = text.splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith("# Keys"))
    keys: set[str] = set()
    for line in lines[start + 1:]:
        if not line.startswith("#"):
            break
        named = re.match(r"#\s+([a-z_]+(?:, [a-z_]+)*)(?:\s{2,}|$)", line)
        if named:
            keys |= set(named.group(1).split(", "))
    return keys


def test_the_paper_grid_documents_every_key_a_grid_file_has():
    keys = documented_keys((ROOT / "studies" / "paper.yaml").read_text())
    assert sorted(set(GridSpec.model_fields) - keys) == [], "keys of GridSpec that studies/paper.yaml does not document"
    assert sorted(keys - set(GridSpec.model_fields)) == [], "keys studies/paper.yaml documents that a grid has not"


def test_documented_keys_reads_the_key_column_only():
    text = ("# 10 seeds x 3 envs, with a partial oracle\n# Keys (all checked):\n#   agents, envs   the axes\n"
            "#   episodes       one number, or a map\n#                  per env: eval_every and imports\n"
            "#     checkpoint   save each cell's networks\n#   run settings   every field\nagents: [ppmp]\n"
            "# seeds   after the block\n")
    assert documented_keys(text) == {"agents", "envs", "episodes", "checkpoint"}


def test_every_field_away_from_its_default_changes_the_cell_key_unless_it_says_it_does_not():
    # A field that reached flags and files but not the hash would let a resumed grid skip a cell that
    # differs from the stored one: resolve() writes every field, and cell_key drops only those marked.
    base = RunConfig(env_id="Pendulum-v1", agent="ppmp")
    away = {**AWAY, "seed": 3, "episodes": 7, "agent_overrides": {"n_q": 10}, "precision": "bf16",
            "device": "cuda", "teacher": TeacherConfig(error_rate=0.1)}
    assert set(away) == {f.name for f in dataclasses.fields(RunConfig)} - {"env_id", "agent"}
    run = base.resolve(check_machine=False)
    for f in dataclasses.fields(RunConfig):
        if f.name in away:
            changed = dataclasses.replace(base, **{f.name: away[f.name]}).resolve(check_machine=False)
            if f.metadata.get("cell_key", True) and f.name != "preset":
                assert changed.key != run.key, f.name
            elif f.name == "checkpoint" or f.name == "device":
                assert changed.key == run.key, f.name
            assert changed.as_dict() != run.as_dict(), f"{f.name} is not in the resolved settings"
    assert {f.name for f in dataclasses.fields(RunConfig) if not f.metadata.get("cell_key", True)} == {
        "checkpoint", "preset", "device"}
    # preset is not hashed by name: what it sets is, so a preset and its switches given by hand are one cell.
    by_hand = RunConfig(env_id="Pendulum-v1", agent="ppmp", preset="authors").resolve(check_machine=False)
    from agents.ppmp import PPMPConfig
    from harness.presets import get_preset
    fields = get_preset("authors").agent_fields(PPMPConfig)
    teacher = get_preset("authors").teacher_fields("Pendulum-v1", PPMPConfig)
    same = RunConfig(env_id="Pendulum-v1", agent="ppmp", agent_overrides=fields,
                     teacher=TeacherConfig(**teacher)).resolve(check_machine=False)
    assert same.key == by_hand.key
