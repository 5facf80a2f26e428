"""imuprop: gyroscope streams to orientation, with honest drift figures.

The public API is three functions, each importing its stage lazily so that
``import imuprop`` (and ``imuprop --help``) loads neither numpy nor numba:

* :func:`read` — a log file or bag to a :class:`~imuprop.model.GyroStream`;
* :func:`integrate` — a stream to a :class:`~imuprop.model.Trajectory`;
* :func:`compare` — several runs against a reference to a :class:`~imuprop.model.Report`.

Conventions (stated in full in ``docs/design.md``): time in int64 nanoseconds
(``t_ns``), rates in rad/s in the body frame (``omega_b``, ``(N, 3)``),
orientation as unit Hamilton quaternions q_ib scalar first (``quat_wxyz``),
Euler angles ZYX stored (roll, pitch, yaw).
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from imuprop._version import __version__
from imuprop.options import (
    DEFAULT_GIMBAL_MARGIN_DEG,
    DEFAULT_MAX_TIME_OFFSET_S,
    DEFAULT_METHOD,
    DEFAULT_RENORMALIZE,
    DEFAULT_SOLVER,
    AlignMode,
    FitModel,
    OmegaFrame,
)

if TYPE_CHECKING:
    from numpy.typing import ArrayLike

    from imuprop.model import GyroStream, NoiseModel, OrientationSeries, Report, Trajectory
    from imuprop.options import RunSpec, TimingPolicy


def read(
    path: str | os.PathLike[str],
    *,
    topic: str | None = None,
    time_source: str | None = None,
    time_col: str | None = None,
    gyro_cols: tuple[str, str, str] | None = None,
    gyro_unit: str | None = None,
    time_unit: str | None = None,
    delimiter: str | None = None,
    skip_rows: int | None = None,
    progress: bool = False,
    input: str | None = None,
) -> GyroStream:
    """Read a gyro stream from a CSV, MCAP, ROS 1 or 2 bag or PX4 ULog (see :class:`imuprop.readers.ReadOptions`)."""
    from imuprop.readers import read as _read

    return _read(
        Path(path),
        topic=topic,
        time_source=time_source,
        time_col=time_col,
        gyro_cols=gyro_cols,
        gyro_unit=gyro_unit,
        time_unit=time_unit,
        delimiter=delimiter,
        skip_rows=skip_rows,
        progress=progress,
        input=input,
    )


def integrate(
    stream: GyroStream,
    *,
    method: str = DEFAULT_METHOD,
    solver: str = DEFAULT_SOLVER,
    omega: str | None = None,
    omega_frame: str = OmegaFrame.BODY,
    bias: str | ArrayLike | None = None,
    initial: str | ArrayLike | None = None,
    renormalize: str | int = DEFAULT_RENORMALIZE,
    gimbal_margin_deg: float = DEFAULT_GIMBAL_MARGIN_DEG,
    progress: bool = False,
) -> Trajectory:
    """Integrate one run over a stream (see :func:`imuprop.integration.integrate` for every argument)."""
    from imuprop.integration import integrate as _integrate

    return _integrate(
        stream,
        method=method,
        solver=solver,
        omega=omega,
        omega_frame=omega_frame,
        bias=bias,
        initial=initial,
        renormalize=renormalize,
        gimbal_margin_deg=gimbal_margin_deg,
        progress=progress,
    )


def compare(
    stream: GyroStream,
    *,
    runs: RunSpec | str | Sequence[RunSpec | str] | None = None,
    reference: OrientationSeries | str | os.PathLike[str] | None = None,
    bias: str | ArrayLike = "none",
    initial: str | ArrayLike = "auto",
    align: str = AlignMode.AUTO,
    omega_frame: str = OmegaFrame.BODY,
    renormalize: str | int = DEFAULT_RENORMALIZE,
    gimbal_margin_deg: float = DEFAULT_GIMBAL_MARGIN_DEG,
    time_offset_ns: int | str = 0,
    policy: TimingPolicy | Mapping[str, Any] | None = None,
    max_time_offset_ns: int = round(DEFAULT_MAX_TIME_OFFSET_S * 1e9),
    frame_rotation: str | ArrayLike | None = None,
    fit: str = FitModel.BIAS,
    bias_drift_s: float | None = None,
    noise: NoiseModel | str | os.PathLike[str] | None = None,
    progress: bool = False,
) -> Report:
    """Run several integrations and measure their drift (see :func:`imuprop.pipeline.run` for every argument).

    ``runs`` defaults to every method with its default solver and ω model
    (:data:`imuprop.options.DEFAULT_RUNS`). Only the report is made
    (:func:`imuprop.pipeline.compare`): the runs are integrated and scored a few
    at a time, so that comparing every run of a long log holds a few runs'
    samples, not all of them.
    """
    from imuprop.options import DEFAULT_RUNS
    from imuprop.pipeline import compare as report_of

    return report_of(
        stream,
        runs=DEFAULT_RUNS if runs is None else runs,
        reference=Path(reference) if isinstance(reference, os.PathLike) else reference,
        bias=bias,
        initial=initial,
        align=align,
        omega_frame=omega_frame,
        renormalize=renormalize,
        gimbal_margin_deg=gimbal_margin_deg,
        time_offset_ns=time_offset_ns,
        policy=policy,
        max_time_offset_ns=max_time_offset_ns,
        frame_rotation=frame_rotation,
        fit=fit,
        bias_drift_s=bias_drift_s,
        noise=Path(noise) if isinstance(noise, os.PathLike) else noise,
        progress=progress,
    )


__all__ = ["__version__", "compare", "integrate", "read"]
