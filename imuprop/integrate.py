"""Orientation propagation: the public entry point :func:`integrate`.

(Implementation lands with the integrators; this module fixes the interface.)
"""

from __future__ import annotations

from enum import StrEnum
from typing import Any

from imuprop.model import GyroStream, Trajectory


class Method(StrEnum):
    """Which kinematics ODE is integrated."""

    QUAT = "quat"
    MATRIX = "matrix"
    EULER = "euler"


class Solver(StrEnum):
    """How one interval of the ODE is stepped."""

    EXP = "exp"
    RK4 = "rk4"
    FORWARD = "forward"


class OmegaModel(StrEnum):
    """How ω is assumed to vary between samples."""

    ZOH = "zoh"
    LINEAR = "linear"
    CUBIC = "cubic"


def integrate(stream: GyroStream, **options: Any) -> Trajectory:
    """Integrate ``stream.omega_b`` to orientation."""
    raise NotImplementedError
