"""Parquet trajectories: the CSV columns with their types, run settings in the schema metadata."""

from __future__ import annotations

import json
from pathlib import Path
from typing import TYPE_CHECKING

from imuprop.columns import columns
from imuprop.outputs import atomic_path
from imuprop.writers import run_paths

if TYPE_CHECKING:
    from imuprop.pipeline import PipelineResult


def write(path: Path, result: PipelineResult) -> list[Path]:
    """Write every run of ``result`` (see :func:`imuprop.writers.run_paths`)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    paths = run_paths(path, [r.trajectory.label for r in result.runs])
    for p, run in zip(paths, result.runs, strict=True):
        traj = run.trajectory
        cols = columns(traj, run.error_deg)
        data = {
            "t_ns": pa.array(cols.t_ns, pa.int64()),
            **{n: pa.array(cols.quat_wxyz[:, k]) for k, n in enumerate(("qw", "qx", "qy", "qz"))},
            **{n: pa.array(cols.rpy_deg[:, k]) for k, n in enumerate(("roll_deg", "pitch_deg", "yaw_deg"))},
            "near_gimbal_lock": pa.array(cols.near_gimbal_lock, pa.int8()),
        }
        if cols.error_deg is not None:
            data["error_deg"] = pa.array(cols.error_deg)
        data.update({name: pa.array(values) for name, values in cols.numerical.items()})
        meta = {"method": traj.method, "solver": traj.solver, "omega": traj.omega_model, "frame": "q_ib body->world"}
        table = pa.table(data).replace_schema_metadata({"imuprop": json.dumps(meta)})
        with atomic_path(p) as tmp:
            pq.write_table(table, tmp)
    return paths
