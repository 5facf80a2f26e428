"""TUM trajectories: ``t_s tx ty tz qx qy qz qw`` per line, space separated.

Positions are 0 (a gyro gives orientation only). Seconds are written with 9
decimals from the integer nanoseconds, so every stamp survives; quaternions are
scalar last as the format (and evo) expects, with 17 significant digits.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from imuprop.columns import format_seconds
from imuprop.outputs import atomic_open
from imuprop.writers import run_paths

if TYPE_CHECKING:
    from imuprop.pipeline import PipelineResult
    from imuprop.progress import Progress


def write_rows(path: Path, t_ns: NDArray[np.int64], quat_wxyz: NDArray[np.float64], title: str) -> None:
    """Write ``(N,)`` stamps and ``(N, 4)`` scalar-first quaternions as TUM lines under a ``# imuprop TITLE`` line."""
    seconds = format_seconds(t_ns)
    quat = [np.char.mod("%.17g", quat_wxyz[:, k]) for k in (1, 2, 3, 0)]
    with atomic_open(path) as fh:
        fh.write(f"# imuprop {title}: t_s tx ty tz qx qy qz qw (q_ib, body to world)\n")
        for i, t in enumerate(seconds):
            fh.write(f"{t} 0 0 0 {quat[0][i]} {quat[1][i]} {quat[2][i]} {quat[3][i]}\n")


def write(path: Path, result: PipelineResult, bar: Progress) -> list[Path]:
    """Write every run of ``result`` (see :func:`imuprop.writers.run_paths`)."""
    paths = run_paths(path, [r.trajectory.label for r in result.runs])
    for p, run in zip(paths, result.runs, strict=True):
        write_rows(p, run.trajectory.t_ns, run.trajectory.quat_wxyz, run.trajectory.label)
        bar.advance()
    return paths
