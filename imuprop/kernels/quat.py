"""Quaternion kernels: each interval's increment E_k per solver, and the running product q ← q ⊗ E_k.

q̇ = ½ q ⊗ (0, ω_b) is linear in q, so every solver's step is a right
multiplication by a quaternion that depends on ω alone (a left one,
E_k ⊗ q, for world rates): the exponential exp(θ_k); forward Euler
1 + ½(0, θ_k); RK4 its stage polynomial (:func:`rk4_increments`). Only the
product is sequential.
"""

# ruff: noqa: PLR0917

from __future__ import annotations

import math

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
    inv_sqrt,
    jit,
    qmul,
)


@inline
def qexp(x: float, y: float, z: float) -> tuple[float, float, float, float]:
    """(cos(t/2), sin(t/2)/t · θ), t = ‖θ‖.

    Below t = 0.5 rad (100 rad/s at 200 Hz) both factors are Horner polynomials
    in u = t²/4 whose truncation error is below 1e-19: no sqrt, sin or cos in
    the common case.
    """
    t2 = x * x + y * y + z * z
    if t2 < 0.25:
        u = 0.25 * t2
        c = 1.0 - u * (C2 - u * (C4 - u * (C6 - u * (C8 - u * (C10 - u * (C12 - u * C14))))))
        k = 0.5 * (1.0 - u * (S3 - u * (S5 - u * (S7 - u * (S9 - u * (S11 - u * S13))))))
        return c, k * x, k * y, k * z
    t = math.sqrt(t2)
    k = math.sin(0.5 * t) / t
    return math.cos(0.5 * t), k * x, k * y, k * z


@jit
def exp_increments(rotvec: FloatArray, n: int, out: FloatArray) -> None:
    """E_k = exp(θ_k) of rows ``0 .. n − 1`` of ``rotvec`` ``(B, 3)`` into ``out`` ``(B, 4)``."""
    for j in range(n):
        out[j, 0], out[j, 1], out[j, 2], out[j, 3] = qexp(rotvec[j, 0], rotvec[j, 1], rotvec[j, 2])


@jit
def forward_increments(rotvec: FloatArray, n: int, out: FloatArray) -> None:
    """Forward Euler, q + h·½ q ⊗ (0, ω): E_k = (1, θ_k/2) from the zero-order hold's θ_k = h·ω_k."""
    for j in range(n):
        out[j, 0], out[j, 1], out[j, 2], out[j, 3] = 1.0, 0.5 * rotvec[j, 0], 0.5 * rotvec[j, 1], 0.5 * rotvec[j, 2]


@inline
def _pmul(ax: float, ay: float, az: float, bx: float, by: float, bz: float, frame: int) -> tuple[float, ...]:
    """A ⊗ b of pure quaternions (0, a), (0, b) for body rates, b ⊗ a for world rates."""
    if frame == BODY:
        return qmul(0.0, ax, ay, az, 0.0, bx, by, bz)
    return qmul(0.0, bx, by, bz, 0.0, ax, ay, az)


@jit
def rk4_increments(t_ns: IntArray, k0: int, rates: FloatArray, n: int, frame: int, out: FloatArray) -> None:
    """The classic RK4 step of q̇ = q ⊗ Ω(t), Ω = ½(0, ω), as one quaternion E_k.

    With A, M, B the half rates at the start, middle and end of the interval
    and m² = ‖M‖² (so M ⊗ M = −m²), the four stages sum to
    E = 1 + h/6·[(A + B)(1 − h²m²/2) + 4M + h(AM + MB) − h·m² − h³m²/4·AB];
    for world rates every product is reversed.

    Args:
        t_ns: ``(N,)`` ns, the interval of row j is [t_{k0+j}, t_{k0+j+1}].
        k0: the block's first interval.
        rates: ``(B, 9)`` ω − b at the start, middle and end of each interval.
        n: rows to fill.
        frame: BODY or WORLD.
        out: ``(B, 4)`` the increments.
    """
    for j in range(n):
        h = (t_ns[k0 + j + 1] - t_ns[k0 + j]) * 1e-9
        ax, ay, az = 0.5 * rates[j, 0], 0.5 * rates[j, 1], 0.5 * rates[j, 2]
        mx, my, mz = 0.5 * rates[j, 3], 0.5 * rates[j, 4], 0.5 * rates[j, 5]
        bx, by, bz = 0.5 * rates[j, 6], 0.5 * rates[j, 7], 0.5 * rates[j, 8]
        m2 = mx * mx + my * my + mz * mz
        amw, amx, amy, amz = _pmul(ax, ay, az, mx, my, mz, frame)
        mbw, mbx, mby, mbz = _pmul(mx, my, mz, bx, by, bz, frame)
        abw, abx, aby, abz = _pmul(ax, ay, az, bx, by, bz, frame)
        f = 1.0 - 0.5 * h * h * m2
        g = 0.25 * h * h * h * m2
        h6 = h / 6.0
        out[j, 0] = 1.0 + h6 * (h * (amw + mbw) - h * m2 - g * abw)
        out[j, 1] = h6 * (f * (ax + bx) + 4.0 * mx + h * (amx + mbx) - g * abx)
        out[j, 2] = h6 * (f * (ay + by) + 4.0 * my + h * (amy + mby) - g * aby)
        out[j, 3] = h6 * (f * (az + bz) + 4.0 * mz + h * (amz + mbz) - g * abz)


@inline
def _step(
    q: tuple[float, float, float, float], inc: FloatArray, j: int, frame: int, k: int, out_norm_err: FloatArray
) -> tuple[float, float, float, float, float]:
    """The product q ⊗ E_j (body) or E_j ⊗ q (world), its ‖·‖ − 1 written at row k; with its squared norm."""
    qw, qx, qy, qz = q
    if frame == BODY:
        qw, qx, qy, qz = qmul(qw, qx, qy, qz, inc[j, 0], inc[j, 1], inc[j, 2], inc[j, 3])
    else:
        qw, qx, qy, qz = qmul(inc[j, 0], inc[j, 1], inc[j, 2], inc[j, 3], qw, qx, qy, qz)
    n2 = qw * qw + qx * qx + qy * qy + qz * qz
    out_norm_err[k] = math.sqrt(n2) - 1.0
    return qw, qx, qy, qz, n2


@jit
def chain(
    inc: FloatArray, n: int, frame: int, every: int, left: int, state: FloatArray, k0: int,
    out_q: FloatArray, out_norm_err: FloatArray,
) -> int:  # fmt: skip
    """The running product over one block: q ← q ⊗ E_j (body) or E_j ⊗ q (world), j < n.

    One product is bound by the latency of a multiply. Four partial products
    of a block interleaved in one loop and joined by one multiply per sample
    measured 1.6 times as fast here, but took 2.6 s more CPU to compile: about
    6 ns a sample against seconds on every first run, so the product stays one.

    Args:
        inc: ``(B, 4)`` the block's increments.
        n: increments to apply.
        frame: BODY or WORLD.
        every: re-normalise after every ``every``-th step; 0 never.
        left: steps until the next re-normalisation (a countdown: no division in the loop).
        state: ``(4,)`` q before the block, replaced by q after it.
        k0: the output row of the state before the block; rows k0 + 1 .. k0 + n are written.
        out_q: ``(N, 4)`` the states.
        out_norm_err: ``(N,)`` ‖q‖ − 1 before re-normalisation.

    Returns:
        The countdown after the block.
    """
    q = (state[0], state[1], state[2], state[3])
    for j in range(n):
        k = k0 + j + 1
        qw, qx, qy, qz, n2 = _step(q, inc, j, frame, k, out_norm_err)
        left -= 1
        if left == 0:
            left = every
            f = inv_sqrt(n2)
            qw, qx, qy, qz = qw * f, qx * f, qy * f, qz * f
        out_q[k, 0], out_q[k, 1], out_q[k, 2], out_q[k, 3] = qw, qx, qy, qz
        q = (qw, qx, qy, qz)
    state[0], state[1], state[2], state[3] = q
    return left


__all__ = ["chain", "exp_increments", "forward_increments", "qexp", "rk4_increments"]
