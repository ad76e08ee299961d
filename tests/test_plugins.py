"""Agents from outside the package: register_agent, module:Class names and ``ppmp.agents`` entry points."""

from __future__ import annotations

import json

import pytest

from agents.ddpg import DDPG
from agents.ppmp import PPMP
from agents.registry import BUILT_IN, UnknownAgentError, get_entry, register_agent
from harness.config import ConfigError, RunConfig
from harness.loop import train
from tests.conftest import run_main

PLUGIN = '''
from agents.ddpg import DDPG


class MyDDPG(DDPG):
    """DDPG from a plugin distribution."""
'''


def install_plugin(monkeypatch, tmp_path, name: str, version: str, module: str, entry_points: str, plugins) -> None:
    """A distribution ``name==version`` with one module and these entry points, on sys.path as an installed one
    would be, and the registry's entry points (``plugins``) unread again, for this test only."""
    site = tmp_path / "site"
    info = site / f"{name}-{version}.dist-info"
    info.mkdir(parents=True)
    (site / f"{name}.py").write_text(module)
    (info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {name}\nVersion: {version}\n")
    (info / "entry_points.txt").write_text(entry_points)
    monkeypatch.syspath_prepend(str(site))
    monkeypatch.setattr(plugins, "loaded", False)
    monkeypatch.setattr(plugins, "failures", {})


def test_register_agent_checks_what_it_is_given_and_keeps_the_first_registration():
    from tests.custom_agent import TINY

    assert register_agent("ddpg-tiny", DDPG, defaults=TINY).defaults["hidden"] == (16, 16)  # a second import: no-op
    with pytest.raises(ValueError, match="agent 'ddpg-tiny' is already registered"):
        register_agent("ddpg-tiny", PPMP)
    with pytest.raises(ValueError, match="expected a subclass of agents.base.Agent"):
        register_agent("thing", dict)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="default hidden: expected a list of integers"):
        register_agent("bad-defaults", DDPG, defaults={"hidden": ["wide"]})
    with pytest.raises(ValueError, match="default nope: not a field of the DDPGConfig config"):
        register_agent("bad-defaults", DDPG, defaults={"nope": 1})
    assert get_entry("ddpg").source == BUILT_IN


def test_a_module_class_name_is_an_agent_whose_source_is_part_of_the_cell():
    run = RunConfig(env_id="Pendulum-v1", agent="tests.custom_agent:TinyDDPG", episodes=1, eval_every=0,
                    max_episode_steps=20).resolve()
    assert run.agent_config.hidden == (16, 16) and run.as_dict()["agent_source"] == "tests.custom_agent:TinyDDPG"
    built_in = RunConfig(env_id="Pendulum-v1", agent="ddpg").resolved_settings()
    assert "agent_source" not in built_in  # built-in keys unchanged
    assert len(train(run).records) == 1
    with pytest.raises(ConfigError, match="cannot import 'no_such_pkg'"):
        RunConfig(env_id="Pendulum-v1", agent="no_such_pkg:Agent").resolve()
    with pytest.raises(UnknownAgentError, match="tests.custom_agent has no Agent subclass 'TINY'"):
        get_entry("tests.custom_agent:TINY")


def test_an_installed_plugins_agent_is_found_through_its_entry_point_and_a_broken_one_costs_one_line(
        new_store, tmp_path, monkeypatch):
    # in this process, the plugin's folder on sys.path as an installed distribution's would be (startup seconds
    # per command; the console entry point is tested elsewhere, examples/ppmp-td3's entry points through it)
    from agents import registry

    install_plugin(monkeypatch, tmp_path, "myplug", "1.2", PLUGIN,
                   "[ppmp.agents]\nmy-ddpg = myplug:MyDDPG\nbroken = no_such_module:Agent\n", registry.PLUGINS)
    monkeypatch.setattr(registry, "REGISTRY", dict(registry.REGISTRY))
    listed = run_main("agents", env={"COLUMNS": "200"})
    assert listed.returncode == 0, listed.stderr
    assert "my-ddpg (from myplug==1.2): DDPG from a plugin distribution." in listed.stdout
    store = new_store(tmp_path / "m.db")
    tiny = ["--env", "Pendulum-v1", "--episodes", "1", "--max-episode-steps", "20", "--set", "hidden=[8,8]",
            "--tracking-uri", store, "--json"]
    res = run_main("run", "--agent", "my-ddpg", *tiny)
    assert res.returncode == 0, res.stderr
    from mlflow import MlflowClient

    params = MlflowClient(store).get_run(json.loads(res.stdout.strip().splitlines()[-1])["run_id"]).data.params
    assert params["agent_source"] == "myplug==1.2"  # a new version of the plugin is a new cell
    broken = run_main("run", "--agent", "broken", *tiny)
    assert broken.returncode == 2
    assert broken.stderr.strip().splitlines()[-1].startswith(
        "ppmp run: error: plugin agent 'broken' from myplug==1.2 did not load (ModuleNotFoundError: ")
    fine = run_main("run", "--agent", "ddpg", *tiny)
    assert fine.returncode == 0, fine.stderr


# -- teachers -----------------------------------------------------------------------------------------


def test_register_teacher_refuses_built_in_names_and_keeps_the_first_registration():
    from harness.teachers.registry import get_teacher, register_teacher
    from tests.custom_teacher import make_centre

    entry = register_teacher("centre", make_centre)
    assert entry.summary == "A teacher that pushes every action towards the middle of its range."
    assert register_teacher("centre", make_centre) is entry  # a second import: no-op
    with pytest.raises(ValueError, match="teacher 'centre' is already registered"):
        register_teacher("centre", lambda *a: None)
    with pytest.raises(ValueError, match="teacher 'oracle' is built in"):
        register_teacher("oracle", make_centre)
    with pytest.raises(ValueError, match="expected a factory"):
        register_teacher("thing", 3)  # type: ignore[arg-type]
    assert get_teacher("centre").source == "tests.custom_teacher:make_centre"


def test_a_module_factory_teacher_teaches_a_run_and_its_source_is_part_of_the_cell():
    from harness.teachers.config import TeacherConfig

    kind = "tests.custom_teacher:make_centre"
    config = RunConfig(env_id="Pendulum-v1", agent="ppmp", episodes=1, eval_every=0, max_episode_steps=20,
                       agent_overrides={"hidden": [8, 8]}, teacher=TeacherConfig(kind=kind, error_rate=0.2))
    run = config.resolve()
    assert run.as_dict()["teacher_source"] == kind and run.teacher.kind == kind
    oracle = RunConfig(env_id="Pendulum-v1", agent="ppmp", agent_overrides={"hidden": [8, 8]}).resolve()
    assert "teacher_source" not in oracle.as_dict() and oracle.key != run.key
    record = train(run).records[0]
    assert record.feedback_count == 20  # the centre teacher corrects every step (no action is exactly 0)
    with pytest.raises(ConfigError, match="teacher 'tests.custom_teacher:nothing': tests.custom_teacher has no "
                                          "factory 'nothing'"):
        RunConfig(env_id="Pendulum-v1", agent="ppmp",
                  teacher=TeacherConfig(kind="tests.custom_teacher:nothing")).resolve()
    res = run_main("run", "--agent", "ppmp", "--env", "Pendulum-v1", "--teacher", "wizard")
    line = res.stderr.strip()
    assert res.returncode == 2 and line.startswith("ppmp run: error: --teacher: expected one of oracle, partial, none")
    assert line.endswith("or module:factory (a person teaches with ppmp teach), got 'wizard'"), line


def test_an_installed_plugins_teacher_is_found_through_its_entry_point_and_a_broken_one_costs_one_line(
        tmp_path, monkeypatch):
    import sys

    from harness.teachers import registry
    from harness.teachers.config import TeacherConfig

    install_plugin(monkeypatch, tmp_path, "teachplug", "0.3", "from tests.custom_teacher import make_centre as make\n",
                   "[ppmp.teachers]\nplugged = teachplug:make\nbroken-teacher = no_such_module:make\n",
                   registry.PLUGINS)
    monkeypatch.setattr(registry, "TEACHERS", dict(registry.TEACHERS))
    assert "plugged" in registry.teacher_names() and "broken-teacher" not in registry.teacher_names()
    run = RunConfig(env_id="Pendulum-v1", agent="ppmp", episodes=1, agent_overrides={"hidden": [8, 8]},
                    teacher=TeacherConfig(kind="plugged")).resolve()
    assert run.as_dict()["teacher_source"] == "teachplug==0.3"  # a new version of the plugin is a new cell
    with pytest.raises(ConfigError, match=r"^plugin teacher 'broken-teacher' from teachplug==0.3 did not load "
                                          r"\(ModuleNotFoundError: "):
        RunConfig(env_id="Pendulum-v1", agent="ppmp", teacher=TeacherConfig(kind="broken-teacher")).resolve()
    assert RunConfig(env_id="Pendulum-v1", agent="ppmp").resolve().teacher.kind == "oracle"  # the rest still works
    assert "teachplug" in sys.modules
