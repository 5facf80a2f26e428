"""Euler-angle (ZYX) steppers: the Euler-rate ODE ė = E(e)·ω stepped by RK4 or forward Euler.

That ODE is not linear in its state, so each step is taken in sequence; the
rates at the RK4 stage times come from the ω kernel
(:mod:`imuprop.kernels.omega`). The sines and cosines a step needs come from
the half angles the quaternion output computes anyway (stage 1) and from those
by angle addition (RK4 stages 2–4): six sin/cos calls a step instead of
twenty-two. The stepper keeps going through gimbal lock.
"""

# ruff: noqa: PLR0917

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from imuprop.kernels.common import (
    BODY,
    C2,
    C4,
    C6,
    C8,
    C10,
    C12,
    COS_PITCH_FLOOR,
    S3,
    S5,
    S7,
    S9,
    S11,
    FloatArray,
    IntArray,
    inline,
    jit,
    screen_margin,
)


@inline
def _euler_rate_sc(
    so: float, co: float, sb: float, cb: float, x: float, y: float, z: float, frame: int
) -> tuple[float, float, float, bool]:
    """(α̇, β̇, γ̇) from the sine and cosine of β and of the other angle of the matrix (α body, γ world).

    E_b(α, β)·ω_b or E_i(β, γ)·ω_i; the flag says |cos β| was floored.
    """
    floored = abs(cb) < COS_PITCH_FLOOR
    if floored:
        cb = math.copysign(COS_PITCH_FLOOR, cb)
    if frame == BODY:
        u = so * y + co * z
        return x + sb / cb * u, co * y - so * z, u / cb, floored
    u = co * x + so * y
    return u / cb, -so * x + co * y, sb / cb * u + z, floored


@inline
def euler_rate(
    a: float, b: float, g: float, x: float, y: float, z: float, frame: int
) -> tuple[float, float, float, bool]:
    """(α̇, β̇, γ̇) = E_b(α, β)·ω_b or E_i(β, γ)·ω_i; the flag says |cos β| was floored."""
    o = a if frame == BODY else g
    return _euler_rate_sc(math.sin(o), math.cos(o), math.sin(b), math.cos(b), x, y, z, frame)


@inline
def sincos_step(s: float, c: float, angle: float, d: float) -> tuple[float, float]:
    """The sine and cosine of angle + d from s = sin(angle), c = cos(angle).

    By angle addition with Taylor polynomials of sin d and 1 − cos d when
    |d| < 0.125 rad (truncation below 1e-21, so the result is as good as libm's
    to a few ulp); the RK4 stages move the angles by a fraction of a step, so
    this replaces most sin/cos calls of the Euler-rate loop. Beyond, libm.
    """
    if abs(d) < 0.125:
        d2 = d * d
        sd = d * (1.0 - d2 * (S3 - d2 * (S5 - d2 * (S7 - d2 * (S9 - d2 * S11)))))
        e = d2 * (C2 - d2 * (C4 - d2 * (C6 - d2 * (C8 - d2 * (C10 - d2 * C12)))))
        return s + (c * sd - s * e), c - (s * sd + c * e)
    x = angle + d
    return math.sin(x), math.cos(x)


@inline
def double_angle(s_half: float, c_half: float) -> tuple[float, float]:
    """(sin x, cos x) from sin(x/2), cos(x/2)."""
    return 2.0 * s_half * c_half, (c_half - s_half) * (c_half + s_half)


@inline
def _write(
    k: int, a: float, b: float, g: float, half: tuple[float, float, float, float, float, float],
    out_e: FloatArray, out_q: FloatArray,
) -> tuple[float, float, float, float]:  # fmt: skip
    """Write the state and its quaternion at sample k from the sines and cosines of its half angles; returns q."""
    sr, cr, sp, cp, sy, cy = half
    out_e[k, 0], out_e[k, 1], out_e[k, 2] = a, b, g
    q = (
        cy * cp * cr + sy * sp * sr,
        cy * cp * sr - sy * sp * cr,
        cy * sp * cr + sy * cp * sr,
        sy * cp * cr - cy * sp * sr,
    )
    out_q[k, 0], out_q[k, 1], out_q[k, 2], out_q[k, 3] = q
    return q


@inline
def _halves(a: float, b: float, g: float) -> tuple[float, float, float, float, float, float]:
    """(sin, cos) of a/2, b/2 and g/2 from libm.

    They feed the next step's rates too, and the stepper is chaotic through
    gimbal lock: values a few ulp off, from angle addition, change where it
    goes after the singular step.
    """
    return (
        math.sin(0.5 * a), math.cos(0.5 * a), math.sin(0.5 * b), math.cos(0.5 * b),
        math.sin(0.5 * g), math.cos(0.5 * g),
    )  # fmt: skip


@jit
def rk4(
    t_ns: IntArray, k0: int, rates: FloatArray, n: int, frame: int, state: FloatArray,
    out_e: FloatArray, out_q: FloatArray, out_floored: NDArray[np.uint8], screen: float, top: FloatArray,
) -> None:  # fmt: skip
    """Classic RK4 over one block of intervals k0 .. k0 + n − 1.

    Stages 2–4 are one loop: each moves the angles from the step's start by a
    fraction of the step (h/2, h/2, h) along the stage before's rates.

    Args:
        t_ns: ``(N,)`` ns.
        k0: the block's first interval; rows k0 + 1 .. k0 + n of the outputs are written.
        rates: ``(B, 9)`` ω − b at the start, middle and end of each interval.
        n: intervals to step.
        frame: BODY (E_b) or WORLD (E_i).
        state: ``(9,)`` (roll, pitch, yaw) and the sines and cosines of their halves
            (sin, cos of roll/2, of pitch/2, of yaw/2) before the block, replaced by those after it.
        out_e: ``(N, 3)`` the unwrapped state.
        out_q: ``(N, 4)`` the state as a quaternion.
        out_floored: ``(N,)`` 1 where a stage of the step ending there hit |cos β| < COS_PITCH_FLOOR.
        screen: the gimbal screen's threshold on |sin pitch| of the quaternion written
            (:func:`~imuprop.kernels.common.screen_margin`).
        top: ``(1,)`` written with the block's largest :func:`~imuprop.kernels.common.screen_margin`.
    """
    a, b, g = state[0], state[1], state[2]
    half = (state[3], state[4], state[5], state[6], state[7], state[8])
    top_v = -1.0
    for j in range(n):
        k = k0 + j
        h = (t_ns[k + 1] - t_ns[k]) * 1e-9
        sr, cr, sp, cp, sy, cy = half
        sb, cb = double_angle(sp, cp)
        # The other angle of the rate matrix: roll for body rates, yaw for world rates.
        o = a if frame == BODY else g
        so, co = double_angle(sr, cr) if frame == BODY else double_angle(sy, cy)
        a1, b1, g1, floored = _euler_rate_sc(so, co, sb, cb, rates[j, 0], rates[j, 1], rates[j, 2], frame)
        da, db, dg = a1, b1, g1
        ma, mb, mg = 0.0, 0.0, 0.0  # stages 2 + 3
        for stage in range(3):
            d = 0.5 * h if stage < 2 else h
            c = 3 if stage < 2 else 6
            so_s, co_s = sincos_step(so, co, o, d * (da if frame == BODY else dg))
            sb_s, cb_s = sincos_step(sb, cb, b, d * db)
            da, db, dg, f = _euler_rate_sc(so_s, co_s, sb_s, cb_s, rates[j, c], rates[j, c + 1], rates[j, c + 2], frame)
            floored = floored or f
            if stage < 2:
                ma, mb, mg = ma + da, mb + db, mg + dg
        h6 = h / 6.0
        a += h6 * (a1 + 2.0 * ma + da)
        b += h6 * (b1 + 2.0 * mb + db)
        g += h6 * (g1 + 2.0 * mg + dg)
        out_floored[k + 1] = 1 if floored else 0
        half = _halves(a, b, g)
        q = _write(k + 1, a, b, g, half, out_e, out_q)
        v = screen_margin(q, screen)
        top_v = v if v > top_v else top_v
    state[0], state[1], state[2] = a, b, g
    state[3], state[4], state[5], state[6], state[7], state[8] = half
    top[0] = top_v


@jit
def forward(
    t_ns: IntArray, k0: int, rates: FloatArray, n: int, frame: int, state: FloatArray,
    out_e: FloatArray, out_q: FloatArray, out_floored: NDArray[np.uint8], screen: float, top: FloatArray,
) -> None:  # fmt: skip
    """Forward Euler over one block, from the rates at each interval's start; arguments as :func:`rk4`."""
    a, b, g = state[0], state[1], state[2]
    half = (state[3], state[4], state[5], state[6], state[7], state[8])
    top_v = -1.0
    for j in range(n):
        k = k0 + j
        h = (t_ns[k + 1] - t_ns[k]) * 1e-9
        sr, cr, sp, cp, sy, cy = half
        sb, cb = double_angle(sp, cp)
        so, co = double_angle(sr, cr) if frame == BODY else double_angle(sy, cy)
        da, db, dg, f1 = _euler_rate_sc(so, co, sb, cb, rates[j, 0], rates[j, 1], rates[j, 2], frame)
        a, b, g = a + h * da, b + h * db, g + h * dg
        out_floored[k + 1] = 1 if f1 else 0
        half = _halves(a, b, g)
        q = _write(k + 1, a, b, g, half, out_e, out_q)
        v = screen_margin(q, screen)
        top_v = v if v > top_v else top_v
    state[0], state[1], state[2] = a, b, g
    state[3], state[4], state[5], state[6], state[7], state[8] = half
    top[0] = top_v


@jit
def start(e0: FloatArray, state: FloatArray, out_e: FloatArray, out_q: FloatArray) -> None:
    """Write row 0 of the outputs from ``e0`` ``(3,)`` and fill ``state`` ``(9,)`` for the first block."""
    half = _halves(e0[0], e0[1], e0[2])
    _write(0, e0[0], e0[1], e0[2], half, out_e, out_q)
    state[0], state[1], state[2] = e0[0], e0[1], e0[2]
    state[3], state[4], state[5], state[6], state[7], state[8] = half


__all__ = ["double_angle", "euler_rate", "forward", "rk4", "sincos_step", "start"]
