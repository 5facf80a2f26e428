"""Gyro logs written out (what ``imuprop simulate`` produces), keyed by suffix.

``.csv`` is written here: ``t_ns,wx_rad_s,wy_rad_s,wz_rad_s[,qw,qx,qy,qz]``, the
quaternion columns holding the true q_ib so that the log is its own reference;
a stream of rotation increments is written ``t_ns,dtheta_x_rad,dtheta_y_rad,dtheta_z_rad[,…]``.
``.bag``, ``.mcap`` and ROS 2 bag directories are written by
:mod:`imuprop.simulate.bag`.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from imuprop.errors import OutputError
from imuprop.model import GyroStream
from imuprop.outputs import check_folder_name, write_table

CSV_GYRO_HEADER = ["t_ns", "wx_rad_s", "wy_rad_s", "wz_rad_s"]
CSV_DELTA_HEADER = ["t_ns", "dtheta_x_rad", "dtheta_y_rad", "dtheta_z_rad"]
CSV_QUAT_HEADER = ["qw", "qx", "qy", "qz"]


def write_csv_log(path: Path, stream: GyroStream) -> None:
    """Write a stream (and its reference at the same stamps, if it has one) as CSV.

    By the trajectories' writer (:func:`imuprop.outputs.write_table`): stamps
    as integers, floats in their shortest form that reads back bit for bit.
    """
    import pyarrow as pa

    names = list(CSV_GYRO_HEADER if stream.dtheta_b is None else CSV_DELTA_HEADER)
    floats = [stream.omega_b if stream.dtheta_b is None else stream.dtheta_b]
    if stream.reference is not None:
        ref = stream.reference
        if ref.t_ns.shape != stream.t_ns.shape or not np.array_equal(ref.t_ns, stream.t_ns):
            raise OutputError(f"{path}: the reference must share the gyro stamps to be written beside them")
        names += CSV_QUAT_HEADER
        floats.append(ref.quat_wxyz)
    arrays = [pa.array(stream.t_ns, pa.int64())] + [
        pa.array(np.ascontiguousarray(f[:, k])) for f in floats for k in range(f.shape[1])
    ]
    write_table(path, ",".join(names), arrays)


def write_log(path: str | Path, stream: GyroStream, *, storage: str = "sqlite3") -> Path:
    """Write ``stream`` as a log whose format the suffix names.

    Args:
        path: ``.csv``, ``.bag`` (ROS 1), ``.mcap`` (standalone, ROS 2 profile) or a
            path without suffix (a ROS 2 bag directory).
        stream: the samples; its reference, if any, is written as the truth
            (CSV quaternion columns, or the Imu messages' orientation field).
        storage: ROS 2 bag storage, ``sqlite3`` or ``mcap``.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix == ".csv":
        if not path.parent.exists():
            raise OutputError(f"{path}: folder {path.parent} does not exist")
        try:
            write_csv_log(path, stream)
        except OSError as exc:
            raise OutputError(f"{path}: cannot write: {exc.strerror or exc}") from None
        return path
    if suffix in (".bag", ".mcap", ""):
        from imuprop.simulate.bag import write_bag

        if not suffix:
            check_folder_name(path, (".csv", ".bag", ".mcap"))

        return write_bag(path, stream, truth=stream.reference, storage=storage)
    raise OutputError(f"{path}: unknown log suffix {suffix!r}; expected .csv, .bag, .mcap or a ROS 2 bag folder")
