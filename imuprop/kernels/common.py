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


@jit
def join(
    qs: FloatArray, frame: int, canonical: bool, renorm_row: int, k0: int, k1: int, out_q: FloatArray,
    out_norm_err: FloatArray, screen: float, top: FloatArray,
) -> None:  # fmt: skip
    """Rows k0 .. k1 − 1 of a segment run from the identity made the stream's: q_s ⊗ P_k (body) or P_k ⊗ q_s (world).

    The running product is associative, so a segment that starts at row s can
    be run from the identity beside the segments before it and joined to the
    state there, q_s, once that is known (:mod:`imuprop.propagate`). The
    segment's products were re-normalised from row ``renorm_row`` on, so from
    there q_s is taken at unit norm, and before there (and at it, whose norm
    is taken before re-normalisation) each ‖P_k‖ − 1 in ``out_norm_err`` becomes
    ‖q_s‖·‖P_k‖ − 1, summed as e + d + e·d with d = ‖q_s‖ − 1 to keep its digits.
    ``canonical`` turns each result to w ≥ 0 (a rotation matrix's quaternion).

    Args:
        qs: ``(4,)`` the stream's state at row s, wxyz.
        frame: BODY or WORLD: the side the segment's products multiply on.
        canonical: give each result w ≥ 0.
        renorm_row: the segment's first re-normalised row; below 0 for none to adjust.
        k0: first row to join.
        k1: one past the last.
        out_q: ``(N, 4)`` the states, rows k0 .. k1 − 1 replaced.
        out_norm_err: ``(N,)`` ‖q‖ − 1 before re-normalisation, adjusted up to ``renorm_row``.
        screen: the gimbal screen's threshold on |sin pitch| (:func:`screen_margin`).
        top: ``(1,)`` written with the rows' largest :func:`screen_margin`.
    """
    sw, sx, sy, sz = qs[0], qs[1], qs[2], qs[3]
    norm = math.sqrt(norm2(sw, sx, sy, sz))
    d, f = norm - 1.0, 1.0 / norm
    body = frame == BODY
    top_v = -1.0
    for k in range(k0, k1):
        g = f if k >= renorm_row else 1.0
        pw, px, py, pz = out_q[k, 0], out_q[k, 1], out_q[k, 2], out_q[k, 3]
        # a ⊗ b with (a, b) = (q_s, P_k) in the body frame, (P_k, q_s) in the world frame: one product
        aw, ax, ay, az = (g * sw, g * sx, g * sy, g * sz) if body else (pw, px, py, pz)
        bw, bx, by, bz = (pw, px, py, pz) if body else (g * sw, g * sx, g * sy, g * sz)
        r = qmul(aw, ax, ay, az, bw, bx, by, bz)
        c = -1.0 if canonical and r[0] < 0.0 else 1.0
        rw, rx, ry, rz = c * r[0], c * r[1], c * r[2], c * r[3]
        out_q[k, 0], out_q[k, 1], out_q[k, 2], out_q[k, 3] = rw, rx, ry, rz
        if k <= renorm_row:
            e = out_norm_err[k]
            out_norm_err[k] = e + d + e * d
        v = screen_margin((rw, rx, ry, rz), screen)
        top_v = v if v > top_v else top_v
    top[0] = top_v


__all__ = [
    "BODY",
    "COS_PITCH_FLOOR",
    "CUBIC_SPREAD",
    "SCREEN_OFF",
    "WORLD",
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
