"""One look for every figure: a fixed colour, label and line style per agent, seaborn's theme.

The colours come from seaborn's colour-blind palette and are assigned once,
here, so an agent has the same colour in every figure of every report. An
agent this table does not know gets a colour from the palette's spare
entries, picked by a hash of its name (stable across runs and machines).
"""

from __future__ import annotations

import hashlib
import math

import seaborn as sns

#: seaborn's "colorblind" palette (10 colours), by index.
_CB = sns.color_palette("colorblind", 10).as_hex()

#: Fixed colour per known agent (and the reference lines of the partial-oracle figure).
#: Orange and vermilion go to the two DDPG variants (one algorithm), so the three methods that learn
#: from feedback keep the most distinct hues (blue, green, purple). PPMP's variant ppmp-bc is sky blue, of
#: PPMP's family; the cited code's D-COACH is tan, since the palette's pink is too near D-COACH's purple.
AGENT_COLORS: dict[str, str] = {
    "ppmp": _CB[0],            # blue
    "ppmp-bc": _CB[9],         # sky blue
    "pmp": _CB[2],             # green
    "dcoach": _CB[4],          # purple
    "dcoach-authors": _CB[5],  # tan
    "ddpg": _CB[1],            # orange
    "ddpg-authors": _CB[3],    # vermilion
    "teacher": _CB[7],       # grey: the partial teacher's own return
    "oracle": "#000000",     # black: the full oracle's return (a reference line, not an agent)
}
#: Palette entries no known agent uses, for agents added later (pink, yellow).
SPARE_COLORS: tuple[str, ...] = tuple(c for c in _CB if c not in AGENT_COLORS.values())

AGENT_LABELS: dict[str, str] = {
    "ppmp": "PPMP",
    "pmp": "PMP",
    "dcoach": "D-COACH",
    "ddpg": "DDPG",
    "ddpg-authors": "DDPG (authors' settings)",
    "dcoach-authors": "D-COACH (cited code)",
    "teacher": "partial teacher (flies, cannot land)",
    "oracle": "full oracle",
}

#: Legend order: the paper's methods first, then the baselines, then anything else by name.
AGENT_ORDER: tuple[str, ...] = ("ppmp", "ppmp-bc", "pmp", "dcoach", "dcoach-authors", "ddpg", "ddpg-authors")

ENV_LABELS: dict[str, str] = {
    "Pendulum-v1": "Pendulum-v1",
    "MountainCarContinuous-v0": "MountainCarContinuous-v0",
    "LunarLanderContinuous-v3": "LunarLanderContinuous-v3",
}


def agent_color(name: str) -> str:
    """The agent's colour: fixed for known agents, else a stable hash into the spare colours."""
    if name in AGENT_COLORS:
        return AGENT_COLORS[name]
    digest = int(hashlib.sha256(name.encode()).hexdigest(), 16)
    return SPARE_COLORS[digest % len(SPARE_COLORS)]


def agent_label(name: str) -> str:
    return AGENT_LABELS.get(name, name)


def sort_agents(names) -> list[str]:
    known = [a for a in AGENT_ORDER if a in set(names)]
    return known + sorted(set(names) - set(known))


def palette(names) -> dict[str, str]:
    return {n: agent_color(n) for n in names}


def percent(rate: float) -> str:
    """An error rate as the paper writes it: 0.1 -> '10%'."""
    return f"{rate * 100:.0f}%" if abs(rate * 100 - round(rate * 100)) < 1e-9 else f"{rate * 100:g}%"


def number(x: float) -> str:
    """A table's number: integers as they are below 100, else 0, 1 or 2 decimals by size; "-" for none."""
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "-"
    ax = abs(x)
    if float(x).is_integer() and ax < 100:
        text = f"{x:.0f}"
    else:
        text = f"{x:.0f}" if ax >= 100 else f"{x:.1f}" if ax >= 1 else f"{x:.2f}"
    return text.replace("-", "−")


def format_estimate(iqm: float, low: float, high: float) -> str:
    """An estimate and its interval as the tables write it: IQM [low, high]."""
    return f"{number(iqm)} [{number(low)}, {number(high)}]"
