"""The key state of a teaching session, whatever the keys come from: held keys, pause, speed, stop.

The window (harness/human/window.py) feeds it pygame's KEYDOWN/KEYUP events, the browser
(harness/human/channel.py) the page's keydown/keyup; both name a key as the key map does
(harness/human/keymap.py) and a session key by its command (``COMMANDS``), so a key means the same in both.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from harness.human.keymap import KeyMap, feedback_from_keys

#: Speeds that + and - step through (env steps per second).
FPS_LADDER: tuple[float, ...] = (2, 5, 10, 15, 20, 30, 45, 60, 90, 120)
#: What the session keys do (CONTROL_LINES in keymap.py says it to the participant).
COMMANDS = ("pause", "esc", "skip", "faster", "slower", "closed")


def faster(fps: float) -> float:
    return next((f for f in FPS_LADDER if f > fps), max(fps, FPS_LADDER[-1]))


def slower(fps: float) -> float:
    return next((f for f in reversed(FPS_LADDER) if f < fps), min(fps, FPS_LADDER[0]))


@dataclass
class KeyControls:
    """Held feedback keys, pause, speed, and whether to stop.

    A key pressed and released between two env steps (a tap) still counts
    for the next step; taps made while paused are dropped on resume.
    """

    keymap: KeyMap
    fps: float = 20.0
    """Env steps per second."""
    paused: bool = True
    """A session starts paused."""
    allow_skip: bool = False
    """Whether Enter ends the current phase (demo and practice runs of --protocol paper)."""
    stop: str | None = None
    """Set by Esc ("esc"), closing the window ("closed"), Enter ("skip"), or the session's owner (a browser
    participant gone too long: "dropout"; the server stopping: "server_stopped")."""
    held: set[str] = field(default_factory=set)
    tapped: set[str] = field(default_factory=set)

    @property
    def feedback_keys(self) -> frozenset[str]:
        """The key map's key names (the keys that give h)."""
        return frozenset(k for a in self.keymap.axes for k in (a.minus_key, a.plus_key))

    def press(self, name: str) -> bool:
        """A feedback key went down; False (and nothing changes) if ``name`` is not one of the map's."""
        if name not in self.feedback_keys:
            return False
        self.held.add(name)
        self.tapped.add(name)
        return True

    def release(self, name: str) -> None:
        self.held.discard(name)

    def release_all(self) -> None:
        """Focus lost (or the participant's page gone): the key releases would never arrive."""
        self.held.clear()

    def command(self, name: str) -> None:
        """A session key: one of COMMANDS."""
        if name == "pause":
            self.paused = not self.paused
            if not self.paused:
                self.tapped.clear()
        elif name in ("esc", "closed"):
            self.stop = name
        elif name == "skip":
            if self.allow_skip:
                self.stop = self.stop or "skip"
        elif name == "faster":
            self.fps = faster(self.fps)
        elif name == "slower":
            self.fps = slower(self.fps)
        else:
            raise ValueError(f"unknown session command {name!r}; expected one of: {', '.join(COMMANDS)}")

    def feedback(self) -> np.ndarray:
        """h from the keys held now or tapped since the last step."""
        return feedback_from_keys(self.held | self.tapped, self.keymap)

    def step_done(self) -> None:
        self.tapped.clear()
