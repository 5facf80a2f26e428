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
WINDOW_SIZE = (1400, 900)
"""Viewer size in logical points the layout is made for (and the headless screenshots' size in pixels)."""
NUMERICAL_UNIT = float(np.finfo(np.float64).eps)
"""Numerical drift is plotted in orders of magnitude above float64's machine epsilon (2.2e-16)."""
EULER_ANGLES = ("roll", "pitch", "yaw")


@dataclass(frozen=True)
class RecordingLayout:
    """What a recording holds, as written: entity paths and their row counts.

    Attributes:
        runs: entity name of each run, in the result's order (``quat_exp_linear``).
        transform_rows: ``world/...`` entity path → number of transform rows written
            (the ``plots/euler/...`` entities have the same counts).
        stride: the decimation step k of the orientation rows (1: none).
        drift_rows: ``plots/drift/<run>`` → number of drift samples written.
        event_rows: number of events in the ``events`` text log (one or more rows each, see
            :func:`imuprop.rerun.entities.event_lines`).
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


def eps_orders(values: NDArray[np.float64]) -> NDArray[np.float64]:
    """log10(|x| / ε), 0 at or below one machine epsilon: numerical drift on an axis that spans 1e-16 to 1.

    A state that stays on its manifold sits at 0..1; one that leaves it (forward
    Euler, no re-normalisation) climbs to 10 and beyond, and both show on one plot.
    """
    return np.asarray(np.log10(np.maximum(np.abs(values) / NUMERICAL_UNIT, 1.0)), dtype=np.float64)


def padded_range(*arrays: NDArray[np.float64], pad: float = 0.08) -> tuple[float, float] | None:
    """An axis range showing every finite value of ``arrays`` with ``pad`` of the span either side.

    ``None`` when there is no finite value; a constant gets a span of its own
    (10 % of its magnitude, or ±1 around zero) so that the axis still has ticks.
    """
    finite = [a[np.isfinite(a)] for a in (np.asarray(x, dtype=np.float64).ravel() for x in arrays)]
    values = np.concatenate(finite) if finite else np.empty(0)
    if values.size == 0:
        return None
    lo, hi = float(values.min()), float(values.max())
    span = hi - lo
    if span <= 0.0:
        half = 0.1 * abs(hi) if hi != 0.0 else 1.0
        return lo - half, hi + half
    return lo - pad * span, hi + pad * span


def labelled_range(lo: float, hi: float, *, length_px: float, label_px: float) -> tuple[float, float]:
    """``[lo, hi]`` widened, if need be, so that an axis ``length_px`` long shows at least two labelled ticks.

    The viewer labels ticks at multiples of a power of ten, and only those at
    least ``label_px`` apart; a span just under a power of ten on a short axis
    would otherwise show a single label. A widening beyond 1.5 × the span would
    squash the data into a band of the plot; the data's own range is kept then.
    """
    span0 = (lo, hi)
    for _ in range(4):
        span = hi - lo
        step = 10.0 ** math.ceil(math.log10(span * label_px / max(length_px, 1.0)))
        first, last = math.ceil(lo / step), math.floor(hi / step)
        if last - first >= 1:
            break
        # The next multiple above, else the one below too: the least widening.
        hi = math.ceil(hi / step) * step if last < math.ceil(hi / step) else hi + step
        if math.floor(hi / step) - math.ceil(lo / step) < 1:
            lo = math.floor(lo / step) * step
    if hi - lo > 1.5 * (span0[1] - span0[0]):
        lo, hi = span0
    # Ticks on the very edge go unlabelled: keep a margin beyond them.
    margin = 0.1 * (hi - lo)
    return lo - margin, hi + margin


def grid_rows(n: int, per_row: int | None = None) -> list[int]:
    """How many cells each row holds so that ``n`` views fill a grid with no empty cell.

    With ``per_row`` the rows hold that many and the last the rest; without it
    the grid is as square as can be, taller than wide (⌈√n⌉ rows), its rows
    differing by at most one cell: 1 → [1], 2 → [1, 1], 3 → [2, 1], 5 → [2, 2, 1].
    """
    if n <= 0:
        return []
    if per_row is not None:
        return [per_row] * (n // per_row) + ([n % per_row] if n % per_row else [])
    rows = math.ceil(math.sqrt(n))
    return [n // rows + (1 if i < n % rows else 0) for i in range(rows)]


__all__ = [
    "APPLICATION_ID",
    "EULER_ANGLES",
    "MAX_TRANSFORMS",
    "NUMERICAL_UNIT",
    "REFERENCE",
    "TIMELINE_ELAPSED",
    "TIMELINE_STAMP",
    "WINDOW_SIZE",
    "RecordingLayout",
    "decimation",
    "entity_name",
    "eps_orders",
    "grid_rows",
    "labelled_range",
    "padded_range",
    "run_names",
]
