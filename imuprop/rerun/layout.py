"""What a recording is made of, without the SDK: timelines, entity names, decimation.

Orientation rows (the 3D transforms and the Euler-angle plots, which show the same
rows so that the 3D view and the angles agree while scrubbing) are decimated, and
only above :data:`MAX_TRANSFORMS` samples: every k-th sample is kept with
k = ⌈N / MAX_TRANSFORMS⌉, plus the last sample. ω, drift and events are never
decimated. (10⁶ samples at 1 kHz keep 100 Hz of orientation.)
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from imuprop.errors import OutputError

APPLICATION_ID = "imuprop"
TIMELINE_STAMP = "stamp"
TIMELINE_ELAPSED = "elapsed"
MAX_TRANSFORMS = 100_000
"""Per entity, the number of orientation rows (3D transforms, Euler plots) above which they are decimated."""

REFERENCE = "reference"


@dataclass(frozen=True)
class RecordingLayout:
    """What a recording holds, as written: entity paths and their row counts.

    Attributes:
        runs: entity name of each run, in the result's order (``quat_exp_linear``).
        transform_rows: ``world/...`` entity path → number of transform rows written
            (the ``plots/euler/...`` entities have the same counts).
        stride: the decimation step k of the orientation rows (1: none).
        drift_rows: ``plots/drift/<run>`` → number of drift samples written.
        event_rows: number of rows in the ``events`` text log.
    """

    runs: tuple[str, ...]
    transform_rows: dict[str, int] = field(default_factory=dict)
    stride: int = 1
    drift_rows: dict[str, int] = field(default_factory=dict)
    event_rows: int = 0


def entity_name(label: str) -> str:
    """A run label (``quat/exp/linear``) as one entity path part (``quat_exp_linear``)."""
    return "".join(c if c.isalnum() or c in "-_" else "_" for c in label)


def run_names(labels: Sequence[str]) -> tuple[str, ...]:
    """Entity names for runs, made unique (``_2``, ``_3`` …) when labels repeat."""
    out: list[str] = []
    for label in labels:
        base = entity_name(label)
        name, k = base, 1
        while name in out or name == REFERENCE:
            k += 1
            name = f"{base}_{k}"
        out.append(name)
    return tuple(out)


def decimation(n: int, max_rows: int = MAX_TRANSFORMS) -> NDArray[np.int64]:
    """Indices of the orientation rows (3D transforms, Euler plots) kept out of ``n`` samples.

    All of them when ``n <= max_rows``; otherwise every k-th, k = ⌈n / max_rows⌉,
    and the last sample, so that the final orientation is always shown.

    Returns:
        ``(M,) int64`` increasing indices, M ≤ max_rows + 1.
    """
    if max_rows < 1:
        raise OutputError(f"rerun: expected at least 1 transform row per entity, found max_rows={max_rows}")
    if n <= max_rows:
        return np.arange(n, dtype=np.int64)
    stride = math.ceil(n / max_rows)
    idx = np.arange(0, n, stride, dtype=np.int64)
    if idx[-1] != n - 1:
        idx = np.append(idx, np.int64(n - 1))
    return idx


__all__ = [
    "APPLICATION_ID",
    "MAX_TRANSFORMS",
    "REFERENCE",
    "TIMELINE_ELAPSED",
    "TIMELINE_STAMP",
    "RecordingLayout",
    "decimation",
    "entity_name",
    "run_names",
]
