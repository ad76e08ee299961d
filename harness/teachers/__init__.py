"""Teachers: synthetic oracles (and, in later modules, humans) that give corrective feedback."""

from harness.teachers.base import FeedbackContext, NoTeacher, Teacher
from harness.teachers.factory import TEACHER_KINDS, TeacherConfig, make_teacher
from harness.teachers.oracle import OracleTeacher, oracle_feedback
from harness.teachers.schedule import RateSchedule, default_schedule

__all__ = ["FeedbackContext", "NoTeacher", "Teacher", "TEACHER_KINDS", "TeacherConfig", "make_teacher",
           "OracleTeacher", "oracle_feedback", "RateSchedule", "default_schedule"]
