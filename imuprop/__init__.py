"""imuprop: gyroscope streams to orientation, with honest drift figures.

The public API is three functions (imported lazily so ``imuprop --help`` stays fast):

* :func:`read` — a log file or bag to a :class:`~imuprop.model.GyroStream`;
* :func:`integrate` — a stream to a :class:`~imuprop.model.Trajectory`;
* :func:`compare` — several runs against a reference to a :class:`~imuprop.model.Report`.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from imuprop._version import __version__

if TYPE_CHECKING:
    from imuprop.model import GyroStream, Report, Trajectory


def integrate(stream: GyroStream, **options: Any) -> Trajectory:
    """Integrate one run over a stream (see :func:`imuprop.integration.integrate`)."""
    from imuprop.integration import integrate as _integrate

    return _integrate(stream, **options)


def read(path: str, **options: Any) -> GyroStream:
    """Read a gyro stream from a CSV, MCAP, ROS 1 bag or ROS 2 bag (see :mod:`imuprop.readers`)."""
    from imuprop.readers import read as _read

    return _read(path, **options)


def compare(stream: GyroStream, **options: Any) -> Report:
    """Run several integrations and measure their drift (see :func:`imuprop.pipeline.compare`)."""
    from imuprop.pipeline import compare as _compare

    return _compare(stream, **options)


__all__ = ["__version__", "compare", "integrate", "read"]
