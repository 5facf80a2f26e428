"""Vectorised rotation helpers on numpy arrays.

Conventions, exactly (they are those of the whole package):

* Quaternions are Hamilton (i² = j² = k² = ijk = −1), stored **scalar first**
  ``(..., 4)`` as ``(w, x, y, z)``. A unit quaternion q_ib rotates body
  coordinates into world coordinates: p_i = q ⊗ (0, p_b) ⊗ q*, the same map as
  the rotation matrix R_ib = :func:`quat_to_matrix` (q).
* Rotation vectors ``(..., 3)`` are axis × angle in rad (the angle is not halved).
* Euler angles are ZYX: R = Rz(yaw)·Ry(pitch)·Rx(roll) — intrinsic z-y′-x″, or
  extrinsic x-y-z; ``scipy.spatial.transform.Rotation.from_euler('ZYX',
  [yaw, pitch, roll])``. Arrays hold ``(..., 3)`` as **(roll, pitch, yaw)** in rad,
  roll and yaw in (−π, π], pitch in [−π/2, π/2].

Every function accepts any leading shape and broadcasts where it says so.
Inputs are not re-normalised unless the docstring says so.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]

# Below this rotation angle (rad) the Taylor series of sin(θ/2)/θ is used: its
# error there is ~θ⁴/3840·θ⁰, far below float64 resolution.
_SMALL_ANGLE = 1e-4


def _f64(a: ArrayLike) -> FloatArray:
    return np.asarray(a, dtype=np.float64)


#: Rows of a long array worked at a time (:func:`blockwise`).
BLOCK_ROWS = 8192


def blockwise(fn: Callable[..., FloatArray], *arrays: FloatArray) -> FloatArray:
    """``fn(*arrays)`` for arrays of the same rows along their first axis, :data:`BLOCK_ROWS` rows at a time.

    ``fn`` works row by row. Elementwise work on a long array done a block at
    a time keeps its temporaries in cache instead of on fresh pages, and gives
    the same bits. Arrays of one row (a single quaternion) go to ``fn`` whole.
    """
    if arrays[0].ndim < 2 or arrays[0].shape[0] <= BLOCK_ROWS:
        return fn(*arrays)
    n = arrays[0].shape[0]
    out: FloatArray | None = None
    for k in range(0, n, BLOCK_ROWS):
        part = fn(*(a[k : k + BLOCK_ROWS] for a in arrays))
        if out is None:
            out = np.empty((n, *part.shape[1:]), dtype=part.dtype)
        out[k : k + BLOCK_ROWS] = part
    assert out is not None
    return out


def quat_multiply(p: ArrayLike, q: ArrayLike) -> FloatArray:
    """Hamilton product p ⊗ q of ``(..., 4)`` wxyz quaternions (broadcasting)."""
    return _blockwise_pair(_quat_multiply, p, q)


def _blockwise_pair(fn: Callable[[FloatArray, FloatArray], FloatArray], a: ArrayLike, b: ArrayLike) -> FloatArray:
    """``fn`` of two ``(..., 4)`` arrays broadcast to one shape, :func:`blockwise`."""
    a, b = _f64(a), _f64(b)
    shape = np.broadcast_shapes(a.shape, b.shape)
    return blockwise(fn, np.broadcast_to(a, shape), np.broadcast_to(b, shape))


def _quat_multiply(p: FloatArray, q: FloatArray) -> FloatArray:
    pw, px, py, pz = p[..., 0], p[..., 1], p[..., 2], p[..., 3]
    qw, qx, qy, qz = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    out = np.empty(p.shape)
    out[..., 0] = pw * qw - px * qx - py * qy - pz * qz
    out[..., 1] = pw * qx + px * qw + py * qz - pz * qy
    out[..., 2] = pw * qy - px * qz + py * qw + pz * qx
    out[..., 3] = pw * qz + px * qy - py * qx + pz * qw
    return out


def quat_conjugate(q: ArrayLike) -> FloatArray:
    """Conjugate (w, −x, −y, −z); the inverse of a unit quaternion."""
    out = _f64(q).copy()
    out[..., 1:] *= -1.0
    return out


def row_norms(v: ArrayLike) -> FloatArray:
    """‖v_i‖ of each row of ``v`` ``(N, k)``, as ``np.linalg.norm(v, axis=1)``; ``inf`` where the squares overflow.

    For measured values, which may hold any double: a row past about 1e154 is
    ``inf`` here without numpy's overflow warning (a line on the terminal beside
    the tool's own), and so fails any tolerance it is held to.
    """
    with np.errstate(over="ignore"):
        out: FloatArray = np.linalg.norm(_f64(v), axis=1)
    return out


def quat_normalize(q: ArrayLike) -> FloatArray:
    """Scale ``(..., 4)`` quaternions to unit norm.

    The norm is summed column by column, in the order ``np.linalg.norm`` sums a
    row (the same bits), at about half its cost: numpy reduces a short last axis slowly.
    """
    q = _f64(q)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    out: FloatArray = q / np.sqrt(w * w + x * x + y * y + z * z)[..., None]
    return out


def quat_canonical(q: ArrayLike) -> FloatArray:
    """The same rotations with w ≥ 0 (q and −q are one rotation)."""
    q = _f64(q)
    return np.where(q[..., :1] < 0.0, -q, q)


def quat_exp(rotvec: ArrayLike) -> FloatArray:
    """Unit quaternion of a rotation vector: (cos(θ/2), sin(θ/2)·θ̂), θ = ‖rotvec‖ rad.

    Args:
        rotvec: ``(..., 3)`` axis × angle in rad.

    Returns:
        ``(..., 4)`` wxyz unit quaternions.
    """
    v = _f64(rotvec)
    theta2 = np.sum(v * v, axis=-1)
    theta = np.sqrt(theta2)
    small = theta < _SMALL_ANGLE
    safe = np.where(small, 1.0, theta)
    # sin(θ/2)/θ with its Taylor series 1/2 − θ²/48 + θ⁴/3840 near zero.
    k = np.where(small, 0.5 - theta2 / 48.0 + theta2 * theta2 / 3840.0, np.sin(0.5 * safe) / safe)
    return np.concatenate([np.cos(0.5 * theta)[..., None], k[..., None] * v], axis=-1)


def quat_log(q: ArrayLike) -> FloatArray:
    """Rotation vector of a unit quaternion, angle in [0, π] (q and −q give the same).

    Args:
        q: ``(..., 4)`` wxyz unit quaternions.

    Returns:
        ``(..., 3)`` axis × angle in rad.
    """
    return blockwise(_quat_log, _f64(q))


def _quat_log(q: FloatArray) -> FloatArray:
    """:func:`quat_log` of a block; the canonical row's sign (w ≥ 0) is taken into the factor k.

    k·(−v) and (−k)·v are the same number, and ‖v‖ is summed in the order
    ``np.linalg.norm`` sums a row, column by column: the same bits as
    negating the rows first, without their copy.
    """
    return _log_of(q[..., 0], q[..., 1], q[..., 2], q[..., 3])


def _log_of(w: FloatArray, x: FloatArray, y: FloatArray, z: FloatArray) -> FloatArray:
    """:func:`_quat_log` of the quaternions whose components are w, x, y, z."""
    negative = w < 0.0
    w = np.where(negative, -w, w)
    s = np.sqrt(x * x + y * y + z * z)
    angle = 2.0 * np.arctan2(s, w)
    small = s < 1e-12
    # angle/s → 2/w near zero, where atan2(s, w) ≈ s/w.
    k = np.where(small, 2.0 / np.where(w == 0, 1.0, w), angle / np.where(small, 1.0, s))
    k = np.where(negative, -k, k)
    out = np.empty((*w.shape, 3))
    out[..., 0], out[..., 1], out[..., 2] = k * x, k * y, k * z
    return out


def quat_to_matrix(q: ArrayLike) -> FloatArray:
    """Rotation matrices ``(..., 3, 3)`` of unit quaternions ``(..., 4)`` (R_ib from q_ib)."""
    q = _f64(q)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    xx, yy, zz = x * x, y * y, z * z
    xy, xz, yz = x * y, x * z, y * z
    wx, wy, wz = w * x, w * y, w * z
    return quadratic_to_matrix(1, xx, yy, zz, xy, xz, yz, wx, wy, wz)


def quadratic_to_matrix(  # noqa: PLR0917
    one: float | FloatArray, xx: FloatArray, yy: FloatArray, zz: FloatArray, xy: FloatArray, xz: FloatArray,
    yz: FloatArray, wx: FloatArray, wy: FloatArray, wz: FloatArray,
) -> FloatArray:  # fmt: skip
    """``(..., 3, 3)`` R(q) from a unit quaternion's products of components (``one`` for w² + x² + y² + z²).

    R is linear in them, so the same terms weighted and summed (``one`` the
    sum of the weights) give the weighted sum of the matrices.
    """
    out = np.empty((*np.shape(xx), 3, 3))
    out[..., 0, 0], out[..., 0, 1], out[..., 0, 2] = one - 2 * (yy + zz), 2 * (xy - wz), 2 * (xz + wy)
    out[..., 1, 0], out[..., 1, 1], out[..., 1, 2] = 2 * (xy + wz), one - 2 * (xx + zz), 2 * (yz - wx)
    out[..., 2, 0], out[..., 2, 1], out[..., 2, 2] = 2 * (xz - wy), 2 * (yz + wx), one - 2 * (xx + yy)
    return out


def matrix_to_quat(matrix: ArrayLike) -> FloatArray:
    """Unit quaternions (w ≥ 0) of rotation matrices ``(..., 3, 3)`` (Shepperd's method).

    The largest of the four squared components is computed from the diagonal
    and the others from off-diagonal sums, so precision holds near π too.
    """
    m = _f64(matrix)
    m00, m11, m22 = m[..., 0, 0], m[..., 1, 1], m[..., 2, 2]
    trace = m00 + m11 + m22
    cands = np.stack(
        [
            np.stack(
                [1 + trace, m[..., 2, 1] - m[..., 1, 2], m[..., 0, 2] - m[..., 2, 0], m[..., 1, 0] - m[..., 0, 1]], -1
            ),
            np.stack(
                [
                    m[..., 2, 1] - m[..., 1, 2],
                    1 + m00 - m11 - m22,
                    m[..., 0, 1] + m[..., 1, 0],
                    m[..., 0, 2] + m[..., 2, 0],
                ],
                -1,
            ),
            np.stack(
                [
                    m[..., 0, 2] - m[..., 2, 0],
                    m[..., 0, 1] + m[..., 1, 0],
                    1 - m00 + m11 - m22,
                    m[..., 1, 2] + m[..., 2, 1],
                ],
                -1,
            ),
            np.stack(
                [
                    m[..., 1, 0] - m[..., 0, 1],
                    m[..., 0, 2] + m[..., 2, 0],
                    m[..., 1, 2] + m[..., 2, 1],
                    1 - m00 - m11 + m22,
                ],
                -1,
            ),
        ],
        axis=-2,
    )
    pick = np.argmax(np.stack([trace, m00, m11, m22], axis=-1), axis=-1)
    q = np.take_along_axis(cands, pick[..., None, None], axis=-2)[..., 0, :]
    return quat_canonical(quat_normalize(q))


def euler_zyx_to_quat(rpy: ArrayLike) -> FloatArray:
    """Quaternions of ZYX Euler angles ``(..., 3)`` = (roll, pitch, yaw) in rad.

    q = qz(yaw) ⊗ qy(pitch) ⊗ qx(roll), i.e. R = Rz·Ry·Rx.
    """
    a = 0.5 * _f64(rpy)
    cr, sr = np.cos(a[..., 0]), np.sin(a[..., 0])
    cp, sp = np.cos(a[..., 1]), np.sin(a[..., 1])
    cy, sy = np.cos(a[..., 2]), np.sin(a[..., 2])
    return np.stack(
        [
            cy * cp * cr + sy * sp * sr,
            cy * cp * sr - sy * sp * cr,
            cy * sp * cr + sy * cp * sr,
            sy * cp * cr - cy * sp * sr,
        ],
        axis=-1,
    )


def quat_to_euler_zyx(q: ArrayLike) -> FloatArray:
    """ZYX Euler angles (roll, pitch, yaw) in rad of unit quaternions ``(..., 4)``.

    At gimbal lock (pitch = ±π/2, where only roll ∓ yaw is defined) roll is set
    to 0 and the whole rotation about the vertical goes into yaw, as scipy does.
    Pitch is computed as atan2(sin, cos) so that it stays accurate near ±π/2.
    """
    return blockwise(_quat_to_euler, _f64(q))


def _quat_to_euler(q: FloatArray) -> FloatArray:
    out = np.empty((*q.shape[:-1], 3))
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    sin_p = 2.0 * (w * y - x * z)
    r21, r22 = 2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y)
    r10, r00 = 2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z)
    cos_p = np.hypot(r21, r22)
    out[..., 1] = np.arctan2(sin_p, cos_p)
    out[..., 0] = np.arctan2(r21, r22)
    out[..., 2] = np.arctan2(r10, r00)
    locked = cos_p < 1e-12
    if np.any(locked):
        r01, r11 = 2.0 * (x * y - w * z), 1.0 - 2.0 * (x * x + z * z)
        out[locked, 0] = 0.0
        out[locked, 2] = np.arctan2(-r01[locked], r11[locked])
    return out


def euler_zyx_to_matrix(rpy: ArrayLike) -> FloatArray:
    """R = Rz(yaw)·Ry(pitch)·Rx(roll) ``(..., 3, 3)`` of (roll, pitch, yaw) ``(..., 3)`` in rad."""
    e = _f64(rpy)
    ca, sa = np.cos(e[..., 0]), np.sin(e[..., 0])
    cb, sb = np.cos(e[..., 1]), np.sin(e[..., 1])
    cg, sg = np.cos(e[..., 2]), np.sin(e[..., 2])
    rows = [
        [cb * cg, sa * sb * cg - ca * sg, sa * sg + ca * sb * cg],
        [cb * sg, ca * cg + sa * sb * sg, ca * sb * sg - sa * cg],
        [-sb, sa * cb, ca * cb],
    ]
    return np.stack([np.stack(r, axis=-1) for r in rows], axis=-2)


def matrix_to_euler_zyx(matrix: ArrayLike) -> FloatArray:
    """(roll, pitch, yaw) in rad of rotation matrices; gimbal lock as :func:`quat_to_euler_zyx`."""
    return quat_to_euler_zyx(matrix_to_quat(matrix))


def geodesic_angle(q_a: ArrayLike, q_b: ArrayLike) -> FloatArray:
    """Angle in rad of the rotation between two orientations, in [0, π] (broadcasting).

    Computed as 2·atan2(‖vec(q_a⁻¹ ⊗ q_b)‖, |w|), which is exact for small angles
    (unlike acos of a dot product). Inputs need not be exactly unit.
    """
    d = quat_multiply(quat_conjugate(q_a), q_b)
    out: FloatArray = 2.0 * np.arctan2(np.linalg.norm(d[..., 1:], axis=-1), np.abs(d[..., 0]))
    return out


def rotate(q: ArrayLike, v: ArrayLike) -> FloatArray:
    """Rotate vectors ``(..., 3)`` by unit quaternions: R(q)·v (broadcasting)."""
    q, v = _f64(q), _f64(v)
    w, u = q[..., :1], q[..., 1:]
    t = 2.0 * np.cross(u, v)
    return v + w * t + np.cross(u, t)


def rotvec_between(q_a: ArrayLike, q_b: ArrayLike) -> FloatArray:
    """The rotation vector from q_a to q_b in q_a's own frame, log(q_a⁻¹ ⊗ q_b), in rad (broadcasting).

    Args:
        q_a: ``(..., 4)`` wxyz unit quaternions.
        q_b: ``(..., 4)`` wxyz unit quaternions.

    Returns:
        ``(..., 3)``: the same bits as ``quat_log(quat_multiply(quat_conjugate(q_a), q_b))``,
        a block at a time (:func:`blockwise`), without the whole product in memory.
    """
    return _blockwise_pair(_rotvec_between, q_a, q_b)


def _rotvec_between(q_a: FloatArray, q_b: FloatArray) -> FloatArray:
    # _quat_multiply(quat_conjugate(q_a), q_b) with the conjugate's signs taken into its sums:
    # x + (−y) is x − y and x − (−y) is x + y, so these are its bits.
    aw, ax, ay, az = q_a[..., 0], q_a[..., 1], q_a[..., 2], q_a[..., 3]
    bw, bx, by, bz = q_b[..., 0], q_b[..., 1], q_b[..., 2], q_b[..., 3]
    w = aw * bw + ax * bx + ay * by + az * bz
    x = aw * bx - ax * bw - ay * bz + az * by
    y = aw * by + ax * bz - ay * bw - az * bx
    z = aw * bz - ax * by + ay * bx - az * bw
    return _log_of(w, x, y, z)


def quat_slerp(q0: ArrayLike, q1: ArrayLike, u: ArrayLike) -> FloatArray:
    """Spherical linear interpolation from q0 (u = 0) to q1 (u = 1) along the short arc.

    Args:
        q0: ``(..., 4)`` unit quaternions.
        q1: ``(..., 4)`` unit quaternions.
        u: ``(...)`` fractions, usually in [0, 1].
    """
    q0, q1, u = _f64(q0), _f64(q1), _f64(u)
    shape = np.broadcast_shapes(q0.shape, q1.shape, (*u.shape, 1))
    return blockwise(_slerp, np.broadcast_to(q0, shape), np.broadcast_to(q1, shape), np.broadcast_to(u, shape[:-1]))


def _slerp(q0: FloatArray, q1: FloatArray, u: FloatArray) -> FloatArray:
    dot = np.sum(q0 * q1, axis=-1, keepdims=True)
    q1 = np.where(dot < 0.0, -q1, q1)
    delta = rotvec_between(q0, q1)
    return quat_normalize(quat_multiply(q0, quat_exp(u[..., None] * delta)))


def skew(v: ArrayLike) -> FloatArray:
    """S(v) ``(..., 3, 3)`` with S(v)·p = v × p."""
    v = _f64(v)
    z = np.zeros(v.shape[:-1])
    x, y, w = v[..., 0], v[..., 1], v[..., 2]
    return np.stack(
        [np.stack([z, -w, y], -1), np.stack([w, z, -x], -1), np.stack([-y, x, z], -1)],
        axis=-2,
    )


def wxyz_to_xyzw(q: ArrayLike) -> FloatArray:
    """Scalar-first to scalar-last (ROS, TUM, scipy, Rerun)."""
    return np.roll(_f64(q), -1, axis=-1)


def xyzw_to_wxyz(q: ArrayLike) -> FloatArray:
    """Scalar-last (ROS, TUM, scipy, Rerun) to scalar-first."""
    return np.roll(_f64(q), 1, axis=-1)


def parse_rpy_deg(text: str) -> FloatArray:
    """Parse ``"ROLL,PITCH,YAW"`` in degrees to (roll, pitch, yaw) in rad.

    Raises:
        ValueError: if it is not three comma-separated finite numbers.
    """
    parts = [p.strip() for p in text.split(",")]
    if len(parts) != 3:
        raise ValueError(f"expected ROLL,PITCH,YAW in degrees, found {text!r}")
    values: list[Any] = [float(p) for p in parts]
    out = np.radians(np.array(values, dtype=np.float64))
    if not np.all(np.isfinite(out)):
        raise ValueError(f"expected finite ROLL,PITCH,YAW in degrees, found {text!r}")
    return out
