"""Which key gives which feedback, per env: pure data and pure functions (no pygame).

A held key gives h = -1 or +1 on one action dimension; the opposite key of
the same pair gives the other sign; both or neither give 0. The directions
were checked against gymnasium's rendering (tests/test_human.py renders the
envs and measures where things move):

- Pendulum-v1: positive torque turns the pendulum counter-clockwise on
  screen (upright: the tip goes left; hanging: the bob swings right).
- LunarLanderContinuous-v3: dimension 0 is the main engine (more thrust =
  up), dimension 1 the lateral engines; +1 pushes the lander to the right
  and tilts it clockwise.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Axis:
    """One action dimension and the two keys that correct it."""

    dim: int
    """Action dimension (index into h)."""
    minus_key: str
    """pygame key name (``pygame.key.name``) that gives h = -1."""
    plus_key: str
    """pygame key name that gives h = +1."""
    quantity: str
    """What the dimension controls, e.g. "torque"."""
    minus_meaning: str
    """What -1 asks for, as seen on screen."""
    plus_meaning: str
    """What +1 asks for, as seen on screen."""


@dataclass(frozen=True)
class KeyMap:
    """The keys of one env, one Axis per action dimension."""

    axes: tuple[Axis, ...]
    title: str = ""
    """The env (or "any other env") this map is for."""

    @property
    def act_dim(self) -> int:
        return len(self.axes)

    def lines(self) -> list[str]:
        """One line per key: "Right  +1 torque: counter-clockwise (...)" (``--help``, session files)."""
        return [f"{key_label(key):<6} {value} {a.quantity}: {meaning}" for a in self.axes
                for key, value, meaning in ((a.minus_key, "-1", a.minus_meaning), (a.plus_key, "+1", a.plus_meaning))]


#: Key pairs (minus, plus) for the dimensions of an env without a map of its own.
GENERIC_KEYS: tuple[tuple[str, str], ...] = (("left", "right"), ("down", "up"), ("a", "d"), ("s", "w"),
                                             ("j", "l"), ("k", "i"))

KEYMAPS: dict[str, KeyMap] = {
    "Pendulum-v1": KeyMap((
        Axis(0, "left", "right", "torque", "clockwise (a hanging bob swings left)",
             "counter-clockwise (a hanging bob swings right)"),), "Pendulum-v1"),
    "MountainCarContinuous-v0": KeyMap((
        Axis(0, "left", "right", "force", "push left", "push right"),), "MountainCarContinuous-v0"),
    "LunarLanderContinuous-v3": KeyMap((
        Axis(0, "down", "up", "main engine", "less thrust", "more thrust"),
        Axis(1, "left", "right", "lateral engines", "push left, tilt anticlockwise",
             "push right, tilt clockwise")), "LunarLanderContinuous-v3"),
}


def key_label(name: str) -> str:
    """pygame key name -> what the window and the help print ("left" -> "Left")."""
    return name.capitalize() if len(name) > 1 else name.upper()


def generic_keymap(act_dim: int) -> KeyMap:
    """Left/Right on dimension 0, Down/Up on 1, then A/D, S/W, J/L, K/I."""
    if not 1 <= act_dim <= len(GENERIC_KEYS):
        raise ValueError(f"human feedback supports 1 to {len(GENERIC_KEYS)} action dimensions, "
                         f"the env has {act_dim}")
    return KeyMap(tuple(Axis(d, lo, hi, f"action[{d}]", "less", "more")
                        for d, (lo, hi) in enumerate(GENERIC_KEYS[:act_dim])), "any other env")


def keymap_for(env_id: str, act_dim: int) -> KeyMap:
    """The env's own map if it has one (and it fits the action space), else the generic one."""
    km = KEYMAPS.get(env_id)
    if km is not None and km.act_dim == act_dim:
        return km
    return generic_keymap(act_dim)


def feedback_from_keys(held: Iterable[str], keymap: KeyMap) -> np.ndarray:
    """h per dimension from the names of the keys held: -1, +1, or 0 (neither or both)."""
    keys = set(held)
    h = np.zeros(keymap.act_dim, np.float32)
    for a in keymap.axes:
        h[a.dim] = float(a.plus_key in keys) - float(a.minus_key in keys)
    return h


#: Keys that steer the session rather than the agent.
CONTROL_LINES: tuple[str, ...] = (
    "Space: pause / resume (a session starts paused)",
    "+ / -: faster / slower",
    "Esc: end the session (finished episodes are kept)",
    "Enter: skip the rest of the demo or practice run (--protocol paper)",
)


#: The browser's names of the map's keys: ``KeyboardEvent.code`` (the key's place, whatever the layout says on it).
DOM_NAMED = {"left": "ArrowLeft", "right": "ArrowRight", "up": "ArrowUp", "down": "ArrowDown"}
#: The session keys in the browser, by ``KeyboardEvent.code``: what harness/human/controls.py's commands are.
DOM_COMMANDS: dict[str, str] = {"Space": "pause", "Escape": "esc", "Enter": "skip", "NumpadEnter": "skip",
                                "Equal": "faster", "NumpadAdd": "faster", "Minus": "slower",
                                "NumpadSubtract": "slower"}


def dom_code(name: str) -> str:
    """pygame key name -> ``KeyboardEvent.code`` ("left" -> "ArrowLeft", "a" -> "KeyA", "1" -> "Digit1")."""
    if name in DOM_NAMED:
        return DOM_NAMED[name]
    if len(name) == 1 and name.isalpha():
        return f"Key{name.upper()}"
    if len(name) == 1 and name.isdigit():
        return f"Digit{name}"
    raise ValueError(f"no browser key code for the key {name!r}; expected an arrow, a letter or a digit")


def dom_codes(keymap: KeyMap) -> dict[str, str]:
    """``KeyboardEvent.code`` -> the map's key name, for every key of ``keymap``."""
    return {dom_code(k): k for a in keymap.axes for k in (a.minus_key, a.plus_key)}


def help_text() -> str:
    """The key maps of every env, for ``ppmp teach --help``."""
    out = ["keys: hold a key to keep giving feedback, release it for none; h corrects the action the agent",
           "proposes (dimension: -1 or +1) and does not set it."]
    for km in (*KEYMAPS.values(), generic_keymap(2)):
        out.append(f"  {km.title}:")
        out.extend(f"    {line}" for line in km.lines())
    out.extend(f"  {line}" for line in CONTROL_LINES)
    return "\n".join(out)
