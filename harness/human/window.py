"""The teaching window: pygame's keys (Controls), what to draw (View), drawing (compose), the display (Window).

Controls keeps the set of held keys (harness/human/controls.py) from KEYDOWN/KEYUP events; it never
polls ``pygame.key.get_pressed()``, which does not see events posted to the
queue, so headless tests (SDL_VIDEODRIVER=dummy) drive it like a keyboard.
``compose`` draws onto any surface, so a test can save a screenshot of an
offscreen surface without a display.
"""

from __future__ import annotations

import logging
import os
import sys
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np

from harness.human.controls import KeyControls
from harness.human.keymap import CONTROL_LINES, KeyMap, key_label

log = logging.getLogger(__name__)

#: Left column: the env frame (scaled to fit), then the key map below it; right column: the overlay panel.
FRAME_BOX = (600, 420)
PANEL_W = 460
WINDOW_SIZE = (FRAME_BOX[0] + PANEL_W, 640)
#: Room left around a scaled-down window on a small screen (title bar, panels of the desktop).
SCREEN_MARGIN = (40, 80)

# Okabe-Ito colours (colour-blind safe): blue for -1, orange for +1, on dark backgrounds.
MINUS_COLOUR = (86, 180, 233)
PLUS_COLOUR = (230, 159, 0)
TEXT = (240, 240, 240)
MUTED = (185, 185, 190)
PANEL_BG = (22, 24, 32)
BG = (40, 42, 50)


class HumanUIError(RuntimeError):
    """The window cannot be used (no pygame, no display); the message says what to do."""


def require_pygame() -> ModuleType:
    """pygame, or a one-line HumanUIError saying how to install it."""
    os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")  # pygame prints a banner on import otherwise
    try:
        import pygame  # after PYGAME_HIDE_SUPPORT_PROMPT; not installed: the error below
    except ImportError:
        raise HumanUIError("pygame is not installed; the human teacher needs it for its window "
                           "(.venv/bin/pip install pygame-ce)") from None
    return pygame


@dataclass
class Controls(KeyControls):
    """KeyControls fed by pygame's events (``handle``); needs pygame."""

    def __post_init__(self) -> None:
        pg = require_pygame()
        self._pg = pg
        self._names = {pg.key.key_code(n): n for n in self.feedback_keys}
        self._commands = {pg.K_SPACE: "pause", pg.K_ESCAPE: "esc", pg.K_RETURN: "skip", pg.K_KP_ENTER: "skip",
                          **dict.fromkeys((pg.K_PLUS, pg.K_EQUALS, pg.K_KP_PLUS), "faster"),
                          **dict.fromkeys((pg.K_MINUS, pg.K_KP_MINUS, pg.K_UNDERSCORE), "slower")}

    def handle(self, event: Any) -> None:
        pg = self._pg
        if event.type == pg.KEYDOWN:
            name = self._names.get(event.key)
            if name is not None:
                self.press(name)
            elif event.key in self._commands:
                self.command(self._commands[event.key])
        elif event.type == pg.KEYUP:
            name = self._names.get(event.key)
            if name is not None:
                self.release(name)
        elif event.type == pg.QUIT:
            self.command("closed")
        elif event.type == getattr(pg, "WINDOWFOCUSLOST", None):
            self.release_all()


@dataclass
class View:
    """Everything the window shows besides the env frame."""

    keymap: KeyMap
    title: str = ""
    subtitle: str = ""
    episode: int = 1
    episodes: int | None = None
    step: int = 0
    episode_return: float = 0.0
    h: np.ndarray | None = None
    """The feedback given this step (None: none)."""
    given: int = 0
    """Steps with feedback so far this episode."""
    last_return: float | None = None
    last_rate: float | None = None
    last_eval: float | None = None
    fps: float = 20.0
    paused: bool = False
    source: str = "you (keyboard)"
    """Who gives the feedback shown: you, or the oracle in the demo."""
    message: str = ""
    """Shown under PAUSED (what Space starts)."""
    skippable: bool = False
    """Whether Enter skips the rest of this phase (then the window says so)."""

    @property
    def rate(self) -> float:
        return self.given / (self.step + 1)


class Fonts:
    """The window's fonts (pygame's default font; sizes chosen for legibility at 100 % scaling)."""

    def __init__(self) -> None:
        pg = require_pygame()
        pg.font.init()
        self.title = pg.font.Font(None, 40)
        self.body = pg.font.Font(None, 31)
        self.small = pg.font.Font(None, 26)
        self.banner = pg.font.Font(None, 88)


def compose(surface: Any, frame: np.ndarray | None, view: View, fonts: Fonts) -> None:
    """Draw the whole window onto ``surface`` (the display, or an offscreen Surface for a screenshot)."""
    pg = require_pygame()
    surface.fill(BG)
    fw, fh = FRAME_BOX
    if frame is not None:
        img = pg.surfarray.make_surface(np.ascontiguousarray(np.asarray(frame)[..., :3].swapaxes(0, 1)))
        scale = min(fw / img.get_width(), fh / img.get_height())
        size = (max(1, round(img.get_width() * scale)), max(1, round(img.get_height() * scale)))
        img = pg.transform.smoothscale(img, size)
        surface.blit(img, ((fw - size[0]) // 2, (fh - size[1]) // 2))
    if view.paused:
        band = pg.Surface((fw, 170), pg.SRCALPHA)
        band.fill((0, 0, 0, 200))
        surface.blit(band, (0, fh // 2 - 85))
        _centre(surface, fonts.banner, "PAUSED", TEXT, fw // 2, fh // 2 - 38)
        _centre(surface, fonts.body, view.message or "Space: resume", TEXT, fw // 2, fh // 2 + 30)
    _draw_keys(surface, view, fonts, 0, fh)
    _draw_panel(surface, view, fonts, fw)


def _centre(surface: Any, font: Any, text: str, colour: tuple, x: int, y: int) -> None:
    img = font.render(text, True, colour)
    surface.blit(img, (x - img.get_width() // 2, y - img.get_height() // 2))


def _text(surface: Any, font: Any, text: str, colour: tuple, x: int, y: int, width: int | None = None) -> int:
    """Draw ``text`` (word-wrapped to ``width`` pixels if given); returns the y of the next line."""
    for line in _wrap(font, text, width) if width else [text]:
        surface.blit(font.render(line, True, colour), (x, y))
        y += font.get_linesize() + 4
    return y


def _wrap(font: Any, text: str, width: int) -> list[str]:
    """Greedy word wrap by rendered width (a word longer than the width gets a line of its own)."""
    lines: list[str] = []
    for word in text.split():
        if lines and font.size(f"{lines[-1]} {word}")[0] <= width:
            lines[-1] = f"{lines[-1]} {word}"
        else:
            lines.append(word)
    return lines or [""]


def _draw_keys(surface: Any, view: View, fonts: Fonts, x0: int, y0: int) -> None:
    """Below the frame: what each key asks for in this env, then the session keys."""
    pg = require_pygame()
    w, h = FRAME_BOX[0], WINDOW_SIZE[1] - y0
    pg.draw.rect(surface, PANEL_BG, (x0, y0, w, h))
    x, y = x0 + 14, y0 + 10
    for a in view.keymap.axes:
        for key, value, meaning, colour in ((a.minus_key, "-1", a.minus_meaning, MINUS_COLOUR),
                                            (a.plus_key, "+1", a.plus_meaning, PLUS_COLOUR)):
            label = f"{key_label(key)}:"
            surface.blit(fonts.small.render(label, True, colour), (x, y))
            y = _text(surface, fonts.small, f"{value} {a.quantity}, {meaning}", TEXT, x + 72, y, w - 100)
    y += 4
    pg.draw.line(surface, MUTED, (x, y), (w - 14, y))
    y += 8
    for line in CONTROL_LINES:
        if line.startswith("Enter") and not view.skippable:
            continue
        y = _text(surface, fonts.small, line, MUTED, x, y, w - 28)


def _draw_panel(surface: Any, view: View, fonts: Fonts, x0: int) -> None:
    pg = require_pygame()
    pg.draw.rect(surface, PANEL_BG, (x0, 0, PANEL_W, WINDOW_SIZE[1]))
    pg.draw.line(surface, MUTED, (x0, 0), (x0, WINDOW_SIZE[1]))
    x, y, width = x0 + 18, 14, PANEL_W - 30
    y = _text(surface, fonts.title, view.title, TEXT, x, y, width)
    if view.subtitle:
        y = _text(surface, fonts.small, view.subtitle, MUTED, x, y, width)
    y += 8
    of = f" / {view.episodes}" if view.episodes else ""
    lines = [
        f"Episode {view.episode}{of} · step {view.step}",
        f"Return so far: {view.episode_return:.1f}",
        f"Feedback: {view.rate:.0%} of steps ({view.given})",
    ]
    if view.last_return is not None:
        lines.append(f"Last episode: {view.last_return:.1f}, feedback {view.last_rate or 0.0:.0%}")
    if view.last_eval is not None:
        lines.append(f"Last greedy evaluation: {view.last_eval:.1f}")
    lines.append(f"Speed: {view.fps:g} steps/s")
    for line in lines:
        y = _text(surface, fonts.body, line, TEXT, x, y, width)
    y += 10
    y = _text(surface, fonts.body, f"Feedback now, from {view.source}:", TEXT, x, y, width)
    h = view.h if view.h is not None else np.zeros(view.keymap.act_dim)
    for a in view.keymap.axes:
        y = _text(surface, fonts.small, a.quantity, MUTED, x, y)
        y = _draw_cells(surface, fonts, x, y, a, float(h[a.dim])) + 8


def _draw_cells(surface: Any, fonts: Fonts, x: int, y: int, a: Any, value: float) -> int:
    """Three cells -1 / 0 / +1; the one given is filled, the others outlined."""
    pg = require_pygame()
    cw, ch, gap = 132, 38, 8
    cells = ((-1.0, f"{key_label(a.minus_key)} -1", MINUS_COLOUR), (0.0, "0", MUTED),
             (1.0, f"+1 {key_label(a.plus_key)}", PLUS_COLOUR))
    for i, (v, label, colour) in enumerate(cells):
        rect = pg.Rect(x + i * (cw + gap), y, cw, ch)
        active = v == value
        if active:
            pg.draw.rect(surface, colour, rect, border_radius=6)
        pg.draw.rect(surface, colour, rect, width=2, border_radius=6)
        img = fonts.body.render(label, True, (0, 0, 0) if active else colour)
        surface.blit(img, (rect.centerx - img.get_width() // 2, rect.centery - img.get_height() // 2))
    return y + ch


def fit_scale(window: tuple[int, int], screen: tuple[int, int] | None,
              margin: tuple[int, int] = SCREEN_MARGIN) -> float:
    """The factor (at most 1) that fits ``window`` on ``screen`` with ``margin`` to spare; 1 if unknown."""
    if not screen or screen[0] <= 0 or screen[1] <= 0:
        return 1.0
    room = (max(screen[0] - margin[0], screen[0] // 2), max(screen[1] - margin[1], screen[1] // 2))
    return min(1.0, room[0] / window[0], room[1] / window[1])


class Window:
    """The pygame display: pumps events into Controls, shows frames, paces the session.

    Everything is drawn at WINDOW_SIZE on ``surface``; on a screen too small
    for it (1024 x 768) the display is opened smaller and each frame is scaled
    down onto it, so the whole window stays on screen.
    """

    def __init__(self, title: str) -> None:
        pg = require_pygame()
        self._pg = pg
        sizes = pg.display.get_desktop_sizes() if hasattr(pg.display, "get_desktop_sizes") else []
        self.scale = fit_scale(WINDOW_SIZE, sizes[0] if sizes else None)
        size = (round(WINDOW_SIZE[0] * self.scale), round(WINDOW_SIZE[1] * self.scale))
        try:
            self.display = pg.display.set_mode(size)
        except pg.error as exc:
            raise HumanUIError(f"cannot open a window: {exc}") from None
        self.surface = self.display if self.scale == 1.0 else pg.Surface(WINDOW_SIZE)
        pg.display.set_caption(title)
        self.fonts = Fonts()
        self.clock = pg.time.Clock()

    def pump(self, controls: KeyControls) -> None:
        if not isinstance(controls, Controls):
            raise TypeError("the window reads pygame's key events: pass it a harness.human.window.Controls")
        for event in self._pg.event.get():
            controls.handle(event)

    def show(self, frame: np.ndarray | None, view: View) -> None:
        compose(self.surface, frame, view, self.fonts)
        if self.surface is not self.display:
            self._pg.transform.smoothscale(self.surface, self.display.get_size(), self.display)
        self._pg.display.flip()

    def tick(self, fps: float) -> None:
        """Wait out the rest of this step's 1/fps seconds."""
        self.clock.tick(fps)

    def screenshot(self, path: Path) -> None:
        self._pg.image.save(self.surface, str(path))

    def close(self) -> None:
        self._pg.display.quit()


@contextmanager
def _sdl_output_to_log() -> Iterator[None]:
    """SDL and its back ends (libwayland, pulse) print probe failures straight to fd 2; log them instead."""
    sys.stderr.flush()
    saved = os.dup(2)
    with tempfile.TemporaryFile() as tmp:
        os.dup2(tmp.fileno(), 2)
        try:
            yield
        finally:
            os.dup2(saved, 2)
            os.close(saved)
            tmp.seek(0)
            text = tmp.read().decode(errors="replace").strip()
            if text:
                log.debug("SDL said: %s", text)


def open_window(title: str = "ppmp teach") -> Window:
    """The window, or a one-line HumanUIError when there is no pygame or no display to open it on."""
    pg = require_pygame()
    wanted = os.environ.get("SDL_VIDEODRIVER", "")
    try:
        with _sdl_output_to_log():
            pg.display.init()
            # Everything else now, quietly: gymnasium's render calls pygame.init() on its first frame.
            pg.init()
    except pg.error as exc:
        raise HumanUIError(f"cannot open a window: SDL says {str(exc) or 'no video device'!r} (no display? run "
                           "in a desktop session, or set SDL_VIDEODRIVER=dummy for a headless test)") from None
    driver = pg.display.get_driver()
    if driver in ("offscreen", "dummy") and driver not in wanted.split(","):
        pg.display.quit()
        raise HumanUIError(f"no display: SDL found no screen for the window and fell back to its {driver!r} "
                           "driver; run `ppmp teach` in a desktop session (DISPLAY or WAYLAND_DISPLAY set), or "
                           "set SDL_VIDEODRIVER=dummy for a headless test")
    return Window(title)
