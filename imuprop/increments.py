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
product is that of the rate integrators (:mod:`imuprop.kernels.quat`,
:mod:`imuprop.kernels.matrix`), fed the precomputed θ block by block.
"""

# The products take their scalars and arrays positionally, as the kernels they drive.
# ruff: noqa: PLR0917

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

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


def quat_product(
    theta: FloatArray, q0: FloatArray, frame: int, every: int, out_q: FloatArray, out_norm_err: FloatArray
) -> None:
    """q_k = q_{k-1} ⊗ exp(θ_k) (body) or exp(θ_k) ⊗ q_{k-1} (world), re-normalised every ``every`` steps.

    The quaternion kernels of the rate integrators, block by block: their
    exponential increments and running product, fed the rotation vectors.

    Args:
        theta: ``(N − 1, 3)`` rotation vectors, rad.
        q0: ``(4,)`` wxyz at the first sample.
        frame: ``kernels.BODY`` or ``kernels.WORLD``.
        every: steps between re-normalisations; 0 never.
        out_q: ``(N, 4)`` the states.
        out_norm_err: ``(N,)`` ‖q‖ − 1 before re-normalisation.
    """
    from imuprop.kernels import quat

    state = np.ascontiguousarray(q0, dtype=np.float64).copy()
    out_q[0] = state
    out_norm_err[0] = math.sqrt(float(state @ state)) - 1.0
    n = theta.shape[0]
    size = max(min(_BLOCK, n), 1)
    inc = np.empty((size, 4))
    left = every
    for k0 in range(0, n, size):
        k1 = min(k0 + size, n)
        quat.exp_increments(theta[k0:k1], k1 - k0, inc)
        left = quat.chain(inc, k1 - k0, frame, every, left, state, k0, out_q, out_norm_err)


def matrix_product(
    theta: FloatArray, q0: FloatArray, frame: int, every: int, out_q: FloatArray, out_orth: FloatArray,
    out_det: FloatArray,
) -> None:  # fmt: skip
    """R_k = R_{k-1}·Exp(S(θ_k)) (body) or Exp(S(θ_k))·R_{k-1} (world), re-orthonormalised every ``every`` steps.

    The matrix kernels of the rate integrators, block by block, fed the rotation vectors.

    Args:
        theta: ``(N − 1, 3)`` rotation vectors, rad.
        q0: ``(4,)`` wxyz at the first sample, turned into R_0.
        frame: ``kernels.BODY`` or ``kernels.WORLD``.
        every: steps between re-orthonormalisations; 0 never.
        out_q: ``(N, 4)`` the state as a unit quaternion.
        out_orth: ``(N,)`` ‖RᵀR − I‖_F before re-orthonormalisation.
        out_det: ``(N,)`` det R − 1 before re-orthonormalisation.
    """
    from imuprop import so3
    from imuprop.kernels import matrix

    n = theta.shape[0]
    size = max(min(_BLOCK, n), 1)
    inc, states = np.empty((size, 3, 3)), np.empty((size, 3, 3))
    r = np.ascontiguousarray(so3.quat_to_matrix(q0))
    states[0] = r
    matrix.outputs(states, 1, -1, out_q, out_orth, out_det)
    left = every
    for k0 in range(0, n, size):
        k1 = min(k0 + size, n)
        matrix.exp_increments(theta[k0:k1], k1 - k0, inc)
        left = matrix.chain(inc, k1 - k0, frame, every, left, r, states)
        matrix.outputs(states, k1 - k0, k0, out_q, out_orth, out_det)


# Rotation vectors per block: the intermediate arrays stay in cache.
_BLOCK = 16384


__all__ = ["matrix_product", "quat_product", "rotation_vectors"]
