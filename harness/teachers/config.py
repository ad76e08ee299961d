"""TeacherConfig: which teacher gives feedback and how (the settings; harness/teachers/factory.py builds the teacher).

Kept light on purpose: ``ppmp run --help`` builds its teacher flags from this class, so importing it must not
load numpy or gymnasium (startup time: tests/test_first_hour.py). The modules that know the experts, error
models and teacher models are imported where a config is resolved or checked.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

from harness.fields import Range, did_you_mean, out_of_range
from harness.teachers.kinds import HUMAN_KIND, POLICY_KIND, TEACHER_KINDS, TeacherConfigError

#: The experts an oracle can compare against (TeacherConfig.expert).
ANALYTIC = "analytic"
AUTHORS = "authors"
EXPERT_NAMES: tuple[str, ...] = (ANALYTIC, AUTHORS)


@dataclass(frozen=True)
class TeacherConfig:
    """Which teacher gives feedback and how; None fields take the env's/agent's default."""

    kind: str = field(default="oracle", metadata={"flag": {"option": "--teacher", "metavar": "KIND"}})
    """oracle (the env's expert), partial (LunarLander: can fly, cannot land), policy (a trained policy's greedy
    actions as the expert: see policy), none, human (ppmp teach), or a registered teacher: a plugin's entry
    point, or module:factory (harness/teachers/registry.py)."""
    error_rate: float = field(default=0.0, metadata={"range": Range(0.0, 1.0), "flag": {"option": "--error-rate"}})
    """Probability that a feedback signal is erroneous, in [0, 1]."""
    error_model: str = field(default="vector", metadata={"flag": {"option": "--error-model"}})
    """vector (negate the whole h, the reference code) or per_dim (flip each component, D-COACH)."""
    resolution: float | None = field(default=None, metadata={"range": Range(0.0)})
    """d as a fraction of the action range; None = 0.125, or 0 for agents that assume no d (D-COACH)."""
    amount: float | None = field(default=None, metadata={"range": Range(0.0, 1.0)})
    """Flat feedback probability of the schedule; None = the env's default (0.3)."""
    end: float | None = field(default=None, metadata={"range": Range(0.0)})
    """Episode at which feedback stops; None = the env's default."""
    span: float | None = field(default=None, metadata={"range": Range(0.0, low_open=True)})
    """Episodes over which the rate anneals to 0; None = the env's default."""
    zero_feedback: bool | None = field(default=None, metadata={"implicit": False})
    """Give h = 0 (a feedback event with nothing to correct) when the coin lands but every channel is
    within d, as the authors' oracle did; None = False (no feedback then). Agents see an all-zero h."""
    model: dict[str, Any] | None = field(default=None, metadata={
        "implicit": None, "flag": {"option": "--teacher-model", "kind": "pairs", "metavar": "MODEL=VALUE"}})
    """Teacher models (harness/teachers/models.py) by name, e.g. {"delay": 8, "lapses": {"on": 0.9}}; None: none.
    On the command line one MODEL=VALUE (YAML) per model, e.g. --teacher-model delay=8
    --teacher-model 'lapses={on: 0.9, off: 0.8}'; they compose."""
    policy: str | None = field(default=None, metadata={"implicit": None, "flag": {"metavar": "CHECKPOINT"}})
    """Kind policy: a ppmp checkpoint.pt (what a run logs; ppmp run --teacher-policy also takes the run's id)
    whose greedy policy is the expert, judged with the same d, schedule, error model, teacher models and random
    stream as the analytic oracle. The file's sha256 joins the cell key; it must be readable where cells run."""

    expert: str | None = field(default=None, metadata={"implicit": "analytic",
                                                       "flag": {"option": "--expert", "metavar": "EXPERT"}})
    """Whose expert the oracle and partial kinds compare against: analytic (harness/teachers/experts.py; None
    means it) or authors (the authors' trained networks, harness/teachers/authors.py). The authors had one
    LunarLander oracle, so authors goes with kind oracle only."""

    def resolve(self, env_id: str, assumes_resolution: bool = True) -> ResolvedTeacher:
        """Every None filled in for ``env_id`` and checked (TeacherConfigError or ModelError, with the field's
        path, otherwise): what ``make_teacher`` builds, without checking it again."""
        filled = self.filled(env_id, assumes_resolution)
        filled.validate(env_id)
        return ResolvedTeacher(**filled.settings(), env_id=env_id)

    def settings(self) -> dict[str, Any]:
        """TeacherConfig's fields and their values, copied (what a cell key hashes; a ResolvedTeacher's
        ``env_id`` is not one of them)."""
        return {f.name: copy.deepcopy(getattr(self, f.name)) for f in fields(TeacherConfig)}

    def filled(self, env_id: str, assumes_resolution: bool = True) -> TeacherConfig:
        """Every None filled in for ``env_id``, unchecked (``resolve`` checks); a valid model spec with every
        field (bad ones stay for validate)."""
        from harness.teachers.models import ModelError, parse_models  # startup time: see the module docstring
        from harness.teachers.schedule import default_schedule

        try:
            model = parse_models(self.model)
        except ModelError:
            model = self.model
        expert = self.expert if self.expert is not None else ANALYTIC
        if self.kind in ("none", HUMAN_KIND):
            return TeacherConfig(kind=self.kind, error_rate=0.0, error_model=self.error_model,
                                 resolution=0.0, amount=0.0, end=0.0, span=1.0, zero_feedback=False,
                                 model=model, policy=self.policy, expert=expert)
        base = default_schedule(env_id)
        return TeacherConfig(
            kind=self.kind, error_rate=self.error_rate, error_model=self.error_model,
            resolution=self.resolution if self.resolution is not None else (0.125 if assumes_resolution else 0.0),
            amount=self.amount if self.amount is not None else base.amount,
            end=self.end if self.end is not None else base.end,
            span=self.span if self.span is not None else base.span,
            zero_feedback=bool(self.zero_feedback),
            model=model,
            policy=self.policy,
            expert=expert,
        )

    def validate(self, env_id: str) -> None:
        """Raise TeacherConfigError (with the field's ``teacher.`` path) for a value that cannot teach ``env_id``."""
        from harness.teachers.errors import ERROR_MODELS  # startup time: see the module docstring
        from harness.teachers.experts import EXPERTS, PARTIAL_EXPERTS

        if self.kind not in (*TEACHER_KINDS, HUMAN_KIND):
            from harness.teachers.registry import get_teacher  # a plugin's kind (module docstring: startup)

            try:
                get_teacher(self.kind)
            except ValueError as exc:
                raise TeacherConfigError("kind", str(exc)) from None
        bad = out_of_range(self)
        if bad is not None:
            raise TeacherConfigError(*bad)
        if self.error_model not in ERROR_MODELS:
            raise TeacherConfigError("error_model", f"unknown error model {self.error_model!r}; expected one of: "
                                     f"{', '.join(ERROR_MODELS)}")
        self.validate_expert(env_id)
        if self.kind == "oracle" and self.expert != AUTHORS and env_id not in EXPERTS:
            raise TeacherConfigError("kind", f"no synthetic oracle for {env_id!r}; oracles exist for: "
                                     f"{', '.join(EXPERTS)} (use --teacher none)")
        if (self.kind == POLICY_KIND) != (self.policy is not None):
            raise TeacherConfigError("policy", "kind policy needs a checkpoint (--teacher-policy PATH), and only it "
                                     f"reads one; got kind {self.kind} with policy {self.policy!r}")
        if self.policy is not None:
            if not Path(self.policy).is_file():
                raise TeacherConfigError("policy", f"no checkpoint file {self.policy!r}; expected a ppmp "
                                         "checkpoint.pt (ppmp run logs one per run)")
            from harness.teachers.policy import check_policy  # torch: only for a policy teacher

            check_policy(self.policy, env_id)
        if self.kind == "partial" and self.expert != AUTHORS and env_id not in PARTIAL_EXPERTS:
            raise TeacherConfigError("kind", f"no partial oracle for {env_id!r}; it exists for: "
                                     f"{', '.join(PARTIAL_EXPERTS)}")
        self.validate_model(env_id)

    def validate_expert(self, env_id: str) -> None:
        """The expert's name, and that it has a network for ``env_id`` (TeacherConfigError, ``teacher.expert``)."""
        from harness.teachers.authors import AUTHORS_MODELS  # numpy: see the module docstring

        if self.expert not in (None, *EXPERT_NAMES):
            raise TeacherConfigError("expert", f"unknown expert {self.expert!r}; expected one of: "
                                     f"{', '.join(EXPERT_NAMES)}{did_you_mean(str(self.expert), EXPERT_NAMES)}")
        if self.expert != AUTHORS:
            return
        if self.kind != "oracle":
            raise TeacherConfigError("expert", f"expert authors teaches as kind oracle (the authors had one oracle "
                                     f"per env; on LunarLander it flies and seldom lands); got kind {self.kind}")
        if env_id not in AUTHORS_MODELS:
            raise TeacherConfigError("expert", f"the authors have no oracle network for {env_id!r}; they have one "
                                     f"for: {', '.join(AUTHORS_MODELS)}")

    def validate_model(self, env_id: str) -> None:
        """The model spec, checked; a ModelError (a ValueError) with a ``teacher.model.`` path otherwise."""
        from harness.envs import action_dim  # startup time: see the module docstring
        from harness.teachers.models import ModelError, parse_models

        try:
            models = parse_models(self.model)
        except ModelError as exc:
            raise ModelError(f"teacher.model.{exc.path}", exc.message) from None
        if not models:
            return
        if self.kind == "none":
            raise ModelError("teacher.model", "teacher none gives no feedback to model; expected no model")
        if "coarse" in models and self.kind not in ("oracle", "partial", POLICY_KIND):
            raise ModelError("teacher.model.coarse", "needs an oracle teacher (oracle, partial or policy), got "
                             f"{self.kind}")
        if "bias" in models and models["bias"]["dim"] >= action_dim(env_id):
            raise ModelError("teacher.model.bias.dim", f"expected an action dimension of {env_id} "
                             f"(0..{action_dim(env_id) - 1}), got {models['bias']['dim']}")


@dataclass(frozen=True)
class ResolvedTeacher(TeacherConfig):
    """A TeacherConfig resolved once for one env (``TeacherConfig.resolve``): every None filled in, every value
    checked, ``model`` every teacher model with every field. ``make_teacher`` takes only this."""

    env_id: str = ""
    """The env it was resolved and checked for."""
