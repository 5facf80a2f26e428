"""Byte records laid one after another: a fixed-size head, then a piece of a buffer, for each record.

The writers' message records (:mod:`imuprop.writers.mcapfile`) are of several
sizes in one stream; numpy can only place them byte by byte through index
arrays eight times their size (37–39 ms for 65 536 messages of 70 bytes,
against 6 ms here, measured side by side).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from imuprop.kernels.common import IntArray, jit


@jit
def interleave(
    heads: NDArray[np.uint8], size: int, data: NDArray[np.uint8], bounds: IntArray, out: NDArray[np.uint8]
) -> None:
    """Record i into ``out``: bytes size·i .. size·i + size − 1 of ``heads``, then its piece of ``data``.

    The piece is ``data[bounds[i, 0]:bounds[i, 1]]`` (``bounds`` ``(n, 2)``); ``out``
    holds ``n·size`` bytes plus the pieces'.
    """
    o = 0
    for i in range(bounds.shape[0]):
        h = size * i
        for j in range(size):
            out[o + j] = heads[h + j]
        o += size
        a = bounds[i, 0]
        for j in range(bounds[i, 1] - a):
            out[o + j] = data[a + j]
        o += bounds[i, 1] - a


__all__ = ["interleave"]
