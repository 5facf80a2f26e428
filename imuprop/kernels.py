"""Compiled sequential loops of the integrators (numba, ``cache=True``).

One kernel per method × solver family; the ω model and the frame of ω are
integer arguments. Kernels write into arrays the caller allocated and return
nothing, so memory is the input and output arrays only. The update formulas
are derived in ``docs/kinematics.md``.

Importing this module imports numba; :mod:`imuprop.integrate` imports it only
when an integration actually runs.
"""

# Compiled kernels take their scalars and arrays positionally: numba dispatch is fastest that way.
# ruff: noqa: PLR0917

from __future__ import annotations

import os
import sys
from pathlib import Path


def _configure_numba_cache() -> None:
    """Point numba's cache at a user cache directory when the package directory is read-only.

    Numba reads ``NUMBA_CACHE_DIR`` when it is first imported, so this runs
    before ``import numba``. A value the user set is left alone.
    """
    if os.environ.get("NUMBA_CACHE_DIR"):
        return
    package_dir = Path(__file__).resolve().parent
    if os.access(package_dir, os.W_OK):
        return
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    os.environ["NUMBA_CACHE_DIR"] = str(Path(base) / "imuprop" / "numba")
    if "numba" in sys.modules:
        from numba.core import config

        config.reload_config()  # type: ignore[no-untyped-call]


_configure_numba_cache()

import math  # noqa: E402

import numba  # noqa: E402
import numpy as np  # noqa: E402
from numpy.typing import NDArray  # noqa: E402

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

ZOH, LINEAR, CUBIC = 0, 1, 2
BODY, WORLD = 0, 1
RK4, FORWARD = 0, 1

# sin(x)/x and (1 − cos x)/x² use their Taylor series below this angle (rad).
_SMALL = 1e-4
# 1/cos β in the Euler-rate matrices is evaluated with |cos β| at least this, so the run stays finite.
COS_PITCH_FLOOR = 1e-12
_GAUSS = math.sqrt(3.0) / 6.0
_MAGNUS = math.sqrt(3.0) / 12.0

_jit = numba.njit(cache=True, fastmath=False, nogil=True)


# --- ω between samples ------------------------------------------------------------


@_jit
def _lagrange4(x0: float, x1: float, x2: float, x3: float, x: float) -> tuple[float, float, float, float]:
    """Lagrange weights at x of the cubic through the nodes x0..x3 (any spacing)."""
    d0, d1, d2, d3 = x - x0, x - x1, x - x2, x - x3
    l0 = d1 * d2 * d3 / ((x0 - x1) * (x0 - x2) * (x0 - x3))
    l1 = d0 * d2 * d3 / ((x1 - x0) * (x1 - x2) * (x1 - x3))
    l2 = d0 * d1 * d3 / ((x2 - x0) * (x2 - x1) * (x2 - x3))
    l3 = d0 * d1 * d2 / ((x3 - x0) * (x3 - x1) * (x3 - x2))
    return l0, l1, l2, l3


@_jit
def _cubic_at(t_ns: IntArray, w: FloatArray, k: int, u1: float, u2: float) -> tuple[float, ...]:
    """ω at t_k + u1·h and t_k + u2·h from the cubic through samples k−1..k+2.

    The four nodes are shifted inwards at the ends of the log; abscissae are
    seconds relative to t_k from integer differences, so large epochs lose nothing.
    """
    n = t_ns.size
    s = min(max(k - 1, 0), n - 4)
    tk = t_ns[k]
    x0 = (t_ns[s] - tk) * 1e-9
    x1 = (t_ns[s + 1] - tk) * 1e-9
    x2 = (t_ns[s + 2] - tk) * 1e-9
    x3 = (t_ns[s + 3] - tk) * 1e-9
    h = (t_ns[k + 1] - tk) * 1e-9
    a0, a1, a2, a3 = _lagrange4(x0, x1, x2, x3, u1 * h)
    b0, b1, b2, b3 = _lagrange4(x0, x1, x2, x3, u2 * h)
    ax = a0 * w[s, 0] + a1 * w[s + 1, 0] + a2 * w[s + 2, 0] + a3 * w[s + 3, 0]
    ay = a0 * w[s, 1] + a1 * w[s + 1, 1] + a2 * w[s + 2, 1] + a3 * w[s + 3, 1]
    az = a0 * w[s, 2] + a1 * w[s + 1, 2] + a2 * w[s + 2, 2] + a3 * w[s + 3, 2]
    bx = b0 * w[s, 0] + b1 * w[s + 1, 0] + b2 * w[s + 2, 0] + b3 * w[s + 3, 0]
    by = b0 * w[s, 1] + b1 * w[s + 1, 1] + b2 * w[s + 2, 1] + b3 * w[s + 3, 1]
    bz = b0 * w[s, 2] + b1 * w[s + 1, 2] + b2 * w[s + 2, 2] + b3 * w[s + 3, 2]
    return ax, ay, az, bx, by, bz


@_jit
def _rotvec(t_ns: IntArray, w: FloatArray, k: int, model: int, sign: float) -> tuple[float, float, float]:
    """Rotation vector θ of interval [t_k, t_k+1] for the ω model (Magnus, with its commutator).

    ``sign`` is +1 for body rates (q ← q ⊗ exp θ) and −1 for world rates
    (q ← exp θ ⊗ q): the commutator term changes sign with the side.
    """
    h = (t_ns[k + 1] - t_ns[k]) * 1e-9
    if model == ZOH:
        return h * w[k, 0], h * w[k, 1], h * w[k, 2]
    if model == LINEAR or t_ns.size < 4:
        ax, ay, az = w[k, 0], w[k, 1], w[k, 2]
        bx, by, bz = w[k + 1, 0], w[k + 1, 1], w[k + 1, 2]
        c = sign * h * h / 12.0
        return (
            0.5 * h * (ax + bx) + c * (ay * bz - az * by),
            0.5 * h * (ay + by) + c * (az * bx - ax * bz),
            0.5 * h * (az + bz) + c * (ax * by - ay * bx),
        )
    ax, ay, az, bx, by, bz = _cubic_at(t_ns, w, k, 0.5 - _GAUSS, 0.5 + _GAUSS)
    c = sign * _MAGNUS * h * h
    return (
        0.5 * h * (ax + bx) + c * (ay * bz - az * by),
        0.5 * h * (ay + by) + c * (az * bx - ax * bz),
        0.5 * h * (az + bz) + c * (ax * by - ay * bx),
    )


@_jit
def _rates3(t_ns: IntArray, w: FloatArray, k: int, model: int) -> tuple[float, ...]:
    """ω at the start, middle and end of interval k (the RK4 stage times), 9 numbers."""
    ax, ay, az = w[k, 0], w[k, 1], w[k, 2]
    if model == ZOH:
        return ax, ay, az, ax, ay, az, ax, ay, az
    bx, by, bz = w[k + 1, 0], w[k + 1, 1], w[k + 1, 2]
    if model == LINEAR or t_ns.size < 4:
        return ax, ay, az, 0.5 * (ax + bx), 0.5 * (ay + by), 0.5 * (az + bz), bx, by, bz
    mx, my, mz, _, _, _ = _cubic_at(t_ns, w, k, 0.5, 0.5)
    return ax, ay, az, mx, my, mz, bx, by, bz


# --- quaternion -------------------------------------------------------------------


@_jit
def _qexp(x: float, y: float, z: float) -> tuple[float, float, float, float]:
    t2 = x * x + y * y + z * z
    if t2 < _SMALL * _SMALL:
        return 1.0 - t2 / 8.0 + t2 * t2 / 384.0, (0.5 - t2 / 48.0) * x, (0.5 - t2 / 48.0) * y, (0.5 - t2 / 48.0) * z
    t = math.sqrt(t2)
    k = math.sin(0.5 * t) / t
    return math.cos(0.5 * t), k * x, k * y, k * z


@_jit
def _qmul(
    aw: float, ax: float, ay: float, az: float, bw: float, bx: float, by: float, bz: float
) -> tuple[float, float, float, float]:
    return (
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    )


@_jit
def _qdot(
    qw: float, qx: float, qy: float, qz: float, x: float, y: float, z: float, frame: int
) -> tuple[float, float, float, float]:
    """q̇ = ½ q ⊗ (0, ω_b) (body) or ½ (0, ω_i) ⊗ q (world)."""
    if frame == BODY:
        dw, dx, dy, dz = _qmul(qw, qx, qy, qz, 0.0, x, y, z)
    else:
        dw, dx, dy, dz = _qmul(0.0, x, y, z, qw, qx, qy, qz)
    return 0.5 * dw, 0.5 * dx, 0.5 * dy, 0.5 * dz


@_jit
def _renorm_due(k: int, every: int) -> bool:
    return every > 0 and k % every == 0


@_jit
def quat_exp(
    t_ns: IntArray, w: FloatArray, q0: FloatArray, model: int, frame: int, every: int,
    out_q: FloatArray, out_norm_err: FloatArray,
) -> None:  # fmt: skip
    """Quaternion exponential integrator: q_{k+1} = q_k ⊗ exp(θ_k) (body) or exp(θ_k) ⊗ q_k (world).

    Args:
        t_ns: ``(N,)`` strictly increasing ns.
        w: ``(N, 3)`` rad/s, bias already removed.
        q0: ``(4,)`` initial wxyz.
        model: ZOH, LINEAR or CUBIC.
        frame: BODY or WORLD.
        every: re-normalise after every ``every``-th step; 0 never.
        out_q: ``(N, 4)`` written with the state.
        out_norm_err: ``(N,)`` written with ‖q‖ − 1 before re-normalisation.
    """
    n = t_ns.size
    sign = 1.0 if frame == BODY else -1.0
    qw, qx, qy, qz = q0[0], q0[1], q0[2], q0[3]
    out_q[0, 0], out_q[0, 1], out_q[0, 2], out_q[0, 3] = qw, qx, qy, qz
    out_norm_err[0] = math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz) - 1.0
    for k in range(n - 1):
        x, y, z = _rotvec(t_ns, w, k, model, sign)
        ew, ex, ey, ez = _qexp(x, y, z)
        if frame == BODY:
            qw, qx, qy, qz = _qmul(qw, qx, qy, qz, ew, ex, ey, ez)
        else:
            qw, qx, qy, qz = _qmul(ew, ex, ey, ez, qw, qx, qy, qz)
        norm = math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
        out_norm_err[k + 1] = norm - 1.0
        if _renorm_due(k + 1, every):
            qw, qx, qy, qz = qw / norm, qx / norm, qy / norm, qz / norm
        out_q[k + 1, 0], out_q[k + 1, 1], out_q[k + 1, 2], out_q[k + 1, 3] = qw, qx, qy, qz


@_jit
def quat_ode(
    t_ns: IntArray, w: FloatArray, q0: FloatArray, model: int, frame: int, every: int, solver: int,
    out_q: FloatArray, out_norm_err: FloatArray,
) -> None:  # fmt: skip
    """Quaternion ODE stepped by classic RK4 or forward Euler (``solver``); arguments as :func:`quat_exp`."""
    n = t_ns.size
    qw, qx, qy, qz = q0[0], q0[1], q0[2], q0[3]
    out_q[0, 0], out_q[0, 1], out_q[0, 2], out_q[0, 3] = qw, qx, qy, qz
    out_norm_err[0] = math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz) - 1.0
    for k in range(n - 1):
        h = (t_ns[k + 1] - t_ns[k]) * 1e-9
        if solver == FORWARD:
            dw, dx, dy, dz = _qdot(qw, qx, qy, qz, w[k, 0], w[k, 1], w[k, 2], frame)
            qw, qx, qy, qz = qw + h * dw, qx + h * dx, qy + h * dy, qz + h * dz
        else:
            ax, ay, az, mx, my, mz, bx, by, bz = _rates3(t_ns, w, k, model)
            k1w, k1x, k1y, k1z = _qdot(qw, qx, qy, qz, ax, ay, az, frame)
            hh = 0.5 * h
            k2w, k2x, k2y, k2z = _qdot(qw + hh * k1w, qx + hh * k1x, qy + hh * k1y, qz + hh * k1z, mx, my, mz, frame)
            k3w, k3x, k3y, k3z = _qdot(qw + hh * k2w, qx + hh * k2x, qy + hh * k2y, qz + hh * k2z, mx, my, mz, frame)
            k4w, k4x, k4y, k4z = _qdot(qw + h * k3w, qx + h * k3x, qy + h * k3y, qz + h * k3z, bx, by, bz, frame)
            h6 = h / 6.0
            qw += h6 * (k1w + 2.0 * (k2w + k3w) + k4w)
            qx += h6 * (k1x + 2.0 * (k2x + k3x) + k4x)
            qy += h6 * (k1y + 2.0 * (k2y + k3y) + k4y)
            qz += h6 * (k1z + 2.0 * (k2z + k3z) + k4z)
        norm = math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
        out_norm_err[k + 1] = norm - 1.0
        if _renorm_due(k + 1, every):
            qw, qx, qy, qz = qw / norm, qx / norm, qy / norm, qz / norm
        out_q[k + 1, 0], out_q[k + 1, 1], out_q[k + 1, 2], out_q[k + 1, 3] = qw, qx, qy, qz


__all__ = [
    "BODY",
    "COS_PITCH_FLOOR",
    "CUBIC",
    "FORWARD",
    "LINEAR",
    "RK4",
    "WORLD",
    "ZOH",
    "quat_exp",
    "quat_ode",
]
