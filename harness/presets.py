"""Named presets: sets of fidelity switches applied under a run's explicit settings.

A preset fills in agent config fields (only those the agent's config has) and
teacher fields (only those left at None); anything set explicitly (``--set``,
a grid's ``overrides``, a variant's fields) wins over it. ``authors`` sets every
switch to what the authors' code did (docs/guide/fidelity.md, "The switches",
lists each difference and its measured effect). ``human-like``
sets the teacher to what the authors' human participants did (docs/guide/teachers.md,
"Teachers calibrated on people").
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any


@dataclass(frozen=True)
class Preset:
    """A named set of switches."""

    name: str
    """The name users give (``--preset NAME``, ``preset: NAME`` in a grid)."""
    summary: str
    """One line for ``ppmp agents``."""
    agent: dict[str, Any] = field(default_factory=dict)
    """Agent config fields, applied to every agent whose config has the field."""
    agent_by_config: dict[type, dict[str, Any]] = field(default_factory=dict)
    """Fields for agents whose config class is (a subclass of) the key: switches with agent-specific names."""
    teacher: dict[str, Any] = field(default_factory=dict)
    """TeacherConfig fields for synthetic teachers."""
    teacher_by_env: dict[str, dict[str, Any]] = field(default_factory=dict)
    """TeacherConfig fields per env id, over ``teacher``."""
    teacher_by_config: dict[type, dict[str, dict[str, Any]]] = field(default_factory=dict)
    """TeacherConfig fields per env id for agents whose config class is (a subclass of) the key, over both."""
    envs: tuple[str, ...] = ()
    """The env ids the preset is defined for; empty: every env."""

    def agent_fields(self, config_cls: type) -> dict[str, Any]:
        """The preset's values for an agent whose config dataclass is ``config_cls``."""
        names = {f.name for f in dataclasses.fields(config_cls)}
        out = {k: v for k, v in self.agent.items() if k in names}
        for cls, values in self.agent_by_config.items():
            if issubclass(config_cls, cls):
                out.update({k: v for k, v in values.items() if k in names})
        return out

    def teacher_fields(self, env_id: str, config_cls: type | None = None) -> dict[str, Any]:
        """The preset's teacher values for ``env_id`` (and an agent with config ``config_cls``)."""
        out = {**self.teacher, **self.teacher_by_env.get(env_id, {})}
        for cls, per_env in self.teacher_by_config.items():
            if config_cls is not None and issubclass(config_cls, cls):
                out.update(per_env.get(env_id, {}))
        return out


def _authors() -> Preset:
    from agents.dcoach import AUTHORS_DCOACH, DCOACHConfig  # startup time: torch (harness/config.py)

    return Preset(
        name="authors",
        summary="every fidelity switch as in the authors' code (janscholten/ppmp)",
        agent={"init": "authors", "ou_reset": False, "timeout_terminal": True, "bn_affine": True,
               "predictor_noise": "uniform", "store_unclipped": True, "standby_rule": "buffers"},
        agent_by_config={DCOACHConfig: AUTHORS_DCOACH},
        teacher={"zero_feedback": True},
        # The feedback amounts of their run scripts (analysis_batch/scripts/*.sh), which their logs
        # confirm: Pendulum 0.27, MountainCar 0.17; LunarLander ran with ppmp.py's default 0.3.
        teacher_by_env={"Pendulum-v1": {"amount": 0.27}, "MountainCarContinuous-v0": {"amount": 0.17}},
        # Their D-COACH runs annealed linearly from the first episode to 0 near episode 97 (their
        # logs; docs/authors-schedule.md). No D-COACH logs exist for LunarLander: 0.3 is a guess.
        teacher_by_config={DCOACHConfig: {
            "Pendulum-v1": {"amount": 0.30, "end": 97.0, "span": 97.0},
            "MountainCarContinuous-v0": {"amount": 0.16, "end": 97.0, "span": 97.0},
            "LunarLanderContinuous-v3": {"amount": 0.30, "end": 97.0, "span": 97.0}}},
    )


def _human_like() -> Preset:
    from agents.dcoach import DCOACHConfig  # startup time: torch (harness/config.py)

    # Fitted by studies/derive/human_calibration.py to the authors' 24 human Pendulum sessions
    # (janscholten/ppmp human_analysis/csv; reports/authors/human_calibration.json, "preset", which
    # tests/test_human_calibration.py checks these equal): the median initial share of steps with
    # feedback on a flat schedule, the median fatigue half-life (events), and for PPMP the quit
    # threshold that explains the most sessions (4 of 12). No delay or lapses: they need per-step
    # events, and no recorded ppmp teach session of a person exists yet.
    flat = {"end": 1e9, "span": 1.0}
    return Preset(
        name="human-like",
        summary="the teacher as the authors' participants were: their feedback rate, fatigue and quitting (Pendulum)",
        teacher_by_env={"Pendulum-v1": {"amount": 0.58, **flat, "model": {
            "fatigue": {"half_life": 1640.0}, "quit": {"threshold": -268.0, "window": 1}}}},
        teacher_by_config={DCOACHConfig: {"Pendulum-v1": {"amount": 0.66, **flat, "model": {
            "fatigue": {"half_life": 24900.0}}}}},
        envs=("Pendulum-v1",),
    )


_BUILDERS = {"authors": _authors, "human-like": _human_like}


def preset_names() -> list[str]:
    return list(_BUILDERS)


def get_preset(name: str) -> Preset:
    """The preset called ``name``; a one-line ValueError listing the valid names otherwise."""
    try:
        return _BUILDERS[name]()
    except KeyError:
        raise ValueError(f"unknown preset {name!r}; expected one of: {', '.join(_BUILDERS)}") from None
