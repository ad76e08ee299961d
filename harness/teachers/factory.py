"""TeacherConfig (harness/teachers/config.py) -> a Teacher instance for an env."""

from __future__ import annotations

import gymnasium as gym
import numpy as np

from harness.teachers.authors import authors_expert
from harness.teachers.base import NoTeacher, Teacher
from harness.teachers.config import AUTHORS, ResolvedTeacher, TeacherConfig
from harness.teachers.experts import EXPERTS, PARTIAL_EXPERTS
from harness.teachers.kinds import HUMAN_KIND, POLICY_KIND, TEACHER_KINDS, TeacherConfigError
from harness.teachers.models import apply_models
from harness.teachers.oracle import OracleTeacher
from harness.teachers.policy import policy_expert
from harness.teachers.registry import get_teacher
from harness.teachers.schedule import RateSchedule


def make_teacher(config: ResolvedTeacher, action_space: gym.spaces.Box, rng: np.random.Generator) -> Teacher:
    """Build the teacher of a resolved config (``TeacherConfig.resolve``, which checked it) for its env."""
    if config.kind == HUMAN_KIND:
        raise ValueError("the human teacher is interactive: build a HumanTeacher (or a ReplayTeacher) and "
                         "pass it to train(..., teacher=...), as `ppmp teach` does")
    if not isinstance(config, ResolvedTeacher):
        raise TypeError(f"make_teacher takes a ResolvedTeacher; call TeacherConfig.resolve(env_id) first, got "
                        f"{type(config).__name__}")
    if config.kind == "none":
        return NoTeacher()
    env_id = config.env_id
    span = np.asarray(action_space.high, np.float64) - np.asarray(action_space.low, np.float64)
    if config.kind not in TEACHER_KINDS:  # a registered teacher; the run's teacher models wrap it as the oracle
        teacher = get_teacher(config.kind).factory(config, env_id, action_space, rng)
        return apply_models(teacher, config.model, rng, span)
    if config.kind == POLICY_KIND:
        assert config.policy is not None  # resolve checked it
        expert = policy_expert(config.policy, env_id)
    elif config.expert == AUTHORS:
        expert = authors_expert(env_id)
    else:
        expert = (PARTIAL_EXPERTS if config.kind == "partial" else EXPERTS)[env_id]
    assert config.resolution is not None and config.amount is not None
    schedule = RateSchedule(config.amount, float(config.end or 0.0), float(config.span or 1.0))
    oracle = OracleTeacher(expert, config.resolution * span, schedule, config.error_rate,
                           config.error_model, rng, act_dim=span.shape[0], name=config.kind,
                           zero_feedback=bool(config.zero_feedback))
    return apply_models(oracle, config.model, rng, span)


__all__ = ["HUMAN_KIND", "TEACHER_KINDS", "ResolvedTeacher", "TeacherConfig", "TeacherConfigError", "make_teacher"]
