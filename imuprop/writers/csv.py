"""CSV trajectories: ``t_ns,qw,qx,qy,qz,roll_deg,pitch_deg,yaw_deg,near_gimbal_lock[,error_deg][,numerical…]``.

The numerical columns are ``norm_error`` (quaternion method) or
``orthogonality_error,det_error`` (matrix method); see
:func:`imuprop.columns.numerical_columns`.

Floats are written in their shortest form that reads back bit for bit;
``t_ns`` is the exact integer.
"""

from __future__ import annotations

from contextlib import closing
from pathlib import Path
from typing import TYPE_CHECKING, Any

from imuprop import ordered
from imuprop.columns import TrajectoryColumns, columns
from imuprop.outputs import atomic_path
from imuprop.writers import run_paths

if TYPE_CHECKING:
    from imuprop.pipeline import PipelineResult
    from imuprop.progress import Progress

HEADER = ["t_ns", "qw", "qx", "qy", "qz", "roll_deg", "pitch_deg", "yaw_deg", "near_gimbal_lock"]
#: Rows formatted at a time: their text (about 3 MB) stays in cache, and Arrow's cost per call is small beside it.
FORMAT_ROWS = 1 << 14
#: Slices formatted at once at most, each on its own thread (Arrow releases the GIL while it formats);
#: no more than :func:`imuprop.ordered.threads`.
FORMAT_THREADS = 2


def write_table(path: Path, first_line: str, arrays: list[Any], delimiter: str = ",") -> None:
    """Write ``first_line``, then one line per row of the Arrow ``arrays`` (columns), atomically.

    Arrow's CSV writer in C++: integers as they are, floats in their shortest
    form that reads back bit for bit, decimals with every digit of their scale,
    nothing quoted. The table is formatted :data:`FORMAT_ROWS` rows at a time,
    up to :data:`FORMAT_THREADS` slices at once, and written in order: the text
    in memory is a few slices, not the file.
    """
    import pyarrow as pa
    import pyarrow.csv as pacsv

    table = pa.table(arrays, names=[f"c{k}" for k in range(len(arrays))])
    options = pacsv.WriteOptions(include_header=False, delimiter=delimiter, quoting_style="none")

    def text(start: int) -> Any:
        sink = pa.BufferOutputStream()
        pacsv.write_csv(table.slice(start, FORMAT_ROWS), sink, options)
        return sink.getvalue()

    threads = min(FORMAT_THREADS, ordered.threads())
    with atomic_path(path) as tmp, tmp.open("wb") as fh:
        fh.write((first_line + "\n").encode("utf-8"))
        slices = ordered.in_order(text, range(0, table.num_rows, FORMAT_ROWS), threads, "imuprop-csv-write")
        with closing(slices):
            for piece in slices:
                fh.write(piece)


def write_columns(path: Path, cols: TrajectoryColumns) -> None:
    """Write one run's columns under their names (:func:`write_table`)."""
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
    write_table(path, ",".join(names), arrays)


def write(path: Path, result: PipelineResult, bar: Progress) -> list[Path]:
    """Write every run of ``result`` (see :func:`imuprop.writers.run_paths`)."""
    paths = run_paths(path, [r.trajectory.label for r in result.runs])
    for p, run in zip(paths, result.runs, strict=True):
        write_columns(p, columns(run.trajectory, run.error_deg))
        bar.advance()
    return paths
