"""CSV trajectories: ``t_ns,qw,qx,qy,qz,roll_deg,pitch_deg,yaw_deg,near_gimbal_lock[,error_deg][,numerical…]``.

The numerical columns are ``norm_error`` (quaternion method) or
``orthogonality_error,det_error`` (matrix method); see
:func:`imuprop.columns.numerical_columns`.

Floats are written in their shortest form that reads back bit for bit;
``t_ns`` is the exact integer.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

from imuprop.columns import TrajectoryColumns, columns
from imuprop.outputs import write_table
from imuprop.writers import run_paths

if TYPE_CHECKING:
    from imuprop.pipeline import PipelineResult
    from imuprop.progress import Progress

HEADER = ["t_ns", "qw", "qx", "qy", "qz", "roll_deg", "pitch_deg", "yaw_deg", "near_gimbal_lock"]


def write_columns(path: Path, cols: TrajectoryColumns, advance: Callable[[int], None] | None = None) -> None:
    """Write one run's columns under their names (:func:`imuprop.outputs.write_table`, ``advance`` as there)."""
    import pyarrow as pa

    names = list(HEADER)
    arrays = [pa.array(cols.t_ns, pa.int64())]
    arrays += [pa.array(cols.quat_wxyz[:, k]) for k in range(4)] + [pa.array(cols.rpy_deg[:, k]) for k in range(3)]
    arrays.append(pa.array(cols.near_gimbal_lock, pa.int8()))
    if cols.error_deg is not None:
        names.append("error_deg")
        arrays.append(pa.array(cols.error_deg))
    names += list(cols.numerical)
    arrays += [pa.array(v) for v in cols.numerical.values()]
    write_table(path, ",".join(names), arrays, advance=advance)


def write(path: Path, result: PipelineResult, bar: Progress) -> list[Path]:
    """Write every run of ``result`` (see :func:`imuprop.writers.run_paths`)."""
    paths = run_paths(path, [r.trajectory.label for r in result.runs])
    for p, run in zip(paths, result.runs, strict=True):
        write_columns(p, columns(run.trajectory, run.error_deg), advance=bar.advance)
    return paths
