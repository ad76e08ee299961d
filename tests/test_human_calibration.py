"""The shipped human logs, their fits, and the human-like preset agree with each other and with their source."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from harness.config import ConfigError, RunConfig
from harness.presets import get_preset
from studies.derive import human_calibration as HC


@pytest.fixture(scope="module")
def shipped() -> tuple[pd.DataFrame, dict]:
    return pd.read_csv(HC.TABLE), json.loads(HC.FITS.read_text())


def test_the_table_holds_every_listed_source_file_whole(shipped):
    table, doc = shipped
    src = doc["source"]
    assert src["repository"] == HC.SOURCE_REPO and len(src["commit"]) == 40
    assert len(src["files"]) == 48 and all(len(f["sha256"]) == 64 for f in src["files"])
    runs = table.groupby(["env", "agent", "run"])["episode"].agg(["count", "min", "max"])
    assert len(runs) == 48 and (runs["min"] == 1).all() and (runs["count"] == runs["max"]).all()
    listed = {f["file"].rsplit("_", 1)[-1][:-4]: f["episodes"] for f in src["files"]}
    assert {r: int(n) for (_, _, r), n in runs["count"].items()} == listed
    # 3 participants, 4 sessions each, per env and agent; shares are shares
    per = table.groupby(["env", "agent"]).agg(participants=("participant", "nunique"), runs=("run", "nunique"))
    assert (per["participants"] == 3).all() and (per["runs"] == 12).all()
    assert table["feedback"].between(0, 1).all()
    assert table.loc[table["agent"] == "dcoach", "gain"].isna().all()


def test_fits_and_preset_values_rederive_from_the_shipped_table(shipped):
    table, doc = shipped
    fits = HC.group_fits(HC.episode_logs(table))
    for env, per_agent in fits.items():
        for agent, f in per_agent.items():
            stored = doc["fits"][env][agent]
            assert f["quit"] == pytest.approx(stored["quit"])
            assert f["fatigue_half_life_quartiles"] == pytest.approx(stored["fatigue_half_life_quartiles"])
            assert f["quit_at_quartiles"] == pytest.approx(stored["quit_at_quartiles"])
    assert HC.preset_models(fits) == doc["preset"]
    assert doc["recorded_ppmp_teach_sessions"] == 0


def test_the_human_like_preset_is_the_shipped_fit(shipped):
    _, doc = shipped
    from agents.dcoach import DCOACHConfig
    from agents.ppmp import PPMPConfig

    preset = get_preset("human-like")
    assert preset.envs == tuple(doc["preset"])
    for env, per_agent in doc["preset"].items():
        assert preset.teacher_fields(env, PPMPConfig) == per_agent["ppmp"]
        assert preset.teacher_fields(env, DCOACHConfig) == per_agent["dcoach"]


def test_human_like_runs_carry_the_fitted_models_and_other_envs_are_refused():
    teacher = RunConfig(env_id="Pendulum-v1", agent="ppmp", preset="human-like").filled_teacher()
    assert set(teacher.model) == {"fatigue", "quit"} and teacher.amount == pytest.approx(0.58)
    # explicit teacher settings win over the preset
    from harness.teachers.factory import TeacherConfig

    mine = RunConfig(env_id="Pendulum-v1", agent="ppmp", preset="human-like",
                     teacher=TeacherConfig(model={"delay": 4})).filled_teacher()
    assert set(mine.model) == {"delay"}
    with pytest.raises(ConfigError, match="preset human-like is defined for Pendulum-v1 only"):
        RunConfig(env_id="MountainCarContinuous-v0", agent="ppmp", preset="human-like").validate()


def test_the_people_gave_feedback_early_and_stopped(shipped):
    """What the fits rest on, in the data itself: every session ends in silence."""
    table, _ = shipped
    logs = HC.episode_logs(table)
    quits = np.array([HC.quit_episode(log.shares) or 0 for log in logs.values()])
    assert (quits > 1).all() and (quits < 150).all()
