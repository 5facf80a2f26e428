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

# Division by zero gives ±inf or NaN, as in numpy, not an exception: a zero step is bad input the
# kernels report by its sample, where a ZeroDivisionError would name none.
jit = numba.njit(cache=True, fastmath=False, nogil=True, error_model="numpy")
# Helpers are inlined at numba's IR level: left to LLVM they stay calls, which halves the loops' speed.
inline = numba.njit(cache=True, fastmath=False, nogil=True, error_model="numpy", inline="always")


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
def unit_scale(half: float) -> float:
    """1/√n2 of n2 = 2·``half``; near 1 by one Newton step, 1.5 − half = 1 − δ/2 with δ = n2 − 1.

    The error is 3δ²/8 < 1e-16 for |δ| < 1e-8. The state's norm is on the
    running product's critical path: a multiply-add is much quicker than a
    square root and a division there, and taking ½n2 (exact) as the argument
    saves the subtraction of 1 before it.
    """
    if abs(2.0 * half - 1.0) < 1e-8:
        return 1.5 - half
    return 1.0 / math.sqrt(2.0 * half)


@inline
def screen_margin(q: tuple[float, float, float, float], screen: float) -> float:
    """|2(wy − xz)| − screen·‖q‖² of a wxyz state: positive where |sin pitch| > screen (the gimbal screen).

    The kernels keep the largest over a block, in the loop that writes the
    states; a block where it is positive is screened sample by sample
    afterwards, by the same arithmetic (:func:`imuprop.propagate.screen_rows`).
    """
    w, x, y, z = q
    return abs(2.0 * (w * y - x * z)) - screen * (w * w + x * x + y * y + z * z)


@inline
def block_end(first: int, i: int, n: int, block: int) -> tuple[int, int]:
    """Of n rows from run row ``first`` on, the block of ``block`` intervals row i is in, and its end (≤ n).

    Row r ≥ 1 ends interval r − 1.
    """
    b = (first + i - 1) // block
    return b, min(n, (b + 1) * block + 1 - first)


@jit
def join(
    left: FloatArray, sg: float, flip: float, rows: FloatArray, screen: float, tops: FloatArray, first: int, block: int
) -> None:
    """Rows of a segment run from the identity made the stream's: P ← q_s ⊗ P (body) or P ⊗ q_s (world).

    The running product is associative, so a segment that starts at row s can
    be run from the identity beside the segments before it and joined to the
    state there, q_s, once that is known (:class:`imuprop.propagate.Joint`
    says which q_s, at which norm). A world join is conj(conj(q_s) ⊗ conj(P)),
    whose every product and sum is the one of P ⊗ q_s, so it gives the same
    bits with the product in one order: ``left`` is q_s for ``sg`` 1 and
    conj(q_s) for −1, and each row is conjugated on the way in and out by
    ``sg``. The rows are read as one run of numbers, and the loop over a
    block's rows has no branch (each result is multiplied by
    1 − ``flip``·[w < 0], not chosen), so that it is vectorised.

    Args:
        left: ``(4,)`` q_s (body) or its conjugate (world), wxyz.
        sg: 1.0 (body) or −1.0 (world).
        flip: 2.0 to turn each result to w ≥ 0 (a rotation matrix's quaternion), 0.0 to leave it.
        rows: ``(4n,)`` the rows P, wxyz each, replaced: rows ``first`` .. ``first`` + n − 1 of the run.
        screen: the gimbal screen's threshold on |sin pitch| (:func:`screen_margin`).
        tops: ``(M,)`` one per block of ``block`` intervals (row r ≥ 1 ends interval r − 1): set
            to 1.0 where a row of the block has a positive :func:`screen_margin`, left where none has.
        first: the run's row number of the first row.
        block: intervals per block.
    """
    aw, ax, ay, az = left[0], left[1], left[2], left[3]
    n = rows.size // 4
    # Unsigned indices: numba wraps a negative signed one, a select at each access, which keeps LLVM from
    # vectorising (a row index from a variable start is not known to be positive).
    u1, u2, u3, u4 = np.uint64(1), np.uint64(2), np.uint64(3), np.uint64(4)
    i = 0
    while i < n:
        b, end = block_end(first, i, n, block)
        above = 0
        for k in range(np.uint64(i), np.uint64(end)):
            r0 = u4 * k
            bw, bx, by, bz = rows[r0], sg * rows[r0 + u1], sg * rows[r0 + u2], sg * rows[r0 + u3]
            r = qmul(aw, ax, ay, az, bw, bx, by, bz)
            c = 1.0 - flip * (r[0] < 0.0)
            rw, rx, ry, rz = c * r[0], sg * (c * r[1]), sg * (c * r[2]), sg * (c * r[3])
            rows[r0], rows[r0 + u1], rows[r0 + u2], rows[r0 + u3] = rw, rx, ry, rz
            above += screen_margin((rw, rx, ry, rz), screen) > 0.0
        if above > 0:
            tops[b] = 1.0
        i = end


__all__ = [
    "BODY",
    "COS_PITCH_FLOOR",
    "CUBIC_SPREAD",
    "SCREEN_OFF",
    "WORLD",
    "block_end",
    "cache_dir",
    "inline",
    "is_cached",
    "jit",
    "join",
    "norm2",
    "qmul",
    "screen_margin",
    "unit_scale",
]
