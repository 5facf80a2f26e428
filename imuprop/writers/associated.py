"""The reference as associated with the runs: its orientation at the gyro samples drift is measured at.

Written as TUM (``t_s tx ty tz qx qy qz qw``, the runs' own stamps to the
nanosecond) or CSV (``t_ns,qw,qx,qy,qz``), so that a trajectory tool matching
stamps (``evo_ape tum gt.tum run.tum``) compares exactly the pairs imuprop
compares: the samples where the reference has a value (for a sparse reference,
the samples on its rows), with the quaternion the drift was measured against.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from imuprop.errors import ConfigError
from imuprop.outputs import write_table
from imuprop.writers import tum

if TYPE_CHECKING:
    from imuprop.pipeline import PipelineResult

#: The suffixes the associated reference can be written as.
SUFFIXES = (".tum", ".csv")


def write_reference(path: str | Path, result: PipelineResult) -> Path:
    """Write the reference at the samples of ``result``'s runs where drift is measured against it.

    Args:
        path: ``.tum`` or ``.csv`` (checked by :func:`imuprop.writers.check_output` beforehand).
        result: what the pipeline computed.

    Raises:
        ConfigError: ``result`` has no reference to write.
    """
    path = Path(path)
    if result.reference_wxyz is None:
        raise ConfigError(
            "reference_out: expected a reference to write, found none (the log holds no valid orientation "
            "and no reference= was given)",
            param="reference_out",
        )
    keep = np.all(np.isfinite(result.reference_wxyz), axis=1)
    if result.drift_mask is not None:
        keep &= result.drift_mask
    t_ns, quat_wxyz = result.stream.t_ns[keep], result.reference_wxyz[keep]
    if path.suffix.lower() == ".tum":
        info = result.report.reference
        tum.write_rows(path, t_ns, quat_wxyz, "reference" if info is None else f"reference {info.source}")
        return path
    import pyarrow as pa

    write_table(path, "t_ns,qw,qx,qy,qz", [pa.array(t_ns, pa.int64()), *(pa.array(quat_wxyz[:, k]) for k in range(4))])
    return path


__all__ = ["SUFFIXES", "write_reference"]
