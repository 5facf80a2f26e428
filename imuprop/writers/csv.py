"""CSV trajectories: ``t_ns,qw,qx,qy,qz,roll_deg,pitch_deg,yaw_deg,near_gimbal_lock[,error_deg][,numerical…]``.

The numerical columns are ``norm_error`` (quaternion method) or
``orthogonality_error,det_error`` (matrix method); see
:func:`imuprop.columns.numerical_columns`.

Floats are written with 17 significant digits, so they read back bit for bit;
``t_ns`` is the exact integer.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from imuprop.columns import TrajectoryColumns, columns
from imuprop.outputs import atomic_open
from imuprop.writers import run_paths

if TYPE_CHECKING:
    from imuprop.pipeline import PipelineResult

HEADER = ["t_ns", "qw", "qx", "qy", "qz", "roll_deg", "pitch_deg", "yaw_deg", "near_gimbal_lock"]


def write_columns(path: Path, cols: TrajectoryColumns) -> None:
    """Write one run's columns."""
    names = list(HEADER)
    floats = [cols.quat_wxyz, cols.rpy_deg]
    if cols.error_deg is not None:
        names.append("error_deg")
    names += list(cols.numerical)
    with atomic_open(path) as fh:
        fh.write(",".join(names) + "\n")
        block = 65536
        for start in range(0, cols.t_ns.size, block):
            sl = slice(start, start + block)
            body = np.hstack([f[sl] for f in floats])
            parts = [
                cols.t_ns[sl].astype(str),
                *[np.char.mod("%.17g", body[:, k]) for k in range(body.shape[1])],
                cols.near_gimbal_lock[sl].astype(str),
            ]
            if cols.error_deg is not None:
                parts.append(np.char.mod("%.17g", cols.error_deg[sl]))
            parts += [np.char.mod("%.17g", v[sl]) for v in cols.numerical.values()]
            lines = parts[0]
            for p in parts[1:]:
                lines = np.char.add(np.char.add(lines, ","), p)
            fh.write("\n".join(lines.tolist()) + "\n")


def write(path: Path, result: PipelineResult) -> list[Path]:
    """Write every run of ``result`` (see :func:`imuprop.writers.run_paths`)."""
    paths = run_paths(path, [r.trajectory.label for r in result.runs])
    for p, run in zip(paths, result.runs, strict=True):
        write_columns(p, columns(run.trajectory, run.error_deg))
    return paths
