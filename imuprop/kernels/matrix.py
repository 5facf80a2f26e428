"""Rotation-matrix kernels: each interval's increment M_k per solver, and the running product R ← R·M_k.

Ṙ = R·S(ω_b) = S(ω_i)·R is linear in R, so every solver's step is a
multiplication by a matrix of ω alone: the Rodrigues exponential of θ_k;
forward Euler I + S(θ_k); RK4 its stage polynomial (:func:`rk4_increments`).
Only the product, with the outputs of each state, is sequential.
"""

# ruff: noqa: PLR0917

from __future__ import annotations

import math

import numpy as np

from imuprop.kernels.common import (
    BODY,
    C4,
    C6,
    C8,
    C10,
    C12,
    C14,
    C16,
    S3,
    S5,
    S7,
    S9,
    S11,
    S13,
    S15,
    FloatArray,
    IntArray,
    inline,
    jit,
)


@inline
def rodrigues(x: float, y: float, z: float, out: FloatArray) -> None:
    """Exp(S(θ)) = I + A·S(θ) + B·(θθᵀ − ‖θ‖²·I), A = sin t / t, B = (1 − cos t)/t², into ``out`` (3, 3)."""
    t2 = x * x + y * y + z * z
    if t2 < 0.25:
        # Horner polynomials in t², truncation error below 1e-20 (see quat.qexp).
        a = 1.0 - t2 * (S3 - t2 * (S5 - t2 * (S7 - t2 * (S9 - t2 * (S11 - t2 * (S13 - t2 * S15))))))
        b = 0.5 - t2 * (C4 - t2 * (C6 - t2 * (C8 - t2 * (C10 - t2 * (C12 - t2 * (C14 - t2 * C16))))))
    else:
        t = math.sqrt(t2)
        a = math.sin(t) / t
        b = (1.0 - math.cos(t)) / t2
    out[0, 0] = 1.0 + b * (x * x - t2)
    out[0, 1] = -a * z + b * x * y
    out[0, 2] = a * y + b * x * z
    out[1, 0] = a * z + b * x * y
    out[1, 1] = 1.0 + b * (y * y - t2)
    out[1, 2] = -a * x + b * y * z
    out[2, 0] = -a * y + b * x * z
    out[2, 1] = a * x + b * y * z
    out[2, 2] = 1.0 + b * (z * z - t2)


@inline
def _matmul(a: FloatArray, b: FloatArray, out: FloatArray) -> None:
    for i in range(3):
        a0, a1, a2 = a[i, 0], a[i, 1], a[i, 2]
        for j in range(3):
            out[i, j] = a0 * b[0, j] + a1 * b[1, j] + a2 * b[2, j]


@inline
def _copy(src: FloatArray, dst: FloatArray) -> None:
    for i in range(3):
        for j in range(3):
            dst[i, j] = src[i, j]


@inline
def orth_error(r: FloatArray) -> float:
    """‖RᵀR − I‖_F."""
    acc = 0.0
    for i in range(3):
        for j in range(3):
            g = r[0, i] * r[0, j] + r[1, i] * r[1, j] + r[2, i] * r[2, j]
            if i == j:
                g -= 1.0
            acc += g * g
    return math.sqrt(acc)


@inline
def det(r: FloatArray) -> float:
    """The determinant of a (3, 3) array."""
    d: float = (
        r[0, 0] * (r[1, 1] * r[2, 2] - r[1, 2] * r[2, 1])
        - r[0, 1] * (r[1, 0] * r[2, 2] - r[1, 2] * r[2, 0])
        + r[0, 2] * (r[1, 0] * r[2, 1] - r[1, 1] * r[2, 0])
    )
    return d


@inline
def matrix_to_quat(r: FloatArray) -> tuple[float, float, float, float]:
    """Unit quaternion (w ≥ 0) of a (nearly) orthonormal R, Shepperd's branch choice."""
    tr = r[0, 0] + r[1, 1] + r[2, 2]
    if tr >= r[0, 0] and tr >= r[1, 1] and tr >= r[2, 2]:
        w, x, y, z = 1.0 + tr, r[2, 1] - r[1, 2], r[0, 2] - r[2, 0], r[1, 0] - r[0, 1]
    elif r[0, 0] >= r[1, 1] and r[0, 0] >= r[2, 2]:
        w, x, y, z = r[2, 1] - r[1, 2], 1.0 + r[0, 0] - r[1, 1] - r[2, 2], r[0, 1] + r[1, 0], r[0, 2] + r[2, 0]
    elif r[1, 1] >= r[2, 2]:
        w, x, y, z = r[0, 2] - r[2, 0], r[0, 1] + r[1, 0], 1.0 - r[0, 0] + r[1, 1] - r[2, 2], r[1, 2] + r[2, 1]
    else:
        w, x, y, z = r[1, 0] - r[0, 1], r[0, 2] + r[2, 0], r[1, 2] + r[2, 1], 1.0 - r[0, 0] - r[1, 1] + r[2, 2]
    norm = math.sqrt(w * w + x * x + y * y + z * z)
    if w < 0.0:
        norm = -norm
    return w / norm, x / norm, y / norm, z / norm


@inline
def quat_to_matrix(w: float, x: float, y: float, z: float, out: FloatArray) -> None:
    """R(q) of a unit wxyz quaternion into ``out`` (3, 3)."""
    out[0, 0] = 1.0 - 2.0 * (y * y + z * z)
    out[0, 1] = 2.0 * (x * y - w * z)
    out[0, 2] = 2.0 * (x * z + w * y)
    out[1, 0] = 2.0 * (x * y + w * z)
    out[1, 1] = 1.0 - 2.0 * (x * x + z * z)
    out[1, 2] = 2.0 * (y * z - w * x)
    out[2, 0] = 2.0 * (x * z - w * y)
    out[2, 1] = 2.0 * (y * z + w * x)
    out[2, 2] = 1.0 - 2.0 * (x * x + y * y)


@jit
def orthonormalize(r: FloatArray, tmp: FloatArray, tmp2: FloatArray, err: float) -> None:
    """Replace R by its polar factor R·(RᵀR)^(−½) (Newton–Schulz: R ← ½·R·(3I − RᵀR)), in place.

    Newton–Schulz converges quadratically when ‖RᵀR − I‖ < 1; a state further
    off is first projected through its quaternion.
    """
    if err > 0.5:
        w, x, y, z = matrix_to_quat(r)
        quat_to_matrix(w, x, y, z, r)
        err = orth_error(r)
    for _ in range(6):
        if err < 1e-15:
            return
        for i in range(3):
            for j in range(3):
                g = r[0, i] * r[0, j] + r[1, i] * r[1, j] + r[2, i] * r[2, j]
                tmp[i, j] = (1.5 if i == j else 0.0) - 0.5 * g
        _matmul(r, tmp, tmp2)
        _copy(tmp2, r)
        err = orth_error(r)


@jit
def exp_increments(rotvec: FloatArray, n: int, out: FloatArray) -> None:
    """M_k = Exp(S(θ_k)) of rows ``0 .. n − 1`` of ``rotvec`` ``(B, 3)`` into ``out`` ``(B, 3, 3)``."""
    for j in range(n):
        rodrigues(rotvec[j, 0], rotvec[j, 1], rotvec[j, 2], out[j])


@jit
def forward_increments(rotvec: FloatArray, n: int, out: FloatArray) -> None:
    """Forward Euler, R + h·R·S(ω): M_k = I + S(θ_k) from the zero-order hold's θ_k = h·ω_k."""
    for j in range(n):
        x, y, z = rotvec[j, 0], rotvec[j, 1], rotvec[j, 2]
        out[j, 0, 0], out[j, 0, 1], out[j, 0, 2] = 1.0, -z, y
        out[j, 1, 0], out[j, 1, 1], out[j, 1, 2] = z, 1.0, -x
        out[j, 2, 0], out[j, 2, 1], out[j, 2, 2] = -y, x, 1.0


@inline
def _skew_rc(x: float, y: float, z: float, r: int, c: int) -> float:
    """Entry (r, c) of S((x, y, z))."""
    if r == c:
        return 0.0
    if r == 0:
        return -z if c == 1 else y
    if r == 1:
        return z if c == 0 else -x
    return -y if c == 0 else x


@jit
def rk4_increments(t_ns: IntArray, k0: int, rates: FloatArray, n: int, frame: int, out: FloatArray) -> None:
    """The classic RK4 step of Ṙ = R·S(ω(t)) as one matrix M_k (S(ω)·R: every product reversed).

    With A, M, B = S(ω) at the start, middle and end of the interval, the stages
    sum to M_k = I + h/6·[A + 4M + B + h(AM + M² + MB) + ½h²(AM² + M²B) + ¼h³·AM²B].
    Products of skew matrices have closed forms, S(x)S(y) = y xᵀ − (x·y) I, so
    AM² = (a×m) mᵀ − |m|² A, M²B = m (m×b)ᵀ − |m|² B and
    AM²B = (a×m)(m×b)ᵀ − |m|² (b aᵀ − (a·b) I). For world rates, the increment
    with every product reversed is the transpose of the body one for −ω.
    Arguments as :func:`imuprop.kernels.quat.rk4_increments`, ``out`` ``(B, 3, 3)``.
    """
    sgn = 1.0 if frame == BODY else -1.0
    a, m, b = np.empty(3), np.empty(3), np.empty(3)
    am, mb = np.empty(3), np.empty(3)
    for j in range(n):
        h = (t_ns[k0 + j + 1] - t_ns[k0 + j]) * 1e-9
        for i in range(3):
            a[i], m[i], b[i] = sgn * rates[j, i], sgn * rates[j, 3 + i], sgn * rates[j, 6 + i]
        am[0], am[1], am[2] = a[1] * m[2] - a[2] * m[1], a[2] * m[0] - a[0] * m[2], a[0] * m[1] - a[1] * m[0]
        mb[0], mb[1], mb[2] = m[1] * b[2] - m[2] * b[1], m[2] * b[0] - m[0] * b[2], m[0] * b[1] - m[1] * b[0]
        a_m = a[0] * m[0] + a[1] * m[1] + a[2] * m[2]
        m_m = m[0] * m[0] + m[1] * m[1] + m[2] * m[2]
        m_b = m[0] * b[0] + m[1] * b[1] + m[2] * b[2]
        a_b = a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
        h6, h2, h3 = h / 6.0, 0.5 * h * h, 0.25 * h * h * h
        sx, sy, sz = a[0] + 4.0 * m[0] + b[0], a[1] + 4.0 * m[1] + b[1], a[2] + 4.0 * m[2] + b[2]
        for r in range(3):
            for c in range(3):
                d = 1.0 if r == c else 0.0
                second = m[r] * a[c] + m[r] * m[c] + b[r] * m[c] - (a_m + m_m + m_b) * d
                ska, skb = _skew_rc(a[0], a[1], a[2], r, c), _skew_rc(b[0], b[1], b[2], r, c)
                third = am[r] * m[c] + m[r] * mb[c] - m_m * (ska + skb)
                fourth = am[r] * mb[c] - m_m * (b[r] * a[c] - a_b * d)
                v = d + h6 * (_skew_rc(sx, sy, sz, r, c) + h * second + h2 * third + h3 * fourth)
                if frame == BODY:
                    out[j, r, c] = v
                else:
                    out[j, c, r] = v


@inline
def _mul_right(
    r: tuple[float, ...], inc: FloatArray, j: int
) -> tuple[float, float, float, float, float, float, float, float, float]:
    """R·M_j with R as nine numbers (row by row)."""
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = r
    return (
        r00 * inc[j, 0, 0] + r01 * inc[j, 1, 0] + r02 * inc[j, 2, 0],
        r00 * inc[j, 0, 1] + r01 * inc[j, 1, 1] + r02 * inc[j, 2, 1],
        r00 * inc[j, 0, 2] + r01 * inc[j, 1, 2] + r02 * inc[j, 2, 2],
        r10 * inc[j, 0, 0] + r11 * inc[j, 1, 0] + r12 * inc[j, 2, 0],
        r10 * inc[j, 0, 1] + r11 * inc[j, 1, 1] + r12 * inc[j, 2, 1],
        r10 * inc[j, 0, 2] + r11 * inc[j, 1, 2] + r12 * inc[j, 2, 2],
        r20 * inc[j, 0, 0] + r21 * inc[j, 1, 0] + r22 * inc[j, 2, 0],
        r20 * inc[j, 0, 1] + r21 * inc[j, 1, 1] + r22 * inc[j, 2, 1],
        r20 * inc[j, 0, 2] + r21 * inc[j, 1, 2] + r22 * inc[j, 2, 2],
    )


@inline
def _mul_left(
    r: tuple[float, ...], inc: FloatArray, j: int
) -> tuple[float, float, float, float, float, float, float, float, float]:
    """M_j·R with R as nine numbers (row by row)."""
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = r
    return (
        inc[j, 0, 0] * r00 + inc[j, 0, 1] * r10 + inc[j, 0, 2] * r20,
        inc[j, 0, 0] * r01 + inc[j, 0, 1] * r11 + inc[j, 0, 2] * r21,
        inc[j, 0, 0] * r02 + inc[j, 0, 1] * r12 + inc[j, 0, 2] * r22,
        inc[j, 1, 0] * r00 + inc[j, 1, 1] * r10 + inc[j, 1, 2] * r20,
        inc[j, 1, 0] * r01 + inc[j, 1, 1] * r11 + inc[j, 1, 2] * r21,
        inc[j, 1, 0] * r02 + inc[j, 1, 1] * r12 + inc[j, 1, 2] * r22,
        inc[j, 2, 0] * r00 + inc[j, 2, 1] * r10 + inc[j, 2, 2] * r20,
        inc[j, 2, 0] * r01 + inc[j, 2, 1] * r11 + inc[j, 2, 2] * r21,
        inc[j, 2, 0] * r02 + inc[j, 2, 1] * r12 + inc[j, 2, 2] * r22,
    )


@inline
def _orth_error2(r: tuple[float, ...]) -> float:
    """‖RᵀR − I‖_F² of R as nine numbers (row by row)."""
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = r
    g00 = r00 * r00 + r10 * r10 + r20 * r20 - 1.0
    g11 = r01 * r01 + r11 * r11 + r21 * r21 - 1.0
    g22 = r02 * r02 + r12 * r12 + r22 * r22 - 1.0
    g01 = r00 * r01 + r10 * r11 + r20 * r21
    g02 = r00 * r02 + r10 * r12 + r20 * r22
    g12 = r01 * r02 + r11 * r12 + r21 * r22
    return g00 * g00 + g11 * g11 + g22 * g22 + 2.0 * (g01 * g01 + g02 * g02 + g12 * g12)


@jit
def chain(inc: FloatArray, n: int, frame: int, every: int, left: int, r: FloatArray, states: FloatArray) -> int:
    """The running product over one block: R ← R·M_j (body) or M_j·R (world), j < n.

    The state is held in nine scalars: through an array, every step would wait
    on its own stores.

    Args:
        inc: ``(B, 3, 3)`` the block's increments.
        n: increments to apply.
        frame: BODY or WORLD.
        every: re-orthonormalise after every ``every``-th step; 0 never.
        left: steps until the next re-orthonormalisation.
        r: ``(3, 3)`` R before the block, replaced by R after it.
        states: ``(B, 3, 3)`` written with each R before re-orthonormalisation (for :func:`outputs`).

    Returns:
        The countdown after the block.
    """
    tmp = np.empty((3, 3))
    tmp2 = np.empty((3, 3))
    x = (r[0, 0], r[0, 1], r[0, 2], r[1, 0], r[1, 1], r[1, 2], r[2, 0], r[2, 1], r[2, 2])
    for j in range(n):
        x = _mul_right(x, inc, j) if frame == BODY else _mul_left(x, inc, j)
        r00, r01, r02, r10, r11, r12, r20, r21, r22 = x
        states[j, 0, 0], states[j, 0, 1], states[j, 0, 2] = r00, r01, r02
        states[j, 1, 0], states[j, 1, 1], states[j, 1, 2] = r10, r11, r12
        states[j, 2, 0], states[j, 2, 1], states[j, 2, 2] = r20, r21, r22
        left -= 1
        if left == 0:
            left = every
            if _orth_error2(x) >= 1e-30:  # else orthonormalize would return at once
                _copy(states[j], r)
                orthonormalize(r, tmp, tmp2, orth_error(r))
                x = (r[0, 0], r[0, 1], r[0, 2], r[1, 0], r[1, 1], r[1, 2], r[2, 0], r[2, 1], r[2, 2])
    r[0, 0], r[0, 1], r[0, 2], r[1, 0], r[1, 1], r[1, 2], r[2, 0], r[2, 1], r[2, 2] = x
    return left


@jit
def outputs(states: FloatArray, n: int, k0: int, out_q: FloatArray, out_orth: FloatArray, out_det: FloatArray) -> None:
    """Rows k0 + 1 .. k0 + n: ‖RᵀR − I‖_F, det R − 1 and the unit quaternion of the states ``(B, 3, 3)``."""
    for j in range(n):
        r = states[j]
        k = k0 + j + 1
        out_orth[k] = orth_error(r)
        out_det[k] = det(r) - 1.0
        out_q[k, 0], out_q[k, 1], out_q[k, 2], out_q[k, 3] = matrix_to_quat(r)


__all__ = [
    "chain",
    "det",
    "exp_increments",
    "forward_increments",
    "matrix_to_quat",
    "orth_error",
    "orthonormalize",
    "outputs",
    "quat_to_matrix",
    "rk4_increments",
    "rodrigues",
]
