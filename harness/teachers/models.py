"""Teacher models: imperfections of a human teacher, each wrapping any Teacher.

A model takes the inner teacher's answer for this step and changes it: late
(delay), absent (lapses, fatigue, quitting), systematically wrong (bias) or
coarser (a larger resolution d'). Models compose; ``apply_models`` wraps them
in the fixed order of ``MODEL_ORDER`` (innermost first).

Common random numbers: every wrapper calls its inner teacher exactly once per
step and draws the same number of uniforms from its own stream every step,
whatever happens, so two agents at the same seed meet the same coin flips,
lapses and delays. A model's stream is spawned from the teacher stream's
SeedSequence (``model_rng``) without drawing from the teacher stream, so the
inner teacher's draws do not move: a model with a no-op setting gives exactly
the inner teacher's feedback.
"""

from __future__ import annotations

import copy
import math
from collections import deque
from collections.abc import Callable, Mapping
from dataclasses import Field, asdict, dataclass, fields
from typing import Any

import numpy as np

from harness.teachers.base import FeedbackContext, Teacher
from harness.teachers.oracle import OracleTeacher

#: Application order, innermost first: what the teacher judges (coarse, bias), when (delay), whether at all.
MODEL_ORDER = ("coarse", "bias", "delay", "lapses", "fatigue", "quit")
#: The spawn-key word that separates model streams from anything else spawned off the teacher stream.
_STREAM_WORD = 0x6D6F646C  # "modl"


class ModelError(ValueError):
    """A bad model spec: ``path`` (e.g. ``delay.k_min``) and what was expected."""

    def __init__(self, path: str, message: str) -> None:
        super().__init__(f"{path}: {message}")
        self.path, self.message = path, message


# -- configs ---------------------------------------------------------------------------------------


@dataclass(frozen=True)
class DelayConfig:
    """Feedback at step t judges the state and action of step t - k (and corrects the action of step t)."""

    k_min: int = 8
    """Smallest delay in steps (human reaction time 0.2-0.6 s is 4-12 steps at 20 fps)."""
    k_max: int = 8
    """Largest delay; k is drawn uniformly from k_min..k_max every step (equal: a fixed k)."""


@dataclass(frozen=True)
class LapsesConfig:
    """Attention as a two-state Markov chain: bursts of feedback and silences (geometric lengths)."""

    on: float = 0.9
    """P(still attentive at the next step | attentive); mean burst 1 / (1 - on) steps."""
    off: float = 0.8
    """P(still inattentive at the next step | inattentive); mean silence 1 / (1 - off) steps."""


@dataclass(frozen=True)
class FatigueConfig:
    """The feedback rate decays with the feedback already given: times 0.5 ** (n / half_life)."""

    half_life: float = 500.0
    """Feedback events (over the run) after which the teacher speaks half as often."""


@dataclass(frozen=True)
class BiasConfig:
    """A systematic error in one action dimension: a sign error, or a preferred direction."""

    dim: int = 0
    """The action dimension that is biased."""
    kind: str = "flip"
    """flip (negate that component when it is given) or prefer (set it to ``direction``)."""
    direction: int = 1
    """The preferred sign for kind prefer: +1 or -1."""
    rate: float = 1.0
    """Probability per feedback event that the bias acts (1: always, a systematic error)."""


@dataclass(frozen=True)
class CoarseConfig:
    """The oracle judges with a resolution d' larger than the d the agent assumes."""

    resolution: float = 0.25
    """d' as a fraction of the action range (the agent's d stays 0.125)."""


@dataclass(frozen=True)
class QuitConfig:
    """No more feedback for the rest of the run once the agent's training returns reach a threshold."""

    threshold: float = 0.0
    """Return at which the teacher is satisfied (env units, e.g. -300 on Pendulum)."""
    window: int = 1
    """Mean of the last this many finished episodes' returns is compared with the threshold."""


CONFIGS: dict[str, type] = {"coarse": CoarseConfig, "bias": BiasConfig, "delay": DelayConfig,
                            "lapses": LapsesConfig, "fatigue": FatigueConfig, "quit": QuitConfig}
#: Which field a bare value sets (``{delay: 8}``, ``{coarse: 0.25}``, ``{quit: -300}``, ``{fatigue: 500}``).
_SHORTHAND = {"coarse": "resolution", "delay": None, "fatigue": "half_life", "quit": "threshold"}


# -- parsing ---------------------------------------------------------------------------------------


def _number(value: Any, path: str, expected: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ModelError(path, f"expected {expected}, got {value!r}")
    return float(value)


def _integer(value: Any, path: str, expected: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise ModelError(path, f"expected {expected}, got {value!r}")
    return value


def _probability(value: float, path: str) -> None:
    if not 0.0 <= value <= 1.0:
        raise ModelError(path, f"expected a probability in [0, 1], got {value!r}")


def _check_delay(cfg: DelayConfig) -> None:
    if cfg.k_min < 0 or cfg.k_max < cfg.k_min:
        raise ModelError("delay", f"expected 0 <= k_min <= k_max, got k_min={cfg.k_min}, k_max={cfg.k_max}")


def _check_lapses(cfg: LapsesConfig) -> None:
    _probability(cfg.on, "lapses.on")
    _probability(cfg.off, "lapses.off")


def _check_fatigue(cfg: FatigueConfig) -> None:
    if cfg.half_life <= 0:
        raise ModelError("fatigue.half_life", f"expected a positive number, got {cfg.half_life!r}")


def _check_bias(cfg: BiasConfig) -> None:
    if cfg.dim < 0:
        raise ModelError("bias.dim", f"expected an action dimension >= 0, got {cfg.dim}")
    if cfg.kind not in ("flip", "prefer"):
        raise ModelError("bias.kind", f"expected flip or prefer, got {cfg.kind!r}")
    if cfg.direction not in (-1, 1):
        raise ModelError("bias.direction", f"expected 1 or -1, got {cfg.direction!r}")
    _probability(cfg.rate, "bias.rate")


def _check_coarse(cfg: CoarseConfig) -> None:
    if not 0.0 < cfg.resolution <= 1.0:
        raise ModelError("coarse.resolution", f"expected a fraction of the action range in (0, 1], "
                         f"got {cfg.resolution!r}")


def _check_quit(cfg: QuitConfig) -> None:
    if cfg.window < 1:
        raise ModelError("quit.window", f"expected a positive integer, got {cfg.window}")


#: Each model's range checks; its config has the right types already.
_CHECKS: dict[str, Callable[[Any], None]] = {
    "delay": _check_delay, "lapses": _check_lapses, "fatigue": _check_fatigue, "bias": _check_bias,
    "coarse": _check_coarse, "quit": _check_quit}


def _as_mapping(name: str, cls: type, value: Any) -> Mapping[str, Any]:
    """A model's spec with its shorthand (``{delay: 8}``, ``{delay: [2, 6]}``, ``{coarse: 0.25}``) spelt out."""
    if isinstance(value, Mapping):
        return value
    if name == "delay":
        if isinstance(value, list) and len(value) == 2:
            return {"k_min": value[0], "k_max": value[1]}
        if isinstance(value, int) and not isinstance(value, bool):
            return {"k_min": value, "k_max": value}
        raise ModelError("delay", f"expected a number of steps, [k_min, k_max] or a mapping, got {value!r}")
    field = _SHORTHAND.get(name)
    if field is None:
        keys = ", ".join(f.name for f in fields(cls))
        raise ModelError(name, f"expected a mapping with the keys {keys}, got {value!r}")
    return {field: value}


def _field_value(name: str, f: Field, v: Any) -> Any:
    """One field's value, type-checked against its default's type."""
    path = f"{name}.{f.name}"
    if isinstance(f.default, bool):
        raise AssertionError("no boolean model fields")
    if isinstance(f.default, int):
        return _integer(v, path, "an integer")
    if isinstance(f.default, float):
        return _number(v, path, "a number")  # ints become floats: {on: 1} and {on: 1.0} hash alike
    if not isinstance(v, str):
        raise ModelError(path, f"expected a string, got {v!r}")
    return v


def parse_model(name: str, value: Any) -> Any:
    """One model's spec (a mapping of its fields, or the shorthand) -> its checked config dataclass."""
    if name not in CONFIGS:
        raise ModelError(name, f"unknown teacher model; expected one of: {', '.join(MODEL_ORDER)}")
    cls = CONFIGS[name]
    known = {f.name: f for f in fields(cls)}
    values: dict[str, Any] = {}
    for key, v in _as_mapping(name, cls, value).items():
        if key not in known:
            raise ModelError(f"{name}.{key}", f"unknown key; expected one of: {', '.join(known)}")
        values[key] = _field_value(name, known[key], v)
    cfg = cls(**values)
    _CHECKS[name](cfg)
    return cfg


def parse_models(spec: Mapping[str, Any] | None) -> dict[str, dict[str, Any]] | None:
    """A model spec as written -> every model with every field, in MODEL_ORDER (None: no model)."""
    if spec is None:
        return None
    if not isinstance(spec, Mapping):
        raise ModelError("(model)", f"expected a mapping from model name ({', '.join(MODEL_ORDER)}) to its "
                         f"settings, got {spec!r}")
    if not spec:
        return None
    for name in spec:
        if name not in CONFIGS:
            raise ModelError(str(name), f"unknown teacher model; expected one of: {', '.join(MODEL_ORDER)}")
    return {name: asdict(parse_model(name, spec[name])) for name in MODEL_ORDER if name in spec}


def model_label(models: Mapping[str, Any] | None) -> str:
    """The ``teacher.model`` tag: model names joined by + in application order, or none."""
    return "+".join(n for n in MODEL_ORDER if n in (models or {})) or "none"


def model_rng(teacher_rng: np.random.Generator, name: str) -> np.random.Generator:
    """The model's own stream: a child of the teacher stream's SeedSequence, keyed by the model's name.

    Nothing is drawn from ``teacher_rng`` (its state does not move), and the
    child depends only on the teacher stream and the model, not on which
    other models are present.
    """
    ss = teacher_rng.bit_generator.seed_seq
    if not isinstance(ss, np.random.SeedSequence):
        raise ValueError("the teacher stream must be seeded from a SeedSequence to spawn model streams")
    child = np.random.SeedSequence(ss.entropy, spawn_key=(*ss.spawn_key, _STREAM_WORD, MODEL_ORDER.index(name)),
                                   pool_size=ss.pool_size)
    return np.random.default_rng(child)


# -- wrappers --------------------------------------------------------------------------------------


class _Wrapper:
    """Shared plumbing: the inner teacher's name, and its error flags passed through or cleared."""

    def __init__(self, inner: Teacher) -> None:
        self.inner = inner
        self.name = inner.name
        self.last_was_error = False
        self.last_flips = 0

    def attach(self, env: Any) -> None:
        attach = getattr(self.inner, "attach", None)
        if callable(attach):
            attach(env)

    def _pass(self, h: np.ndarray | None) -> np.ndarray | None:
        if h is None:
            self.last_was_error, self.last_flips = False, 0
        else:
            self.last_was_error, self.last_flips = self.inner.last_was_error, self.inner.last_flips
        return h


class CoarseTeacher(_Wrapper):
    """An oracle with resolution d' instead of its own d; draws nothing of its own.

    The wrapped oracle is copied (sharing its expert and stream) with the new
    d, so the caller's oracle object is left as it was.
    """

    def __init__(self, inner: Teacher, d_prime: np.ndarray) -> None:
        if not isinstance(inner, OracleTeacher):
            raise ValueError(f"the coarse model needs an oracle teacher, got {inner.name!r}")
        oracle = copy.copy(inner)
        oracle.d = np.broadcast_to(np.asarray(d_prime, np.float64), inner.d.shape).copy()
        super().__init__(oracle)

    def feedback(self, obs: np.ndarray, action: np.ndarray, ctx: FeedbackContext) -> np.ndarray | None:
        return self._pass(self.inner.feedback(obs, action, ctx))


class BiasTeacher(_Wrapper):
    """One uniform per step; when it is below ``rate`` the biased dimension is flipped or set."""

    def __init__(self, inner: Teacher, config: BiasConfig, rng: np.random.Generator) -> None:
        super().__init__(inner)
        self.config, self.rng = config, rng

    def feedback(self, obs: np.ndarray, action: np.ndarray, ctx: FeedbackContext) -> np.ndarray | None:
        u = self.rng.random()
        h = self._pass(self.inner.feedback(obs, action, ctx))
        c = self.config
        if h is None or u >= c.rate or c.dim >= h.shape[0]:
            return h
        biased = h.copy()
        biased[c.dim] = -h[c.dim] if c.kind == "flip" else float(c.direction)
        if not np.array_equal(biased, h):
            self.last_was_error = True
            self.last_flips += int(h[c.dim] != 0 and biased[c.dim] == -h[c.dim])
        return biased


class DelayTeacher(_Wrapper):
    """Asks the inner teacher about the (obs, action) of k steps ago; one uniform per step for k.

    The inner teacher is called once per step, with the old pair and the old
    step's context (a replayed session then gives what was pressed k steps
    earlier). For the first k steps of an episode there is nothing to judge:
    the inner teacher is still called (on the current pair, so its stream
    stays aligned) and its answer dropped.
    """

    def __init__(self, inner: Teacher, config: DelayConfig, rng: np.random.Generator) -> None:
        super().__init__(inner)
        self.config, self.rng = config, rng
        self.history: deque[tuple[np.ndarray, np.ndarray, FeedbackContext]] = deque(maxlen=config.k_max + 1)
        self.episode: int | None = None
        self.last_k = 0

    def feedback(self, obs: np.ndarray, action: np.ndarray, ctx: FeedbackContext) -> np.ndarray | None:
        u = self.rng.random()
        c = self.config
        k = c.k_min + min(int(u * (c.k_max - c.k_min + 1)), c.k_max - c.k_min)
        self.last_k = k
        if ctx.episode != self.episode:
            self.history.clear()
            self.episode = ctx.episode
        self.history.append((np.array(obs, copy=True), np.array(action, copy=True), ctx))
        if k >= len(self.history):
            self.inner.feedback(obs, action, ctx)
            return self._pass(None)
        old_obs, old_action, old_ctx = self.history[-1 - k]
        return self._pass(self.inner.feedback(old_obs, old_action, old_ctx))


class LapsesTeacher(_Wrapper):
    """Attentive or not, a two-state Markov chain; starts attentive; one uniform per step."""

    def __init__(self, inner: Teacher, config: LapsesConfig, rng: np.random.Generator) -> None:
        super().__init__(inner)
        self.config, self.rng = config, rng
        self.attentive = True

    def feedback(self, obs: np.ndarray, action: np.ndarray, ctx: FeedbackContext) -> np.ndarray | None:
        u = self.rng.random()
        h = self.inner.feedback(obs, action, ctx)
        attentive = self.attentive
        # the state for the next step: stay with probability on (attentive) / off (inattentive)
        self.attentive = (u < self.config.on) if attentive else (u >= self.config.off)
        return self._pass(h if attentive else None)


def fatigue_factor(given: int | np.ndarray, half_life: float) -> float | np.ndarray:
    """The rate multiplier after ``given`` feedback events: 0.5 ** (given / half_life)."""
    return 0.5 ** (np.asarray(given, np.float64) / half_life)


class FatigueTeacher(_Wrapper):
    """Passes the inner teacher's feedback with probability fatigue_factor(given); one uniform per step."""

    def __init__(self, inner: Teacher, config: FatigueConfig, rng: np.random.Generator) -> None:
        super().__init__(inner)
        self.config, self.rng = config, rng
        self.given = 0

    def feedback(self, obs: np.ndarray, action: np.ndarray, ctx: FeedbackContext) -> np.ndarray | None:
        u = self.rng.random()
        h = self.inner.feedback(obs, action, ctx)
        if h is None or u >= fatigue_factor(self.given, self.config.half_life):
            return self._pass(None)
        self.given += 1
        return self._pass(h)


class QuitTeacher(_Wrapper):
    """Silent for the rest of the run once the mean of the last ``window`` returns reaches the threshold."""

    def __init__(self, inner: Teacher, config: QuitConfig) -> None:
        super().__init__(inner)
        self.config = config
        self.quit_at: int | None = None
        """The episode from which the teacher gave up (None while it still teaches)."""

    def feedback(self, obs: np.ndarray, action: np.ndarray, ctx: FeedbackContext) -> np.ndarray | None:
        h = self.inner.feedback(obs, action, ctx)
        c, past = self.config, ctx.past_returns
        if self.quit_at is None and len(past) >= c.window and float(np.mean(past[-c.window:])) >= c.threshold:
            self.quit_at = ctx.episode
        return self._pass(None if self.quit_at is not None else h)


def apply_models(teacher: Teacher, models: Mapping[str, Mapping[str, Any]] | None, rng: np.random.Generator,
                 action_span: np.ndarray | None = None) -> Teacher:
    """Wrap ``teacher`` in the resolved ``models`` (see ``parse_models``), innermost first.

    ``rng`` is the teacher stream (model streams are spawned from it, nothing
    is drawn); ``action_span`` (high - low) turns the coarse model's fraction
    into d'.
    """
    for name in MODEL_ORDER:
        if not models or name not in models:
            continue
        cfg = CONFIGS[name](**models[name])
        if name == "coarse":
            if action_span is None:
                raise ValueError("the coarse model needs the action range")
            teacher = CoarseTeacher(teacher, cfg.resolution * np.asarray(action_span, np.float64))
        elif name == "bias":
            teacher = BiasTeacher(teacher, cfg, model_rng(rng, name))
        elif name == "delay":
            teacher = DelayTeacher(teacher, cfg, model_rng(rng, name))
        elif name == "lapses":
            teacher = LapsesTeacher(teacher, cfg, model_rng(rng, name))
        elif name == "fatigue":
            teacher = FatigueTeacher(teacher, cfg, model_rng(rng, name))
        else:
            teacher = QuitTeacher(teacher, cfg)
    return teacher
