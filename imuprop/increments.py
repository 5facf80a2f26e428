"""Orientation from rotation increments (delta angles), without going through rates.

A delta-angle gyro reports Δθ_k = ∫ω dt over [t_{k-1}, t_k], integrated by the
sensor itself. Turning those into rates and integrating again would only add
the error of a rate model; here each interval's rotation vector is formed from
the increments directly and composed with the exponential map
(``docs/kinematics.md``, "Rotation increments"):

- ``delta``: θ_k = Δθ_k − b·h_k. Exact when the rotation axis is fixed over the
  interval; otherwise it misses the commutator (coning) term, a local error
  O(h³), so the run is second order.
- ``coning``: θ_k = Δθ_k + s·c_k·(Δθ_{k-1} × Δθ_k), c_k = h_k² / (6·h_{k-1}·(h_{k-1} + h_k))
  (1/12 on a regular clock), s = +1 for body-frame increments and −1 for world-frame
  ones: the two-sample coning correction, the exact coning term of a rate linear over
  the two intervals. It leaves a local error O(h⁴): the run is third order. The first
  interval of a stream or segment has no previous increment and gets none.

The bias b (rad/s) is subtracted as b·h_k before the correction. The running
product is a compiled loop over the precomputed θ, sharing the exponential and
product helpers of :mod:`imuprop.kernels`.
"""

# Compiled kernels take their scalars and arrays positionally, as in imuprop.kernels.
# ruff: noqa: PLR0917

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from imuprop import kernels as kn

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


def rotation_vectors(
    t_ns: IntArray, dtheta_b: FloatArray, *, bias_rad_s: FloatArray, coning: bool, world: bool = False
) -> FloatArray:
    """Each interval's rotation vector θ_k from the increments (module docstring).

    Args:
        t_ns: ``(N,) int64`` strictly increasing sample times.
        dtheta_b: ``(N, 3)`` rad; row k is the increment over [t_{k-1}, t_k] (row 0 unused).
        bias_rad_s: ``(3,)`` rad/s, removed as b·h from each increment.
        coning: add the two-sample coning correction.
        world: the increments are resolved in the world frame (the correction changes sign).

    Returns:
        ``(N − 1, 3)`` rad: row k − 1 is the rotation over [t_{k-1}, t_k].
    """
    h = np.diff(t_ns).astype(np.float64) * 1e-9
    d = dtheta_b[1:] - h[:, None] * np.asarray(bias_rad_s, dtype=np.float64)[None, :]
    if not coning or d.shape[0] < 2:
        return np.ascontiguousarray(d)
    c = h[1:] ** 2 / (6.0 * h[:-1] * (h[:-1] + h[1:]))
    theta = d.copy()
    theta[1:] += (-1.0 if world else 1.0) * c[:, None] * np.cross(d[:-1], d[1:])
    return theta


@kn._jit
def quat_product(
    theta: FloatArray, q0: FloatArray, frame: int, every: int, out_q: FloatArray, out_norm_err: FloatArray
) -> None:
    """q_k = q_{k-1} ⊗ exp(θ_k) (body) or exp(θ_k) ⊗ q_{k-1} (world), re-normalised every ``every`` steps.

    Args:
        theta: ``(N − 1, 3)`` rotation vectors, rad.
        q0: ``(4,)`` wxyz at the first sample.
        frame: ``kernels.BODY`` or ``kernels.WORLD``.
        every: steps between re-normalisations; 0 never.
        out_q: ``(N, 4)`` written with the state.
        out_norm_err: ``(N,)`` written with ‖q‖ − 1 before re-normalisation.
    """
    qw, qx, qy, qz = q0[0], q0[1], q0[2], q0[3]
    out_q[0, 0], out_q[0, 1], out_q[0, 2], out_q[0, 3] = qw, qx, qy, qz
    out_norm_err[0] = math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz) - 1.0
    left = every
    for k in range(theta.shape[0]):
        ew, ex, ey, ez = kn._qexp(theta[k, 0], theta[k, 1], theta[k, 2])
        if frame == kn.BODY:
            qw, qx, qy, qz = kn._qmul(qw, qx, qy, qz, ew, ex, ey, ez)
        else:
            qw, qx, qy, qz = kn._qmul(ew, ex, ey, ez, qw, qx, qy, qz)
        n2 = qw * qw + qx * qx + qy * qy + qz * qz
        out_norm_err[k + 1] = math.sqrt(n2) - 1.0
        left -= 1
        if left == 0:
            left = every
            f = kn._inv_sqrt(n2)
            qw, qx, qy, qz = qw * f, qx * f, qy * f, qz * f
        out_q[k + 1, 0], out_q[k + 1, 1], out_q[k + 1, 2], out_q[k + 1, 3] = qw, qx, qy, qz


@kn._jit
def matrix_product(
    theta: FloatArray, q0: FloatArray, frame: int, every: int, out_q: FloatArray, out_orth: FloatArray,
    out_det: FloatArray,
) -> None:  # fmt: skip
    """R_k = R_{k-1}·Exp(S(θ_k)) (body) or Exp(S(θ_k))·R_{k-1} (world), re-orthonormalised every ``every`` steps.

    Args:
        theta: ``(N − 1, 3)`` rotation vectors, rad.
        q0: ``(4,)`` wxyz at the first sample, turned into R_0.
        frame: ``kernels.BODY`` or ``kernels.WORLD``.
        every: steps between re-orthonormalisations; 0 never.
        out_q: ``(N, 4)`` the state as a unit quaternion.
        out_orth: ``(N,)`` ‖RᵀR − I‖_F before re-orthonormalisation.
        out_det: ``(N,)`` det R − 1 before re-orthonormalisation.
    """
    r = np.empty((3, 3))
    e = np.empty((3, 3))
    tmp = np.empty((3, 3))
    kn._quat_to_matrix(q0[0], q0[1], q0[2], q0[3], r)
    kn._matrix_outputs(0, r, out_q, out_orth, out_det)
    left = every
    for k in range(theta.shape[0]):
        kn._rodrigues(theta[k, 0], theta[k, 1], theta[k, 2], e)
        if frame == kn.BODY:
            kn._matmul(r, e, tmp)
        else:
            kn._matmul(e, r, tmp)
        r[:, :] = tmp
        err = kn._matrix_outputs(k + 1, r, out_q, out_orth, out_det)
        left -= 1
        if left == 0:
            left = every
            kn._orthonormalize(r, tmp, e, err)


__all__ = ["matrix_product", "quat_product", "rotation_vectors"]
