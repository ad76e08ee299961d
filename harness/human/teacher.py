"""HumanTeacher: corrective feedback from the keyboard while the env plays on a display.

Per step the loop asks ``feedback``; the teacher renders the env's frame
(the loop's own training env, made with render_mode="rgb_array" and handed
over through ``attach``), reads the key events, blocks while paused (the env
does not step), paces the session at ``controls.fps`` and records every
nonzero h with its wall time. Esc (or closing the window) raises EndSession:
the loop keeps every finished episode and returns.

The display is the pygame window (harness/human/window.py) or a participant's browser page
(harness/human/channel.py): anything with ``pump``, ``show`` and ``tick`` (``Display``).
"""

from __future__ import annotations

import datetime as dt
import threading
import time
from collections.abc import Callable
from typing import Protocol

import gymnasium as gym
import numpy as np

from harness.human.controls import KeyControls
from harness.human.session import FeedbackEvent, KeyInput
from harness.human.window import View
from harness.teachers.base import EndSession, FeedbackContext, Teacher

#: How often the paused window redraws and reads the keyboard.
PAUSED_FPS = 30
#: gymnasium's renderers draw with pygame, which is not thread-safe (the first frame calls pygame.init()), and a
#: browser study renders one session a thread: one frame at a time, process-wide.
RENDER_LOCK = threading.Lock()


class Display(Protocol):
    """Where a session's frames go and its key events come from."""

    def pump(self, controls: KeyControls) -> None:
        """Feed the key events that arrived since the last call into ``controls``."""

    def show(self, frame: np.ndarray | None, view: View) -> None:
        """Show ``frame`` (the env's, or None) and what ``view`` says."""

    def tick(self, fps: float) -> None:
        """Wait out the rest of this step's 1/fps seconds."""


class HumanTeacher:
    """The Teacher protocol on a person's keys; ``source`` (the demo's oracle) can give h instead.

    One Controls object may be shared by several teachers (the phases of a
    session): the held keys and the speed carry over, and each phase starts
    paused.
    """

    last_was_error = False  # a person's mistakes are not known to be mistakes
    last_flips = 0
    source_kind = "window"
    """Session.source: where the participant sat."""

    def __init__(self, window: Display, controls: KeyControls, *, title: str = "", subtitle: str = "",
                 episodes: int | None = None, message: str = "Space: start", source: Teacher | None = None,
                 source_label: str = "you (keyboard)", name: str = "human",
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.window, self.controls, self.source = window, controls, source
        self.name = name
        self.view = View(controls.keymap, title=title, subtitle=subtitle, episodes=episodes, message=message,
                         source=source_label, skippable=controls.allow_skip)
        self.env: gym.Env | None = None
        self.events: list[FeedbackEvent] = []
        self.inputs: list[KeyInput] = []
        """Key events with their timings (a browser's; the window records none)."""
        self.origin_ns: int | None = None
        """The zero of the inputs' server times (a browser's)."""
        self.started_at = dt.datetime.now(dt.UTC).isoformat(timespec="seconds")
        self.start_fps = controls.fps
        self._clock = clock
        self._t0 = clock()
        self._episode = 0

    def attach(self, env: gym.Env) -> None:
        """The loop's training env; it must render rgb_array frames and fit the key map."""
        if env.render_mode != "rgb_array":
            raise ValueError("the human teacher needs the training env made with render_mode='rgb_array' "
                             "(train(..., render_mode='rgb_array'))")
        dims = int(np.prod(env.action_space.shape))
        if dims != self.controls.keymap.act_dim:
            raise ValueError(f"the key map has {self.controls.keymap.act_dim} action dimensions, the env {dims}")
        self.env = env

    def on_episode(self, record) -> None:
        """Called with each finished EpisodeRecord (the CLI wires it to train's on_episode)."""
        self.view.last_return = record.train_return
        self.view.last_rate = record.feedback_count / max(record.steps, 1)
        if record.eval_return is not None:
            self.view.last_eval = record.eval_return

    def feedback(self, obs: np.ndarray, action: np.ndarray, ctx: FeedbackContext) -> np.ndarray | None:
        if self.env is None:
            raise RuntimeError("HumanTeacher.feedback before attach(env): pass it to train(..., teacher=...)")
        view, controls = self.view, self.controls
        if ctx.episode != self._episode:
            self._episode, view.given = ctx.episode, 0
        view.episode, view.step, view.episode_return = ctx.episode, ctx.step, ctx.episode_return
        self.window.pump(controls)
        with RENDER_LOCK:
            frame = self.env.render()
        while controls.paused and controls.stop is None:
            view.paused, view.fps, view.h = True, controls.fps, None
            self.window.show(frame, view)
            self.window.tick(PAUSED_FPS)
            self.window.pump(controls)
        view.paused = False
        if controls.stop is not None:
            raise EndSession(controls.stop)
        h = self.source.feedback(obs, action, ctx) if self.source is not None else controls.feedback()
        controls.step_done()
        given = h is not None and bool(np.any(h))
        view.h, view.fps = (h if given else None), controls.fps
        if h is not None and given:
            view.given += 1
            self.events.append(self.feedback_event(ctx, h))
        self.window.show(frame, view)
        self.window.tick(controls.fps)
        return np.asarray(h, np.float32) if given else None

    def feedback_event(self, ctx: FeedbackContext, h: np.ndarray) -> FeedbackEvent:
        """The record of a step's nonzero h (a browser's teacher adds the latencies it measured)."""
        return FeedbackEvent(ctx.episode, ctx.step, tuple(float(x) for x in h), self._clock() - self._t0)
