"""Per-sample columns of a run, shared by the trajectory writers (CSV, TUM, Parquet) and the Rerun recording.

Pure maths over a :class:`~imuprop.model.Trajectory`: nothing is written here.

Columns, for one run: ``t_ns`` (int64), ``qw, qx, qy, qz`` (q_ib, scalar first),
``roll_deg, pitch_deg, yaw_deg`` (ZYX, see :mod:`imuprop.so3`), ``near_gimbal_lock``
(1 inside the run's gimbal-lock intervals, where roll and yaw are ill-defined),
``error_deg`` (geodesic error against the drift yardstick, when there is one) and
the method's numerical drift per sample (:func:`numerical_columns`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from imuprop import so3
from imuprop.model import Trajectory


@dataclass(frozen=True)
class TrajectoryColumns:
    """The per-sample columns of one run, ready to write."""

    t_ns: NDArray[np.int64]
    quat_wxyz: NDArray[np.float64]
    rpy_deg: NDArray[np.float64]
    near_gimbal_lock: NDArray[np.int8]
    error_deg: NDArray[np.float64] | None
    numerical: dict[str, NDArray[np.float64]]


def euler_rpy_rad(traj: Trajectory) -> NDArray[np.float64]:
    """(roll, pitch, yaw) rad per sample: the Euler method's own state wrapped to (−π, π], else from q."""
    if traj.euler_rpy_rad is not None:
        rpy = np.array(traj.euler_rpy_rad, dtype=np.float64)
        rpy[:, [0, 2]] = np.angle(np.exp(1j * rpy[:, [0, 2]]))
        return rpy
    return so3.quat_to_euler_zyx(traj.quat_wxyz)


def gimbal_mask(traj: Trajectory) -> NDArray[np.int8]:
    """1 where a sample lies inside one of the run's ``gimbal_lock`` events, else 0."""
    mask = np.zeros(traj.t_ns.size, dtype=np.int8)
    for e in traj.events:
        if e.kind == "gimbal_lock":
            mask[(traj.t_ns >= e.t0_ns) & (traj.t_ns <= e.t1_ns)] = 1
    return mask


def numerical_columns(traj: Trajectory) -> dict[str, NDArray[np.float64]]:
    """The state's departure from its manifold per sample, before any re-normalisation there.

    ``norm_error`` = ‖q‖ − 1 (quaternion method); ``orthogonality_error`` = ‖RᵀR − I‖_F
    and ``det_error`` = det R − 1 (matrix method); nothing for the Euler method,
    whose state (three angles) cannot leave its manifold.
    """
    out: dict[str, NDArray[np.float64]] = {}
    for name in ("norm_error", "orthogonality_error", "det_error"):
        value = getattr(traj, name)
        if value is not None:
            out[name] = np.asarray(value, dtype=np.float64)
    return out


def columns(traj: Trajectory, error_deg: NDArray[np.float64] | None) -> TrajectoryColumns:
    """Gather the columns of one run."""
    rpy_deg = np.degrees(euler_rpy_rad(traj))
    return TrajectoryColumns(traj.t_ns, traj.quat_wxyz, rpy_deg, gimbal_mask(traj), error_deg, numerical_columns(traj))


def break_wraps(
    t_ns: NDArray[np.int64], angle_deg: NDArray[np.float64], *, jump_deg: float = 180.0
) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
    """An angle series with a NaN row between samples where it jumps across ±180°, so plots break the line.

    Args:
        t_ns: ``(N,)`` increasing stamps, int64 ns.
        angle_deg: ``(N,)`` wrapped angles in degrees.
        jump_deg: a step larger than this between neighbours is a wrap, not motion.

    Returns:
        ``(t_ns, angle_deg)`` of length N + (number of wraps): the samples as
        given, and a NaN at the midpoint (integer ns) of each wrapped interval.
    """
    jumps = np.flatnonzero(np.abs(np.diff(angle_deg)) > jump_deg)
    if jumps.size == 0:
        return t_ns, angle_deg
    mid = t_ns[jumps] + (t_ns[jumps + 1] - t_ns[jumps]) // 2
    return np.insert(t_ns, jumps + 1, mid), np.insert(angle_deg, jumps + 1, np.nan)
