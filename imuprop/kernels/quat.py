"""Quaternion kernels: each interval's increment E_k per solver, and the running product q ← q ⊗ E_k.

q̇ = ½ q ⊗ (0, ω_b) is linear in q, so every solver's step is a right
multiplication by a quaternion that depends on ω alone (a left one,
E_k ⊗ q, for world rates, run as a right one on the conjugate): the
exponential exp(θ_k); forward Euler 1 + ½(0, θ_k); RK4 its stage polynomial
(:func:`rk4_increment`). A block's increments are made first, in a loop
over independent rows that the compiler vectorises (:func:`increments_exp`,
:func:`increments_forward`, :func:`increments_rk4`), into a work array
``(5, B)``: rows 0–3 E_j (wxyz) and row 4 ½‖E_j‖², one row per number so
that the loops read and write it at unit stride. Only the product is
sequential (:func:`product`).
"""

# ruff: noqa: PLR0917

from __future__ import annotations

import math

import numpy as np

from imuprop.kernels.common import (
    BODY,
    C2,
    C4,
    C6,
    C8,
    C10,
    C12,
    C14,
    S3,
    S5,
    S7,
    S9,
    S11,
    S13,
    FloatArray,
    IntArray,
    inline,
    jit,
    norm2,
    qmul,
    screen_margin,
    unit_scale,
)


@inline
def _qexp_series(t2: float) -> tuple[float, float]:
    """cos(t/2) and sin(t/2)/t for t² = ``t2`` < 0.25 as polynomials in u = t²/4 (truncation error below 1e-19).

    They are summed in Estrin's order, a tree of pairs, which is shorter than
    a Horner chain and vectorises as well.
    """
    u = 0.25 * t2
    u2 = u * u
    u4 = u2 * u2
    c = ((1.0 - u * C2) + u2 * (C4 - u * C6)) + u4 * ((C8 - u * C10) + u2 * (C12 - u * C14))
    k = 0.5 * (((1.0 - u * S3) + u2 * (S5 - u * S7)) + u4 * ((S9 - u * S11) + u2 * S13))
    return c, k


@inline
def _put(work: FloatArray, j: int, e: tuple[float, float, float, float]) -> None:
    """Column j of the work array ``(5, B)``: E_j and ½‖E_j‖²."""
    ew, ex, ey, ez = e
    work[0, j], work[1, j], work[2, j], work[3, j] = ew, ex, ey, ez
    work[4, j] = 0.5 * norm2(ew, ex, ey, ez)


@jit
def increments_exp(rotvec: FloatArray, n: int, frame: int, work: FloatArray) -> int:
    """exp(±θ_j) of n rotation vectors into ``work`` ``(5, B)`` by the series; −θ_j for ``frame`` WORLD.

    ``rotvec`` holds the block's θ_j ``(B, 3)`` (rad) as one run of 3B numbers,
    so that the loop reads at a constant stride and is vectorised. The
    series (:func:`_qexp_series`) is taken on every row; the rows past its
    range (t ≥ 0.5 rad), which it returns the number of, are left to
    :func:`exp_large`.
    """
    sg = 1.0 if frame == BODY else -1.0
    large = 0
    for j in range(n):
        x, y, z = sg * rotvec[3 * j], sg * rotvec[3 * j + 1], sg * rotvec[3 * j + 2]
        t2 = x * x + y * y + z * z
        c, k = _qexp_series(t2)
        _put(work, j, (c, k * x, k * y, k * z))
        large += t2 >= 0.25
    return large


def exp_large(rotvec: FloatArray, frame: int, work: FloatArray) -> None:
    """The rows of ``work`` whose rotation vector (``(n, 3)``, rad) is past the series' range: exp(±θ) by sin and cos.

    In numpy, for the few rows that need it: a loop of its own in the
    compiled kernel would cost a first run 60 % more compiling than the
    series does. numpy's sin and cos are the C library's, as numba's are,
    except where numpy dispatches to its own vectorised ones (AVX-512),
    within a few ulp of them.
    """
    x, y, z = rotvec[:, 0], rotvec[:, 1], rotvec[:, 2]
    t2 = x * x + y * y + z * z  # the same for −θ
    rows = np.flatnonzero(t2 >= 0.25)
    sg = 1.0 if frame == BODY else -1.0
    x, y, z, t2 = sg * x[rows], sg * y[rows], sg * z[rows], t2[rows]
    t = np.sqrt(t2)
    k = np.sin(0.5 * t) / t
    w, x, y, z = np.cos(0.5 * t), k * x, k * y, k * z
    work[0, rows], work[1, rows], work[2, rows], work[3, rows] = w, x, y, z
    work[4, rows] = 0.5 * ((w * w + x * x) + (y * y + z * z))


@jit
def increments_forward(rotvec: FloatArray, n: int, frame: int, work: FloatArray) -> int:
    """Forward Euler's 1 + ½(0, ±θ_j) (q + h·½ q ⊗ (0, ω), θ_j = h·ω_j) into ``work``; as :func:`increments_exp`.

    Returns 0: no row is left to :func:`exp_large`.
    """
    sg = 1.0 if frame == BODY else -1.0
    for j in range(n):
        _put(work, j, (1.0, 0.5 * (sg * rotvec[3 * j]), 0.5 * (sg * rotvec[3 * j + 1]), 0.5 * (sg * rotvec[3 * j + 2])))
    return 0


@inline
def rk4_increment(h: float, rates: FloatArray, j: int, sg: float) -> tuple[float, float, float, float]:
    """The classic RK4 step of q̇ = q ⊗ Ω(t), Ω = ½(0, ω), over one interval of h s as one quaternion E.

    With A, M, B the half rates at the start, middle and end of the interval
    (numbers 9j .. 9j + 8 of ``rates``, times ``sg``) and m² = ‖M‖² (so M ⊗ M = −m²), the four stages sum to
    E = 1 + h/6·[(A + B)(1 − h²m²/2) + 4M + h(AM + MB) − h·m² − h³m²/4·AB].
    """
    r = 9 * j
    ax, ay, az = 0.5 * sg * rates[r], 0.5 * sg * rates[r + 1], 0.5 * sg * rates[r + 2]
    mx, my, mz = 0.5 * sg * rates[r + 3], 0.5 * sg * rates[r + 4], 0.5 * sg * rates[r + 5]
    bx, by, bz = 0.5 * sg * rates[r + 6], 0.5 * sg * rates[r + 7], 0.5 * sg * rates[r + 8]
    m2 = mx * mx + my * my + mz * mz
    amw, amx, amy, amz = qmul(0.0, ax, ay, az, 0.0, mx, my, mz)
    mbw, mbx, mby, mbz = qmul(0.0, mx, my, mz, 0.0, bx, by, bz)
    abw, abx, aby, abz = qmul(0.0, ax, ay, az, 0.0, bx, by, bz)
    f = 1.0 - 0.5 * h * h * m2
    g = 0.25 * h * h * h * m2
    h6 = h / 6.0
    return (
        1.0 + h6 * (h * (amw + mbw) - h * m2 - g * abw),
        h6 * (f * (ax + bx) + 4.0 * mx + h * (amx + mbx) - g * abx),
        h6 * (f * (ay + by) + 4.0 * my + h * (amy + mby) - g * aby),
        h6 * (f * (az + bz) + 4.0 * mz + h * (amz + mbz) - g * abz),
    )


@jit
def increments_rk4(t_ns: IntArray, rates: FloatArray, n: int, k0: int, frame: int, work: FloatArray) -> None:
    """E_j of n RK4 steps (:func:`rk4_increment`) into ``work`` ``(5, B)``.

    ``rates`` holds the stage rates ``(B, 9)`` as one run of 9B numbers. The
    interval of row j is [t_{k0+j}, t_{k0+j+1}] of ``t_ns`` ``(N,)``. For
    world rates every product of the RK4 stages is reversed; on the conjugate
    that is the body step of −ω.
    """
    sg = 1.0 if frame == BODY else -1.0
    for j in range(n):
        h = (t_ns[k0 + j + 1] - t_ns[k0 + j]) * 1e-9
        _put(work, j, rk4_increment(h, rates, j, sg))


@inline
def _advance(
    q: tuple[float, float, float, float], work: FloatArray, j: int, sg: float, every: int, left: int, k: np.uint64,
    out_q: FloatArray, out_norm_err: FloatArray,
) -> tuple[tuple[float, float, float, float], int, tuple[float, float, float, float]]:  # fmt: skip
    """One step of the running product q ⊗ E_j, written at row k with its ‖·‖ − 1 (``sg`` −1: q is the conjugate).

    The re-normalisation divides by ‖q‖·‖E‖, which equals ‖q ⊗ E‖ but is
    known before the product is: the square root is off the critical path,
    which is one product and one scaling a step (:func:`~imuprop.kernels.common.unit_scale`).
    Returns (the state, the countdown, the quaternion written).
    """
    qw, qx, qy, qz = q
    half = norm2(qw, qx, qy, qz) * work[4, j]  # ½‖q‖²‖E‖², exactly half of their product
    pw, px, py, pz = qmul(qw, qx, qy, qz, work[0, j], work[1, j], work[2, j], work[3, j])
    out_norm_err[k] = math.sqrt(norm2(pw, px, py, pz)) - 1.0
    left -= 1
    if left == 0:
        left = every
        f = unit_scale(half)
        pw, px, py, pz = pw * f, px * f, py * f, pz * f
    written = (pw, sg * px, sg * py, sg * pz)
    out_q[k, 0], out_q[k, 1], out_q[k, 2], out_q[k, 3] = written
    return (pw, px, py, pz), left, written


@jit
def product(
    work: FloatArray, n: int, frame: int, every: int, left: int, state: FloatArray, k0: int, out_q: FloatArray,
    out_norm_err: FloatArray, screen: float, top: FloatArray,
) -> int:  # fmt: skip
    """The running product over one block of increments: q ← q ⊗ E_j (body) or E_j ⊗ q (world).

    World rates are run as body rates on the conjugate, q* ← q* ⊗ E_j*, where
    E_j* is the increment of −θ_j: one product in the loop instead of two.
    The loop is bound by the latency of a step, and the norm, the stores and
    the screen's margin fill the time it waits.

    Args:
        work: ``(5, B)`` the block's increments (:func:`increments_exp` and the others).
        n: intervals to apply.
        frame: BODY or WORLD.
        every: re-normalise after every ``every``-th step; 0 never.
        left: steps until the next re-normalisation (a countdown: no division in the loop).
        state: ``(4,)`` q before the block, replaced by q after it.
        k0: the block's first interval, the output row of the state before it; rows k0 + 1 .. k0 + n are written.
        out_q: ``(N, 4)`` the states.
        out_norm_err: ``(N,)`` ‖q‖ − 1 before re-normalisation.
        screen: the gimbal screen's threshold on |sin pitch| (:func:`~imuprop.kernels.common.screen_margin`).
        top: ``(1,)`` written with the block's largest :func:`~imuprop.kernels.common.screen_margin`.

    Returns:
        The countdown after the block.
    """
    sg = 1.0 if frame == BODY else -1.0
    q = (state[0], sg * state[1], sg * state[2], sg * state[3])
    top_v = -1.0
    row = np.uint64(k0 + 1)  # unsigned: numba wraps a negative signed index, a compare and a move at each store
    for j in range(np.uint64(n)):
        q, left, written = _advance(q, work, j, sg, every, left, row + j, out_q, out_norm_err)
        v = screen_margin(written, screen)
        top_v = v if v > top_v else top_v
    state[0], state[1], state[2], state[3] = q[0], sg * q[1], sg * q[2], sg * q[3]
    top[0] = top_v
    return left


__all__ = ["exp_large", "increments_exp", "increments_forward", "increments_rk4", "product", "rk4_increment"]
