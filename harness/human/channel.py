"""One participant's browser page as the teaching session's display: frames out, key events in.

The session runs in its own worker thread (harness/human/server.py), through ``run_session`` as a window
session does; its teacher calls ``pump``, ``show`` and ``tick`` on a BrowserDisplay as it would on the
window. The websocket handler (asyncio) hands each message in with ``receive``, stamped with
``time.monotonic_ns()`` on arrival, and sends what its ``Connection`` holds.

The worker never waits for a client: a frame not yet sent is replaced by the next (frames are dropped,
key events never), the status is the latest only, and other messages sit in a bounded queue. A page that
is gone pauses the session (its held keys released, as when a window loses focus); one that comes back
within ``resume_seconds`` finds it paused where it was (the env has not stepped since) and Space resumes
it; later, the run ends as a dropout (harness/human/teach.py: ABORTS).

Frames are PNG: lossless, so what the page shows is the env's frame exactly (a screenshot or a replay
compares pixels), and these renders (flat colours) compress to tens of kilobytes, near JPEG's size
without its ringing on the edges the participant judges by.
"""

from __future__ import annotations

import asyncio
import dataclasses
import io
import json
import queue
import struct
import threading
import time
from collections import deque
from dataclasses import dataclass
from typing import Any

import numpy as np
from PIL import Image

from harness.human.controls import KeyControls
from harness.human.keymap import CONTROL_LINES, DOM_COMMANDS, KeyMap, dom_codes, key_label
from harness.human.session import FeedbackEvent, KeyInput
from harness.human.teacher import HumanTeacher
from harness.human.window import View
from harness.teachers.base import FeedbackContext

#: Before each frame's PNG bytes: the frame id, a big-endian unsigned 32-bit integer.
FRAME_HEADER = struct.Struct(">I")
#: zlib level 1: a 600 x 400 frame in a few milliseconds; higher levels save little on these renders.
PNG_LEVEL = 1
#: Key events waiting for the session's next step beyond this are refused (no person types that fast).
MAX_PENDING = 4096
#: Frame ids remembered with the step they showed (a key event names the frame on screen).
FRAMES_KEPT = 4096


class MessageError(ValueError):
    """A message from the page that is not one of the protocol's; the message is one line."""


# -- the protocol ---------------------------------------------------------------------------------------

def _number(msg: dict[str, Any], key: str, *, optional: bool = False) -> float | None:
    value = msg.get(key)
    if value is None and optional:
        return None
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise MessageError(f"{msg.get('type')} message: {key}: expected a number, got {value!r}")
    return float(value)


def _integer(msg: dict[str, Any], key: str, low: int) -> int:
    value = msg.get(key)
    if isinstance(value, bool) or not isinstance(value, int) or value < low:
        raise MessageError(f"{msg.get('type')} message: {key}: expected an integer >= {low}, got {value!r}")
    return value


#: The messages a page sends, and the keys each must have.
MESSAGES = {"key": ("code", "down", "seq", "frame", "t", "shown"), "pong": ("id",), "blur": (), "consent": ()}


def parse_message(text: str | bytes | None) -> dict[str, Any]:
    """A page's message, checked; a one-line MessageError saying what was wrong and what was expected."""
    if not isinstance(text, str):
        raise MessageError("expected a JSON text message, got a binary one")
    try:
        msg = json.loads(text)
    except json.JSONDecodeError as exc:
        raise MessageError(f"not JSON ({exc.msg} at column {exc.colno}); expected an object with a type: "
                           f"{', '.join(MESSAGES)}") from None
    kind = msg.get("type") if isinstance(msg, dict) else None
    if kind not in MESSAGES:
        raise MessageError(f"unknown message type {kind!r}; expected one of: {', '.join(MESSAGES)}")
    missing = [k for k in MESSAGES[kind] if k not in msg]
    if missing:
        raise MessageError(f"{kind} message: missing {', '.join(missing)}; expected the keys "
                           f"{', '.join(MESSAGES[kind])}")
    if kind == "key":
        if not isinstance(msg["code"], str) or not 0 < len(msg["code"]) <= 32:
            raise MessageError(f"key message: code: expected a KeyboardEvent.code string, got {msg['code']!r}")
        if not isinstance(msg["down"], bool):
            raise MessageError(f"key message: down: expected true or false, got {msg['down']!r}")
        _integer(msg, "seq", 0)
        _integer(msg, "frame", -1)
        _number(msg, "t")
        _number(msg, "shown", optional=True)
    elif kind == "pong":
        _integer(msg, "id", 0)
    return msg


@dataclass(frozen=True)
class Inbound:
    """A checked message as the server received it."""

    msg: dict[str, Any]
    server_ns: int
    """``time.monotonic_ns()`` on arrival."""
    rtt: float | None
    """The round trip last measured then (seconds)."""


def status_of(view: View) -> dict[str, Any]:
    """What the page draws beside the frame: the window's View as JSON (the keys' lines included)."""
    keys = [{"key": key_label(k), "value": value, "quantity": a.quantity, "meaning": meaning}
            for a in view.keymap.axes
            for k, value, meaning in ((a.minus_key, "-1", a.minus_meaning), (a.plus_key, "+1", a.plus_meaning))]
    controls = [line for line in CONTROL_LINES if view.skippable or not line.startswith("Enter")]
    return {"type": "status", "title": view.title, "subtitle": view.subtitle, "episode": view.episode,
            "episodes": view.episodes, "step": view.step, "episode_return": round(view.episode_return, 3),
            "h": None if view.h is None else [float(x) for x in view.h], "given": view.given,
            "rate": round(view.rate, 4), "last_return": view.last_return, "last_rate": view.last_rate,
            "last_eval": view.last_eval, "fps": view.fps, "paused": view.paused, "source": view.source,
            "message": view.message, "keys": keys, "controls": controls}


def encode_frame(frame_id: int, frame: np.ndarray) -> bytes:
    """The binary message of one frame: FRAME_HEADER then the PNG."""
    buf = io.BytesIO()
    Image.fromarray(np.ascontiguousarray(np.asarray(frame)[..., :3])).save(buf, format="PNG",
                                                                           compress_level=PNG_LEVEL)
    return FRAME_HEADER.pack(frame_id) + buf.getvalue()


# -- one websocket ------------------------------------------------------------------------------------

class Connection:
    """What one websocket has yet to send: the newest frame, the newest status, other messages in order.

    Written by the worker thread, read by the connection's sender task (``batch``); bounded, so a client
    that reads slowly or not at all costs only its own frames.
    """

    def __init__(self, loop: asyncio.AbstractEventLoop, max_messages: int = 64) -> None:
        self._loop = loop
        self._lock = threading.Lock()
        self._frame: bytes | None = None
        self._status: str | None = None
        self._messages: deque[str] = deque(maxlen=max_messages)
        self.wake = asyncio.Event()
        self.frames_dropped = 0
        """Frames replaced before they were sent."""
        self.messages_dropped = 0
        self.closing: str | None = None
        """Set when the server ends this connection (another page took the session over): why."""

    def _notify(self) -> None:
        try:
            self._loop.call_soon_threadsafe(self.wake.set)
        except RuntimeError:  # the server's loop is closed: nobody to send to
            pass

    def put_frame(self, data: bytes) -> None:
        with self._lock:
            if self._frame is not None:
                self.frames_dropped += 1
            self._frame = data
        self._notify()

    def put_status(self, text: str) -> None:
        with self._lock:
            self._status = text
        self._notify()

    def put_message(self, text: str) -> None:
        with self._lock:
            if len(self._messages) == self._messages.maxlen:
                self.messages_dropped += 1
            self._messages.append(text)
        self._notify()

    def close(self, reason: str) -> None:
        self.closing = reason
        self._notify()

    def batch(self) -> list[str | bytes]:
        """Everything waiting, in the order to send it: messages, then the status, then the frame."""
        with self._lock:
            out: list[str | bytes] = list(self._messages)
            self._messages.clear()
            if self._status is not None:
                out.append(self._status)
            if self._frame is not None:
                out.append(self._frame)
            self._status = self._frame = None
        return out


# -- the display ------------------------------------------------------------------------------------

class BrowserDisplay:
    """A participant's page as the session's display (the Display protocol of harness/human/teacher.py).

    One per participant, kept across their pages (a reload attaches a new Connection) and their phases
    (each phase's BrowserTeacher records into it with ``record_into``).
    """

    def __init__(self, resume_seconds: float, clock: Any = time.monotonic) -> None:
        self.resume_seconds = resume_seconds
        self._clock = clock
        self._lock = threading.Lock()
        self._conn: Connection | None = None
        self._away_since: float | None = clock()
        self._inbox: queue.SimpleQueue[Inbound] = queue.SimpleQueue()
        self.rtt: float | None = None
        """The round trip last measured (seconds)."""
        self.at: tuple[int, int] = (1, 0)
        """(episode, step) the session is at: the step a key event pumped now reaches."""
        self.stopping = threading.Event()
        """Set by the server when it stops: the session ends at its next step (server_stopped)."""
        self._frame_id = -1
        self._last_frame: np.ndarray | None = None
        self._last_bytes: bytes | None = None
        self._frames: dict[int, tuple[int, int]] = {}
        self._status: str | None = None
        self._recorder: BrowserTeacher | None = None
        self._codes: tuple[KeyMap | None, dict[str, str]] = (None, {})
        self._last_tick: float | None = None
        self.frames_sent = 0

    # -- the server's side (asyncio) --

    @property
    def connected(self) -> bool:
        return self._conn is not None

    def attach(self, conn: Connection) -> None:
        """A page connected: it takes the session over (an older page of the same participant is closed)
        and gets the frame and status now on screen."""
        with self._lock:
            old, self._conn, self._away_since = self._conn, conn, None
            last, status = self._last_bytes, self._status
        if old is not None and old is not conn:
            old.close("the session was opened in another page")
        if status is not None:
            conn.put_status(status)
        if last is not None:
            conn.put_frame(last)

    def detach(self, conn: Connection) -> None:
        with self._lock:
            if self._conn is conn:
                self._conn, self._away_since = None, self._clock()

    def receive(self, msg: dict[str, Any], server_ns: int) -> None:
        """A checked key or blur message for the session (MessageError when too many are waiting)."""
        if self._inbox.qsize() >= MAX_PENDING:
            raise MessageError(f"more than {MAX_PENDING} key events wait for the session's next step; "
                               "expected at most a few per step")
        self._inbox.put(Inbound(msg, server_ns, self.rtt))

    def message(self, payload: dict[str, Any]) -> None:
        """A message for the page now connected (none: dropped, the page asks again on connecting)."""
        conn = self._conn
        if conn is not None:
            conn.put_message(json.dumps(payload))

    # -- the session's side (its worker thread) --

    def record_into(self, teacher: BrowserTeacher) -> None:
        """The phase whose teacher records the key events from now on."""
        self._recorder = teacher

    def _code_names(self, keymap: KeyMap) -> dict[str, str]:
        if self._codes[0] is not keymap:
            self._codes = (keymap, dom_codes(keymap))
        return self._codes[1]

    def pump(self, controls: KeyControls) -> None:
        names = self._code_names(controls.keymap)
        while True:
            try:
                item = self._inbox.get_nowait()
            except queue.Empty:
                break
            self._apply(item, controls, names, time.monotonic_ns())
        if self.stopping.is_set():
            controls.stop = controls.stop or "server_stopped"
        with self._lock:
            away = None if self._away_since is None else self._clock() - self._away_since
        if away is not None:
            controls.release_all()
            controls.tapped.clear()
            controls.paused = True
            if away > self.resume_seconds:
                controls.stop = controls.stop or "dropout"

    def _apply(self, item: Inbound, controls: KeyControls, names: dict[str, str], now_ns: int) -> None:
        msg = item.msg
        if msg["type"] == "blur":
            controls.release_all()
            return
        code, down = msg["code"], msg["down"]
        key: str | None = names.get(code)
        if key is not None:
            if down:
                controls.press(key)
            else:
                controls.release(key)
        elif code in DOM_COMMANDS:
            key = DOM_COMMANDS[code]
            if down:
                controls.command(key)
        recorder = self._recorder
        if recorder is None:
            return
        origin = recorder.origin_ns or 0
        recorder.record(KeyInput(code, down, int(msg["seq"]), int(msg["frame"]), float(msg["t"]),
                                 None if msg["shown"] is None else float(msg["shown"]), item.server_ns - origin,
                                 now_ns - origin, item.rtt, self._frames.get(int(msg["frame"])), self.at, key),
                        is_press=down and key in controls.feedback_keys)

    def show(self, frame: np.ndarray | None, view: View) -> None:
        if frame is not None and frame is not self._last_frame:
            self._frame_id += 1
            data = encode_frame(self._frame_id, frame)
            self._frames[self._frame_id] = (view.episode, view.step)
            if len(self._frames) > FRAMES_KEPT:
                del self._frames[next(iter(self._frames))]
            with self._lock:
                self._last_frame, self._last_bytes, conn = frame, data, self._conn
            if conn is not None:
                conn.put_frame(data)
                self.frames_sent += 1
        status = json.dumps({**status_of(view), "frame": self._frame_id})
        if status != self._status:
            with self._lock:
                self._status, conn = status, self._conn
            if conn is not None:
                conn.put_status(status)

    def tick(self, fps: float) -> None:
        """Wait out the rest of this step's 1/fps seconds (as pygame's Clock.tick)."""
        now = time.monotonic()
        last = now if self._last_tick is None else self._last_tick
        wait = last + 1.0 / fps - now
        if wait > 0:
            time.sleep(wait)
        self._last_tick = now + max(wait, 0.0)


# -- the teacher ------------------------------------------------------------------------------------

class BrowserTeacher(HumanTeacher):
    """HumanTeacher on a BrowserDisplay: the same loop, plus each key event's timings and latencies."""

    source_kind = "browser"

    def __init__(self, window: BrowserDisplay, controls: KeyControls, **kw: Any) -> None:
        super().__init__(window, controls, **kw)
        self.display = window
        self.origin_ns = time.monotonic_ns()
        self._presses: dict[str, tuple[int, float | None]] = {}
        window.record_into(self)

    def record(self, key_input: KeyInput, is_press: bool) -> None:
        """A key event, pumped at the session's current step."""
        self.inputs.append(key_input)
        if is_press and key_input.key is not None:
            self._presses[key_input.key] = (key_input.seq, key_input.display_to_key)

    def feedback(self, obs: np.ndarray, action: np.ndarray, ctx: FeedbackContext) -> np.ndarray | None:
        self.display.at = (ctx.episode, ctx.step)
        return super().feedback(obs, action, ctx)

    def feedback_event(self, ctx: FeedbackContext, h: np.ndarray) -> FeedbackEvent:
        event = super().feedback_event(ctx, h)
        latency = None
        if self.source is None:  # the participant's keys, not the demo's oracle
            keys = [a.plus_key if h[a.dim] > 0 else a.minus_key for a in self.controls.keymap.axes if h[a.dim]]
            newest = max((self._presses[k] for k in keys if k in self._presses), default=None,
                         key=lambda press: press[0])
            latency = None if newest is None else newest[1]
        return dataclasses.replace(event, latency=latency, rtt=self.display.rtt)
