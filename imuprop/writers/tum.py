"""TUM trajectories: ``t_s tx ty tz qx qy qz qw`` per line, space separated.

Positions are 0 (a gyro gives orientation only). Seconds are written with 9
decimals from the integer nanoseconds, so every stamp survives; quaternions are
scalar last as the format (and evo) expects, in their shortest form that reads
back bit for bit.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from imuprop.outputs import write_table
from imuprop.writers import run_paths

if TYPE_CHECKING:
    from imuprop.pipeline import PipelineResult
    from imuprop.progress import Progress


def seconds(t_ns: NDArray[np.int64]) -> Any:
    """``(N,)`` int64 ns as an Arrow string array of seconds with 9 decimals, exactly (``-1.500000000``).

    By integer division of |t| (unsigned, so int64's minimum has one) and
    Arrow's string kernels, never through a float.
    """
    import pyarrow as pa
    import pyarrow.compute as pc

    t = np.asarray(t_ns, dtype=np.int64)
    negative = t < 0
    some = bool(negative.any())
    magnitude = t.astype(np.uint64)
    if some:  # |t| as uint64, where int64's minimum has one; -(t + 1) cannot overflow
        magnitude[negative] = (-(t[negative] + 1)).astype(np.uint64) + np.uint64(1)
    whole, nanos = np.divmod(magnitude, np.uint64(1_000_000_000))
    fraction = pc.utf8_lpad(pc.cast(pa.array(nanos), pa.string()), 9, padding="0")
    text = pc.binary_join_element_wise(pc.cast(pa.array(whole), pa.string()), fraction, ".")
    return pc.if_else(pa.array(negative), pc.binary_join_element_wise("-", text, ""), text) if some else text


def write_rows(
    path: Path,
    t_ns: NDArray[np.int64],
    quat_wxyz: NDArray[np.float64],
    title: str,
    advance: Callable[[int], None] | None = None,
) -> None:
    """Write ``(N,)`` stamps and ``(N, 4)`` scalar-first quaternions as TUM lines under a ``# imuprop TITLE`` line.

    ``advance`` as :func:`imuprop.outputs.write_table`'s.
    """
    import pyarrow as pa

    zeros = pa.array(np.zeros(t_ns.size, dtype=np.int8))
    arrays = [seconds(t_ns), zeros, zeros, zeros, *(pa.array(quat_wxyz[:, k]) for k in (1, 2, 3, 0))]
    line = f"# imuprop {title}: t_s tx ty tz qx qy qz qw (q_ib, body to world)"
    write_table(path, line, arrays, delimiter=" ", advance=advance)


def write(path: Path, result: PipelineResult, bar: Progress) -> list[Path]:
    """Write every run of ``result`` (see :func:`imuprop.writers.run_paths`)."""
    paths = run_paths(path, [r.trajectory.label for r in result.runs])
    for p, run in zip(paths, result.runs, strict=True):
        write_rows(p, run.trajectory.t_ns, run.trajectory.quat_wxyz, run.trajectory.label, advance=bar.advance)
    return paths
