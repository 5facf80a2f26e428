"""What every kernel shares: the decorators, constants, the quaternion product and the gimbal screen of a sample."""

# Compiled kernels take their scalars and arrays positionally: numba dispatch is fastest that way.
# ruff: noqa: PLR0917

from __future__ import annotations

import math
from typing import Any

import numba
import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

BODY, WORLD = 0, 1

# Taylor coefficients: _Cn = 1/n! (cosine terms), _Sn = 1/n! (sine terms).
C2, C4, C6, C8 = 1.0 / 2, 1.0 / 24, 1.0 / 720, 1.0 / 40320
C10, C12, C14, C16 = 1.0 / 3628800, 1.0 / 479001600, 1.0 / 87178291200, 1.0 / 20922789888000
S3, S5, S7, S9 = 1.0 / 6, 1.0 / 120, 1.0 / 5040, 1.0 / 362880
S11, S13, S15 = 1.0 / 39916800, 1.0 / 6227020800, 1.0 / 1307674368000
# 1/cos β in the Euler-rate matrices is evaluated with |cos β| at least this, so the run stays finite.
COS_PITCH_FLOOR = 1e-12
# The cubic ω model uses the first-order hold on intervals whose nodes are spaced more unevenly than this.
CUBIC_SPREAD = 4
# A gimbal screen threshold no state reaches: |sin pitch| ≤ 1 < SCREEN_OFF, and for Euler |cos pitch| ≥ 0.
SCREEN_OFF = 2.0

jit = numba.njit(cache=True, fastmath=False, nogil=True)
# Helpers are inlined at numba's IR level: left to LLVM they stay calls, which halves the loops' speed.
inline = numba.njit(cache=True, fastmath=False, nogil=True, inline="always")


def is_cached(kernel: Any) -> bool:
    """Whether ``kernel`` runs without compiling: compiled in this process, or in numba's cache.

    A cache index that is missing, of another numba version or older than the
    source counts as not cached. Anything unexpected counts as cached, so that
    no one is told of a compile that does not happen.
    """
    if kernel.signatures:
        return True
    try:
        return bool(kernel._cache._cache_file._load_index())
    except Exception:
        return True


def cache_dir(kernel: Any) -> str:
    """The folder numba caches ``kernel`` in."""
    return str(kernel._cache.cache_path)


@inline
def qmul(
    aw: float, ax: float, ay: float, az: float, bw: float, bx: float, by: float, bz: float
) -> tuple[float, float, float, float]:
    """The Hamilton product a ⊗ b, each sum as two pairs: in a running product it is on the critical path."""
    return (
        (aw * bw - ax * bx) - (ay * by + az * bz),
        (aw * bx + ax * bw) + (ay * bz - az * by),
        (aw * by - ax * bz) + (ay * bw + az * bx),
        (aw * bz + ax * by) + (az * bw - ay * bx),
    )


@inline
def norm2(w: float, x: float, y: float, z: float) -> float:
    """w² + x² + y² + z², summed in pairs."""
    return (w * w + x * x) + (y * y + z * z)


@inline
def inv_sqrt(n2: float) -> float:
    """1/√n2; near 1 by one Newton step, 1 − δ/2 with δ = n2 − 1 (error 3δ²/8 < 1e-16 for |δ| < 1e-8).

    The state's norm is on the running product's critical path: a multiply-add
    is much quicker than a square root and a division there.
    """
    d = n2 - 1.0
    if abs(d) < 1e-8:
        return 1.0 - 0.5 * d
    return 1.0 / math.sqrt(n2)


@inline
def screen_margin(q: tuple[float, float, float, float], screen: float) -> float:
    """|2(wy − xz)| − screen·‖q‖² of a wxyz state: positive where |sin pitch| > screen (the gimbal screen).

    The kernels keep the largest over a block, in the loop that writes the
    states; a block where it is positive is screened sample by sample
    afterwards, by the same arithmetic (:func:`imuprop.propagate.screen_rows`).
    """
    w, x, y, z = q
    return abs(2.0 * (w * y - x * z)) - screen * (w * w + x * x + y * y + z * z)


__all__ = [
    "BODY",
    "COS_PITCH_FLOOR",
    "CUBIC_SPREAD",
    "SCREEN_OFF",
    "WORLD",
    "cache_dir",
    "inline",
    "inv_sqrt",
    "is_cached",
    "jit",
    "norm2",
    "qmul",
    "screen_margin",
]
