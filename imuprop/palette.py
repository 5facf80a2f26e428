"""The colours runs are drawn in, shared by the Rerun recording and the static plots.

Run i has :data:`RUN_COLORS` ``[i % 6]`` everywhere it appears (3D body, drift,
Euler angles, numerical drift, event markers, legends); the reference and the
three ω axes have colours of their own, none of them a run's. Hues are far
apart so that six runs stay distinct on the viewer's dark background and on
white paper. This module imports nothing.
"""

from __future__ import annotations

Color = tuple[int, int, int]

RUN_COLORS: tuple[Color, ...] = (
    (240, 130, 20),  # orange
    (60, 150, 240),  # blue
    (50, 185, 70),  # green
    (205, 75, 210),  # magenta
    (0, 200, 200),  # teal
    (225, 40, 60),  # crimson
)
"""Colour of run i (cycled)."""

REFERENCE_ON_DARK: Color = (235, 235, 235)
"""The reference in the viewer (dark background)."""
REFERENCE_ON_LIGHT: Color = (40, 40, 40)
"""The reference on paper (white background)."""
AXIS_COLORS: tuple[Color, Color, Color] = ((235, 150, 150), (170, 215, 130), (150, 170, 250))
"""ω x, y, z: pale red, green, blue, lighter than any run's colour."""


def run_color(index: int) -> Color:
    """The colour of run ``index`` (0-based), cycling through :data:`RUN_COLORS`."""
    return RUN_COLORS[index % len(RUN_COLORS)]


def tint(color: Color, amount: float = 0.5) -> Color:
    """``color`` moved ``amount`` of the way to white: a run's second series (det R − 1)."""
    r, g, b = (round(c + (255 - c) * amount) for c in color)
    return (r, g, b)


def hex_color(color: Color) -> str:
    """``#rrggbb``, as matplotlib takes it."""
    return "#{:02x}{:02x}{:02x}".format(*color)


__all__ = [
    "AXIS_COLORS",
    "REFERENCE_ON_DARK",
    "REFERENCE_ON_LIGHT",
    "RUN_COLORS",
    "Color",
    "hex_color",
    "run_color",
    "tint",
]
