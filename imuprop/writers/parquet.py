"""Parquet trajectories: the CSV columns with their types, the run's whole configuration in the schema metadata.

``near_gimbal_lock`` is a boolean column. The schema metadata key ``imuprop``
holds JSON (:func:`run_configuration`): the imuprop version, the input, the
run (method, solver, ω model, frame, re-normalisation), the bias and its fit,
the reference with its time offset, the alignment, the timing policy and what
drift is measured against.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import TYPE_CHECKING, Any

from imuprop._version import __version__
from imuprop.columns import columns
from imuprop.model import SCHEMA_VERSION
from imuprop.outputs import atomic_path
from imuprop.writers import run_paths
from imuprop.writers.report import json_safe

if TYPE_CHECKING:
    from imuprop.metrics import RunOutput
    from imuprop.pipeline import PipelineResult
    from imuprop.progress import Progress

#: The bias block's keys that describe its fit to the reference (``bias="fit"``).
_FIT_KEYS = ("iterations", "rms_deg", "samples", "fit_run")


def run_configuration(result: PipelineResult, run: RunOutput) -> dict[str, Any]:
    """Everything that produced ``run``, JSON-safe: the key ``imuprop`` of the Parquet schema metadata.

    Keys: ``imuprop_version``, ``schema_version``, ``input``, ``run``
    (``label``, ``method``, ``solver``, ``omega``, ``omega_frame``,
    ``renormalize``, ``frame``), ``bias`` (the report's block), ``fit`` (its fit
    figures with ``bias="fit"``, else ``None``), ``reference`` (the report's
    block or ``None``), ``time_offset_ns`` (added to the reference's stamps;
    ``None`` without a reference), ``alignment``, ``policy`` and ``drift_against``.
    """
    report = result.report.to_dict()
    traj = run.trajectory
    bias = report["bias"]
    reference = report["reference"]
    config: dict[str, Any] = json_safe(
        {
            "imuprop_version": __version__,
            "schema_version": SCHEMA_VERSION,
            "input": report["input"],
            "run": {
                "label": traj.label,
                "method": traj.method,
                "solver": traj.solver,
                "omega": traj.omega_model,
                "omega_frame": traj.omega_frame,
                "renormalize": traj.renormalize,
                "frame": "q_ib body->world",
            },
            "bias": bias,
            "fit": {k: bias[k] for k in _FIT_KEYS if k in bias} if bias["mode"] == "fit" else None,
            "reference": reference,
            "time_offset_ns": None if reference is None else reference["time_offset_ns"],
            "alignment": report.get("alignment"),
            "policy": report["stream"].get("policy"),
            "drift_against": report["drift_against"],
        }
    )
    return config


def write(path: Path, result: PipelineResult, bar: Progress) -> list[Path]:
    """Write every run of ``result`` (see :func:`imuprop.writers.run_paths`)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    paths = run_paths(path, [r.trajectory.label for r in result.runs])
    for p, run in zip(paths, result.runs, strict=True):
        cols = columns(run.trajectory, run.error_deg)
        data = {
            "t_ns": pa.array(cols.t_ns, pa.int64()),
            **{n: pa.array(cols.quat_wxyz[:, k]) for k, n in enumerate(("qw", "qx", "qy", "qz"))},
            **{n: pa.array(cols.rpy_deg[:, k]) for k, n in enumerate(("roll_deg", "pitch_deg", "yaw_deg"))},
            "near_gimbal_lock": pa.array(cols.near_gimbal_lock.astype(bool), pa.bool_()),
        }
        if cols.error_deg is not None:
            data["error_deg"] = pa.array(cols.error_deg)
        data.update({name: pa.array(values) for name, values in cols.numerical.items()})
        meta = json.dumps(run_configuration(result, run), allow_nan=False)
        with atomic_path(p) as tmp:
            # Dictionary pages pay off for repeated values; a trajectory's floats and stamps have none.
            pq.write_table(pa.table(data).replace_schema_metadata({"imuprop": meta}), tmp, use_dictionary=False)
        bar.advance(cols.t_ns.size)
    return paths
