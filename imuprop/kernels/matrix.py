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
def _skew(x: float, y: float, z: float, out: FloatArray) -> None:
    out[0, 0], out[0, 1], out[0, 2] = 0.0, -z, y
    out[1, 0], out[1, 1], out[1, 2] = z, 0.0, -x
    out[2, 0], out[2, 1], out[2, 2] = -y, x, 0.0


@inline
def _prod(a: FloatArray, b: FloatArray, frame: int, out: FloatArray) -> None:
    """A·B for body rates, B·A for world rates."""
    if frame == BODY:
        _matmul(a, b, out)
    else:
        _matmul(b, a, out)


@jit
def rk4_increments(t_ns: IntArray, k0: int, rates: FloatArray, n: int, frame: int, out: FloatArray) -> None:
    """The classic RK4 step of Ṙ = R·S(ω(t)) as one matrix M_k (S(ω)·R: every product reversed).

    With A, M, B = S(ω) at the start, middle and end of the interval, the stages
    are K1 = A, K2 = M + ½h·AM, K3 = M + ½h·M² + ¼h²·AM², K4 = B + h·MB + ½h²·M²B + ¼h³·AM²B,
    and M_k = I + h/6·(K1 + 2K2 + 2K3 + K4). Arguments as :func:`imuprop.kernels.quat.rk4_increments`,
    ``out`` ``(B, 3, 3)``.
    """
    a, m, b = np.empty((3, 3)), np.empty((3, 3)), np.empty((3, 3))
    am, mm, amm = np.empty((3, 3)), np.empty((3, 3)), np.empty((3, 3))
    mb, mmb, ammb = np.empty((3, 3)), np.empty((3, 3)), np.empty((3, 3))
    for j in range(n):
        h = (t_ns[k0 + j + 1] - t_ns[k0 + j]) * 1e-9
        _skew(rates[j, 0], rates[j, 1], rates[j, 2], a)
        _skew(rates[j, 3], rates[j, 4], rates[j, 5], m)
        _skew(rates[j, 6], rates[j, 7], rates[j, 8], b)
        _prod(a, m, frame, am)
        _matmul(m, m, mm)
        _prod(a, mm, frame, amm)
        _prod(m, b, frame, mb)
        _prod(mm, b, frame, mmb)
        _prod(amm, b, frame, ammb)
        h6, hh = h / 6.0, 0.5 * h
        for r in range(3):
            for c in range(3):
                k2 = m[r, c] + hh * am[r, c]
                k3 = m[r, c] + hh * mm[r, c] + hh * hh * amm[r, c]
                k4 = b[r, c] + h * mb[r, c] + h * hh * mmb[r, c] + h * hh * hh * ammb[r, c]
                out[j, r, c] = (1.0 if r == c else 0.0) + h6 * (a[r, c] + 2.0 * (k2 + k3) + k4)


@jit
def chain(inc: FloatArray, n: int, frame: int, every: int, left: int, r: FloatArray, states: FloatArray) -> int:
    """The running product over one block: R ← R·M_j (body) or M_j·R (world), j < n.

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
    for j in range(n):
        if frame == BODY:
            _matmul(r, inc[j], tmp)
        else:
            _matmul(inc[j], r, tmp)
        _copy(tmp, r)
        _copy(r, states[j])
        left -= 1
        if left == 0:
            left = every
            orthonormalize(r, tmp, tmp2, orth_error(r))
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
