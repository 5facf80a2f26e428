"""Quaternion kernels: each interval's increment E_k per solver, and the running product q ← q ⊗ E_k.

q̇ = ½ q ⊗ (0, ω_b) is linear in q, so every solver's step is a right
multiplication by a quaternion that depends on ω alone (a left one,
E_k ⊗ q, for world rates, run as a right one on the conjugate): the
exponential exp(θ_k); forward Euler 1 + ½(0, θ_k); RK4 its stage polynomial
(:func:`rk4_increment`). Only the product is sequential, and each increment
is made in the product's loop.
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
    norm2,
    qmul,
    screen_margin,
)


@inline
def qexp(x: float, y: float, z: float) -> tuple[float, float, float, float]:
    """(cos(t/2), sin(t/2)/t · θ), t = ‖θ‖.

    Below t = 0.5 rad (100 rad/s at 200 Hz) both factors are polynomials in
    u = t²/4 whose truncation error is below 1e-19: no sqrt, sin or cos in the
    common case. They are summed in Estrin's order, a tree of pairs: in the
    running product's loop a Horner chain's latency would hold up the product.
    """
    t2 = x * x + y * y + z * z
    if t2 < 0.25:
        u = 0.25 * t2
        u2 = u * u
        u4 = u2 * u2
        c = ((1.0 - u * C2) + u2 * (C4 - u * C6)) + u4 * ((C8 - u * C10) + u2 * (C12 - u * C14))
        k = 0.5 * (((1.0 - u * S3) + u2 * (S5 - u * S7)) + u4 * ((S9 - u * S11) + u2 * S13))
        return c, k * x, k * y, k * z
    t = math.sqrt(t2)
    k = math.sin(0.5 * t) / t
    return math.cos(0.5 * t), k * x, k * y, k * z


@inline
def rk4_increment(h: float, rates: FloatArray, j: int, sg: float) -> tuple[float, float, float, float]:
    """The classic RK4 step of q̇ = q ⊗ Ω(t), Ω = ½(0, ω), over one interval of h s as one quaternion E.

    With A, M, B the half rates at the start, middle and end of the interval
    (row j of ``rates`` ``(B, 9)``, times ``sg``) and m² = ‖M‖² (so M ⊗ M = −m²),
    the four stages sum to
    E = 1 + h/6·[(A + B)(1 − h²m²/2) + 4M + h(AM + MB) − h·m² − h³m²/4·AB].
    """
    ax, ay, az = 0.5 * sg * rates[j, 0], 0.5 * sg * rates[j, 1], 0.5 * sg * rates[j, 2]
    mx, my, mz = 0.5 * sg * rates[j, 3], 0.5 * sg * rates[j, 4], 0.5 * sg * rates[j, 5]
    bx, by, bz = 0.5 * sg * rates[j, 6], 0.5 * sg * rates[j, 7], 0.5 * sg * rates[j, 8]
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


@inline
def _advance(
    q: tuple[float, float, float, float], e: tuple[float, float, float, float], sg: float, every: int, left: int,
    k: int, out_q: FloatArray, out_norm_err: FloatArray,
) -> tuple[tuple[float, float, float, float], int, tuple[float, float, float, float]]:  # fmt: skip
    """One step of the running product q ⊗ E, written at row k with its ‖·‖ − 1 (``sg`` −1: q is the conjugate).

    The re-normalisation divides by ‖q‖·‖E‖, which equals ‖q ⊗ E‖ but is
    known before the product is: the square root is off the critical path,
    which is one product and one scaling a step. Returns (the state, the
    countdown, the quaternion written).
    """
    qw, qx, qy, qz = q
    ew, ex, ey, ez = e
    n2q = norm2(qw, qx, qy, qz) * norm2(ew, ex, ey, ez)
    pw, px, py, pz = qmul(qw, qx, qy, qz, ew, ex, ey, ez)
    out_norm_err[k] = math.sqrt(norm2(pw, px, py, pz)) - 1.0
    left -= 1
    if left == 0:
        left = every
        f = inv_sqrt(n2q)
        pw, px, py, pz = pw * f, px * f, py * f, pz * f
    written = (pw, sg * px, sg * py, sg * pz)
    out_q[k, 0], out_q[k, 1], out_q[k, 2], out_q[k, 3] = written
    return (pw, px, py, pz), left, written


@jit
def chain_rotvec(
    rotvec: FloatArray, n: int, exact: bool, frame: int, every: int, left: int, state: FloatArray, k0: int,
    out_q: FloatArray, out_norm_err: FloatArray, screen: float, top: FloatArray,
) -> int:  # fmt: skip
    """The running product over one block of rotation vectors ``(B, 3)``: q ← q ⊗ E_j (body) or E_j ⊗ q (world).

    E_j is exp(θ_j) when ``exact``, else forward Euler's (1, θ_j/2) from the
    zero-order hold's θ_j = h·ω_j (q + h·½ q ⊗ (0, ω)). Each increment is made
    in the loop that multiplies it in: it depends on the input alone, so the
    processor computes it while the product waits on its multiplies (with it
    the loop is bound by its arithmetic more than by the product's latency:
    four partial products of a block interleaved in one loop and joined by a
    multiply per sample measured 18.2 ns a sample here against this loop's
    16.0, and would make a run's rounding depend on the block size). World
    rates are run as body rates on the conjugate, q* ← q* ⊗ E_j*, where E_j*
    is the increment of −θ_j: one product in the loop instead of two.

    Args:
        rotvec: ``(B, 3)`` the block's rotation vectors θ_j (rad).
        n: intervals to apply.
        exact: the exponential (``exp``); else forward Euler.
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
    for j in range(n):
        x, y, z = sg * rotvec[j, 0], sg * rotvec[j, 1], sg * rotvec[j, 2]
        e = qexp(x, y, z) if exact else (1.0, 0.5 * x, 0.5 * y, 0.5 * z)
        q, left, written = _advance(q, e, sg, every, left, k0 + j + 1, out_q, out_norm_err)
        v = screen_margin(written, screen)
        top_v = v if v > top_v else top_v
    state[0], state[1], state[2], state[3] = q[0], sg * q[1], sg * q[2], sg * q[3]
    top[0] = top_v
    return left


@jit
def chain_rk4(
    t_ns: IntArray, rates: FloatArray, n: int, frame: int, every: int, left: int, state: FloatArray, k0: int,
    out_q: FloatArray, out_norm_err: FloatArray, screen: float, top: FloatArray,
) -> int:  # fmt: skip
    """The running product over one block of RK4 steps (:func:`rk4_increment`), from stage rates ``(B, 9)``.

    For world rates every product of the RK4 stages is reversed; on the conjugate that is the body step of −ω.

    ``t_ns`` ``(N,)``: the interval of row j is [t_{k0+j}, t_{k0+j+1}]; the other arguments as
    :func:`chain_rotvec`'s.
    """
    sg = 1.0 if frame == BODY else -1.0
    q = (state[0], sg * state[1], sg * state[2], sg * state[3])
    top_v = -1.0
    for j in range(n):
        h = (t_ns[k0 + j + 1] - t_ns[k0 + j]) * 1e-9
        q, left, written = _advance(q, rk4_increment(h, rates, j, sg), sg, every, left, k0 + j + 1, out_q, out_norm_err)
        v = screen_margin(written, screen)
        top_v = v if v > top_v else top_v
    state[0], state[1], state[2], state[3] = q[0], sg * q[1], sg * q[2], sg * q[3]
    top[0] = top_v
    return left


__all__ = ["chain_rk4", "chain_rotvec", "qexp", "rk4_increment"]
