"""Compiled sequential loops of the integrators (numba, ``cache=True``).

One kernel per method × solver family; the ω model and the frame of ω are
integer arguments. Kernels write into arrays the caller allocated, so memory is
the input and output arrays only. The update formulas are derived in
``docs/kinematics.md``.

The ``*_run`` kernels do in the same pass everything else the integration needs
per sample, so that no other pass over the arrays is made: they subtract the
bias as they read ω, check that timestamps increase and rates are finite
(returning the first sample that fails), and screen the state for the Euler
singularity, recording the runs of samples near it (:data:`SCREEN_OFF` turns
the screen off). They return ``(first_bad_sample or -1, number of runs)``.

Importing this module imports numba; :mod:`imuprop.integration` imports it only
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
RK4, FORWARD, EXP = 0, 1, 2

# Taylor coefficients: _Cn = 1/n! (cosine terms), _Sn = 1/n! (sine terms).
_C2, _C4, _C6, _C8 = 1.0 / 2, 1.0 / 24, 1.0 / 720, 1.0 / 40320
_C10, _C12, _C14, _C16 = 1.0 / 3628800, 1.0 / 479001600, 1.0 / 87178291200, 1.0 / 20922789888000
_S3, _S5, _S7, _S9 = 1.0 / 6, 1.0 / 120, 1.0 / 5040, 1.0 / 362880
_S11, _S13, _S15 = 1.0 / 39916800, 1.0 / 6227020800, 1.0 / 1307674368000
# 1/cos β in the Euler-rate matrices is evaluated with |cos β| at least this, so the run stays finite.
COS_PITCH_FLOOR = 1e-12
# The cubic ω model uses the first-order hold on intervals whose nodes are spaced more unevenly than this.
CUBIC_SPREAD = 4
# A gimbal screen threshold no state reaches: |sin pitch| ≤ 1 < SCREEN_OFF, and for Euler |cos pitch| ≥ 0.
SCREEN_OFF = 2.0
_GAUSS = math.sqrt(3.0) / 6.0
_MAGNUS = math.sqrt(3.0) / 12.0

_jit = numba.njit(cache=True, fastmath=False, nogil=True)
# Helpers are inlined at numba's IR level: left to LLVM they stay calls, which halves the loops' speed.
_inline = numba.njit(cache=True, fastmath=False, nogil=True, inline="always")


# --- ω between samples ------------------------------------------------------------


@_inline
def _lagrange4(x0: float, x1: float, x2: float, x3: float, x: float) -> tuple[float, float, float, float]:
    """Lagrange weights at x of the cubic through the nodes x0..x3 (any spacing)."""
    d0, d1, d2, d3 = x - x0, x - x1, x - x2, x - x3
    l0 = d1 * d2 * d3 / ((x0 - x1) * (x0 - x2) * (x0 - x3))
    l1 = d0 * d2 * d3 / ((x1 - x0) * (x1 - x2) * (x1 - x3))
    l2 = d0 * d1 * d3 / ((x2 - x0) * (x2 - x1) * (x2 - x3))
    l3 = d0 * d1 * d2 / ((x3 - x0) * (x3 - x1) * (x3 - x2))
    return l0, l1, l2, l3


@_inline
def _cubic_at(
    t_ns: IntArray, w: FloatArray, k: int, u1: float, u2: float, b0: float, b1: float, b2: float
) -> tuple[float, ...]:
    """ω − b at t_k + u1·h and t_k + u2·h from the cubic through samples k−1..k+2.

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
    c0, c1, c2, c3 = _lagrange4(x0, x1, x2, x3, u2 * h)
    w0x, w0y, w0z = w[s, 0] - b0, w[s, 1] - b1, w[s, 2] - b2
    w1x, w1y, w1z = w[s + 1, 0] - b0, w[s + 1, 1] - b1, w[s + 1, 2] - b2
    w2x, w2y, w2z = w[s + 2, 0] - b0, w[s + 2, 1] - b1, w[s + 2, 2] - b2
    w3x, w3y, w3z = w[s + 3, 0] - b0, w[s + 3, 1] - b1, w[s + 3, 2] - b2
    ax = a0 * w0x + a1 * w1x + a2 * w2x + a3 * w3x
    ay = a0 * w0y + a1 * w1y + a2 * w2y + a3 * w3y
    az = a0 * w0z + a1 * w1z + a2 * w2z + a3 * w3z
    bx = c0 * w0x + c1 * w1x + c2 * w2x + c3 * w3x
    by = c0 * w0y + c1 * w1y + c2 * w2y + c3 * w3y
    bz = c0 * w0z + c1 * w1z + c2 * w2z + c3 * w3z
    return ax, ay, az, bx, by, bz


@_inline
def _cubic_ok(t_ns: IntArray, k: int) -> bool:
    """False where the four cubic nodes of interval k are spaced more unevenly than 1:CUBIC_SPREAD.

    A cubic through two close pairs either side of a gap takes its slopes from
    the close pairs and bulges across the gap by the noise those slopes carry;
    there the first-order hold is the honest assumption.
    """
    n = t_ns.size
    if n < 4:
        return False
    s = min(max(k - 1, 0), n - 4)
    d0 = t_ns[s + 1] - t_ns[s]
    d1 = t_ns[s + 2] - t_ns[s + 1]
    d2 = t_ns[s + 3] - t_ns[s + 2]
    ok: bool = max(d0, d1, d2) <= CUBIC_SPREAD * min(d0, d1, d2)
    return ok


@_inline
def _rotvec(
    t_ns: IntArray, w: FloatArray, k: int, model: int, sign: float, b0: float, b1: float, b2: float
) -> tuple[float, float, float]:
    """Rotation vector θ of interval [t_k, t_k+1] for the ω model (Magnus, with its commutator), of ω − b.

    ``sign`` is +1 for body rates (q ← q ⊗ exp θ) and −1 for world rates
    (q ← exp θ ⊗ q): the commutator term changes sign with the side.
    """
    h = (t_ns[k + 1] - t_ns[k]) * 1e-9
    if model == ZOH:
        return h * (w[k, 0] - b0), h * (w[k, 1] - b1), h * (w[k, 2] - b2)
    if model == LINEAR or not _cubic_ok(t_ns, k):
        ax, ay, az = w[k, 0] - b0, w[k, 1] - b1, w[k, 2] - b2
        bx, by, bz = w[k + 1, 0] - b0, w[k + 1, 1] - b1, w[k + 1, 2] - b2
        c = sign * h * h / 12.0
        return (
            0.5 * h * (ax + bx) + c * (ay * bz - az * by),
            0.5 * h * (ay + by) + c * (az * bx - ax * bz),
            0.5 * h * (az + bz) + c * (ax * by - ay * bx),
        )
    ax, ay, az, bx, by, bz = _cubic_at(t_ns, w, k, 0.5 - _GAUSS, 0.5 + _GAUSS, b0, b1, b2)
    c = sign * _MAGNUS * h * h
    return (
        0.5 * h * (ax + bx) + c * (ay * bz - az * by),
        0.5 * h * (ay + by) + c * (az * bx - ax * bz),
        0.5 * h * (az + bz) + c * (ax * by - ay * bx),
    )


@_inline
def _rates3(t_ns: IntArray, w: FloatArray, k: int, model: int, b0: float, b1: float, b2: float) -> tuple[float, ...]:
    """ω − b at the start, middle and end of interval k (the RK4 stage times), 9 numbers."""
    ax, ay, az = w[k, 0] - b0, w[k, 1] - b1, w[k, 2] - b2
    if model == ZOH:
        return ax, ay, az, ax, ay, az, ax, ay, az
    bx, by, bz = w[k + 1, 0] - b0, w[k + 1, 1] - b1, w[k + 1, 2] - b2
    if model == LINEAR or not _cubic_ok(t_ns, k):
        return ax, ay, az, 0.5 * (ax + bx), 0.5 * (ay + by), 0.5 * (az + bz), bx, by, bz
    mx, my, mz, _, _, _ = _cubic_at(t_ns, w, k, 0.5, 0.5, b0, b1, b2)
    return ax, ay, az, mx, my, mz, bx, by, bz


# --- checks and the gimbal screen, done inside the loops ---------------------------

# The loops run in blocks of this many steps. Inside a block they only accumulate, off the state's
# critical path, the smallest time step and a sum that is NaN when a rate is not finite (x − x is NaN
# for ±inf and NaN); both are looked at at the block's end, and the block's output screened for
# gimbal lock, while in cache. The sum is written out in each loop: through a helper taking the index
# as an argument, numba indexes with negative-index wraparound, which costs a fifth of the quaternion
# loop's speed.
_BLOCK = 2048


@_inline
def _sample_ok(t_ns: IntArray, w: FloatArray, k: int) -> bool:
    """t_k > t_k−1 (k > 0) and ω_k finite."""
    ok: bool = _nonfinite(w, k) == 0.0
    if k > 0 and t_ns[k] <= t_ns[k - 1]:
        ok = False
    return ok


@_inline
def _nonfinite(w: FloatArray, k: int) -> float:
    """0 when the three rates of sample k are finite, NaN otherwise (x − x is NaN for ±inf and NaN)."""
    v: float = (w[k, 0] - w[k, 0]) + (w[k, 1] - w[k, 1]) + (w[k, 2] - w[k, 2])
    return v


@_inline
def _first_bad(t_ns: IntArray, w: FloatArray, k0: int, k1: int) -> int:
    """The first sample in [k0, k1) failing :func:`_sample_ok` (k0 when none does: the caller saw one)."""
    for k in range(k0, k1):
        if not _sample_ok(t_ns, w, k):
            return k
    return k0


@_inline
def _track(near: bool, k: int, in_run: bool, n_runs: int, runs: IntArray) -> tuple[bool, int]:
    """Record sample k's screen result into ``runs`` (first, last index per run); counts runs past capacity."""
    if near:
        if not in_run:
            if n_runs < runs.shape[0]:
                runs[n_runs, 0] = k
                runs[n_runs, 1] = k
            return True, n_runs + 1
        if n_runs <= runs.shape[0]:
            runs[n_runs - 1, 1] = k
        return True, n_runs
    return False, n_runs


@_inline
def _quat_near(qw: float, qx: float, qy: float, qz: float, screen: float) -> bool:
    """|sin pitch| = |2(wy − xz)|/‖q‖² > screen, without the division."""
    return abs(2.0 * (qw * qy - qx * qz)) > screen * (qw * qw + qx * qx + qy * qy + qz * qz)


@numba.njit(cache=True, fastmath=True, nogil=True)
def _any_near(q: FloatArray, k0: int, k1: int, screen: float) -> bool:
    """Whether any quaternion of samples [k0, k1) passes the screen: a vectorised first look.

    Fast-math is sound here: the rates of the block were checked finite before,
    and a state that overflowed has no pitch to flag either way; samples it
    passes are screened again exactly by :func:`_screen`.
    """
    top = -1.0
    for k in range(k0, k1):
        qw, qx, qy, qz = q[k, 0], q[k, 1], q[k, 2], q[k, 3]
        v = abs(2.0 * (qw * qy - qx * qz)) - screen * (qw * qw + qx * qx + qy * qy + qz * qz)
        top = v if v > top else top
    return top > 0.0


@_inline
def _screen(
    q: FloatArray, k0: int, k1: int, screen: float, in_run: bool, n_runs: int, runs: IntArray
) -> tuple[bool, int]:
    """Screen the quaternions of samples [k0, k1) for |sin pitch| > screen and record their runs."""
    if not _any_near(q, k0, k1, screen):
        return False, n_runs
    for k in range(k0, k1):
        near = _quat_near(q[k, 0], q[k, 1], q[k, 2], q[k, 3], screen)
        in_run, n_runs = _track(near, k, in_run, n_runs, runs)
    return in_run, n_runs


# --- quaternion -------------------------------------------------------------------


@_inline
def _qexp(x: float, y: float, z: float) -> tuple[float, float, float, float]:
    """(cos(t/2), sin(t/2)/t · θ), t = ‖θ‖.

    Below t = 0.5 rad (100 rad/s at 200 Hz) both factors are Horner polynomials
    in u = t²/4 whose truncation error is below 1e-19: no sqrt, sin or cos in
    the common case, which is what makes the loop fast.
    """
    t2 = x * x + y * y + z * z
    if t2 < 0.25:
        u = 0.25 * t2
        c = 1.0 - u * (_C2 - u * (_C4 - u * (_C6 - u * (_C8 - u * (_C10 - u * (_C12 - u * _C14))))))
        k = 0.5 * (1.0 - u * (_S3 - u * (_S5 - u * (_S7 - u * (_S9 - u * (_S11 - u * _S13))))))
        return c, k * x, k * y, k * z
    t = math.sqrt(t2)
    k = math.sin(0.5 * t) / t
    return math.cos(0.5 * t), k * x, k * y, k * z


@_inline
def _qmul(
    aw: float, ax: float, ay: float, az: float, bw: float, bx: float, by: float, bz: float
) -> tuple[float, float, float, float]:
    return (
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    )


@_inline
def _qdot(
    qw: float, qx: float, qy: float, qz: float, x: float, y: float, z: float, frame: int
) -> tuple[float, float, float, float]:
    """q̇ = ½ q ⊗ (0, ω_b) (body) or ½ (0, ω_i) ⊗ q (world)."""
    if frame == BODY:
        dw, dx, dy, dz = _qmul(qw, qx, qy, qz, 0.0, x, y, z)
    else:
        dw, dx, dy, dz = _qmul(0.0, x, y, z, qw, qx, qy, qz)
    return 0.5 * dw, 0.5 * dx, 0.5 * dy, 0.5 * dz


@_inline
def _inv_sqrt(n2: float) -> float:
    """1/√n2; near 1 by one Newton step, 1 − δ/2 with δ = n2 − 1 (error 3δ²/8 < 1e-16 for |δ| < 1e-8).

    The state's norm is on the loop's critical path: a multiply-add is much
    quicker than a square root and a division there.
    """
    d = n2 - 1.0
    if abs(d) < 1e-8:
        return 1.0 - 0.5 * d
    return 1.0 / math.sqrt(n2)


@_jit
def quat_exp_run(
    t_ns: IntArray, w: FloatArray, bias: FloatArray, q0: FloatArray, model: int, frame: int, every: int,
    screen: float, out_q: FloatArray, out_norm_err: FloatArray, out_runs: IntArray,
) -> tuple[int, int]:  # fmt: skip
    """Quaternion exponential integrator: q_{k+1} = q_k ⊗ exp(θ_k) (body) or exp(θ_k) ⊗ q_k (world).

    Args:
        t_ns: ``(N,)`` ns, checked to increase strictly.
        w: ``(N, 3)`` rad/s, checked to be finite.
        bias: ``(3,)`` rad/s subtracted from every rate as it is read.
        q0: ``(4,)`` initial wxyz.
        model: ZOH, LINEAR or CUBIC.
        frame: BODY or WORLD.
        every: re-normalise after every ``every``-th step; 0 never.
        screen: samples whose |sin pitch| exceeds this are recorded in ``out_runs``.
        out_q: ``(N, 4)`` written with the state.
        out_norm_err: ``(N,)`` written with ‖q‖ − 1 before re-normalisation.
        out_runs: ``(M, 2)`` first and last index of the first M runs of screened samples.

    Returns:
        (first sample failing the checks or −1, number of screened runs). The
        loop stops at the end of the block holding a failing sample; outputs
        from that block on are not meaningful.
    """
    n = t_ns.size
    if n == 0:
        return -1, 0
    if not _sample_ok(t_ns, w, 0):
        return 0, 0
    bias_x, bias_y, bias_z = bias[0], bias[1], bias[2]
    sign = 1.0 if frame == BODY else -1.0
    qw, qx, qy, qz = q0[0], q0[1], q0[2], q0[3]
    out_q[0, 0], out_q[0, 1], out_q[0, 2], out_q[0, 3] = qw, qx, qy, qz
    out_norm_err[0] = math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz) - 1.0
    in_run, n_runs = _screen(out_q, 0, 1, screen, False, 0, out_runs)
    left = every  # steps until the next re-normalisation (a countdown: no division in the loop)
    for k0 in range(0, n - 1, _BLOCK):
        k1 = min(k0 + _BLOCK, n - 1)
        dt_min = np.int64(1)
        nonfinite = 0.0
        for k in range(k0, k1):
            dt_min = min(dt_min, t_ns[k + 1] - t_ns[k])
            nonfinite += (w[k + 1, 0] - w[k + 1, 0]) + (w[k + 1, 1] - w[k + 1, 1]) + (w[k + 1, 2] - w[k + 1, 2])
            x, y, z = _rotvec(t_ns, w, k, model, sign, bias_x, bias_y, bias_z)
            ew, ex, ey, ez = _qexp(x, y, z)
            if frame == BODY:
                qw, qx, qy, qz = _qmul(qw, qx, qy, qz, ew, ex, ey, ez)
            else:
                qw, qx, qy, qz = _qmul(ew, ex, ey, ez, qw, qx, qy, qz)
            n2 = qw * qw + qx * qx + qy * qy + qz * qz
            out_norm_err[k + 1] = math.sqrt(n2) - 1.0
            left -= 1
            if left == 0:
                left = every
                f = _inv_sqrt(n2)
                qw, qx, qy, qz = qw * f, qx * f, qy * f, qz * f
            out_q[k + 1, 0], out_q[k + 1, 1], out_q[k + 1, 2], out_q[k + 1, 3] = qw, qx, qy, qz
        if dt_min <= 0 or nonfinite != 0.0:
            return _first_bad(t_ns, w, k0 + 1, k1 + 1), n_runs
        in_run, n_runs = _screen(out_q, k0 + 1, k1 + 1, screen, in_run, n_runs, out_runs)
    return -1, n_runs


@_jit
def quat_ode_run(
    t_ns: IntArray, w: FloatArray, bias: FloatArray, q0: FloatArray, model: int, frame: int, every: int,
    solver: int, screen: float, out_q: FloatArray, out_norm_err: FloatArray, out_runs: IntArray,
) -> tuple[int, int]:  # fmt: skip
    """Quaternion ODE stepped by classic RK4 or forward Euler (``solver``); the rest as :func:`quat_exp_run`."""
    n = t_ns.size
    if n == 0:
        return -1, 0
    if not _sample_ok(t_ns, w, 0):
        return 0, 0
    bias_x, bias_y, bias_z = bias[0], bias[1], bias[2]
    qw, qx, qy, qz = q0[0], q0[1], q0[2], q0[3]
    out_q[0, 0], out_q[0, 1], out_q[0, 2], out_q[0, 3] = qw, qx, qy, qz
    out_norm_err[0] = math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz) - 1.0
    in_run, n_runs = _screen(out_q, 0, 1, screen, False, 0, out_runs)
    left = every  # steps until the next re-normalisation (a countdown: no division in the loop)
    for k0 in range(0, n - 1, _BLOCK):
        k1 = min(k0 + _BLOCK, n - 1)
        dt_min = np.int64(1)
        nonfinite = 0.0
        for k in range(k0, k1):
            dt_min = min(dt_min, t_ns[k + 1] - t_ns[k])
            nonfinite += (w[k + 1, 0] - w[k + 1, 0]) + (w[k + 1, 1] - w[k + 1, 1]) + (w[k + 1, 2] - w[k + 1, 2])
            h = (t_ns[k + 1] - t_ns[k]) * 1e-9
            if solver == FORWARD:
                dw, dx, dy, dz = _qdot(qw, qx, qy, qz, w[k, 0] - bias_x, w[k, 1] - bias_y, w[k, 2] - bias_z, frame)
                qw, qx, qy, qz = qw + h * dw, qx + h * dx, qy + h * dy, qz + h * dz
            else:
                ax, ay, az, mx, my, mz, bx, by, bz = _rates3(t_ns, w, k, model, bias_x, bias_y, bias_z)
                k1w, k1x, k1y, k1z = _qdot(qw, qx, qy, qz, ax, ay, az, frame)
                hh = 0.5 * h
                k2w, k2x, k2y, k2z = _qdot(
                    qw + hh * k1w, qx + hh * k1x, qy + hh * k1y, qz + hh * k1z, mx, my, mz, frame
                )
                k3w, k3x, k3y, k3z = _qdot(
                    qw + hh * k2w, qx + hh * k2x, qy + hh * k2y, qz + hh * k2z, mx, my, mz, frame
                )
                k4w, k4x, k4y, k4z = _qdot(qw + h * k3w, qx + h * k3x, qy + h * k3y, qz + h * k3z, bx, by, bz, frame)
                h6 = h / 6.0
                qw += h6 * (k1w + 2.0 * (k2w + k3w) + k4w)
                qx += h6 * (k1x + 2.0 * (k2x + k3x) + k4x)
                qy += h6 * (k1y + 2.0 * (k2y + k3y) + k4y)
                qz += h6 * (k1z + 2.0 * (k2z + k3z) + k4z)
            n2 = qw * qw + qx * qx + qy * qy + qz * qz
            out_norm_err[k + 1] = math.sqrt(n2) - 1.0
            left -= 1
            if left == 0:
                left = every
                f = _inv_sqrt(n2)
                qw, qx, qy, qz = qw * f, qx * f, qy * f, qz * f
            out_q[k + 1, 0], out_q[k + 1, 1], out_q[k + 1, 2], out_q[k + 1, 3] = qw, qx, qy, qz
        if dt_min <= 0 or nonfinite != 0.0:
            return _first_bad(t_ns, w, k0 + 1, k1 + 1), n_runs
        in_run, n_runs = _screen(out_q, k0 + 1, k1 + 1, screen, in_run, n_runs, out_runs)
    return -1, n_runs


@_jit
def quat_exp(
    t_ns: IntArray, w: FloatArray, q0: FloatArray, model: int, frame: int, every: int,
    out_q: FloatArray, out_norm_err: FloatArray,
) -> None:  # fmt: skip
    """:func:`quat_exp_run` without bias and screen, on a stream already checked (outputs as there)."""
    no_runs = np.empty((0, 2), np.int64)
    quat_exp_run(t_ns, w, np.zeros(3), q0, model, frame, every, SCREEN_OFF, out_q, out_norm_err, no_runs)


# --- rotation matrix --------------------------------------------------------------


@_inline
def _rodrigues(x: float, y: float, z: float, out: FloatArray) -> None:
    """Exp(S(θ)) = I + A·S(θ) + B·(θθᵀ − ‖θ‖²·I), A = sin t / t, B = (1 − cos t)/t², into ``out`` (3, 3)."""
    t2 = x * x + y * y + z * z
    if t2 < 0.25:
        # Horner polynomials in t², truncation error below 1e-20 (see _qexp).
        a = 1.0 - t2 * (_S3 - t2 * (_S5 - t2 * (_S7 - t2 * (_S9 - t2 * (_S11 - t2 * (_S13 - t2 * _S15))))))
        b = 0.5 - t2 * (_C4 - t2 * (_C6 - t2 * (_C8 - t2 * (_C10 - t2 * (_C12 - t2 * (_C14 - t2 * _C16))))))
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


@_inline
def _matmul(a: FloatArray, b: FloatArray, out: FloatArray) -> None:
    for i in range(3):
        a0, a1, a2 = a[i, 0], a[i, 1], a[i, 2]
        for j in range(3):
            out[i, j] = a0 * b[0, j] + a1 * b[1, j] + a2 * b[2, j]


@_inline
def _axpy(r: FloatArray, h: float, d: FloatArray, out: FloatArray) -> None:
    """Out = r + h·d for (3, 3) arrays (out may be r)."""
    for i in range(3):
        for j in range(3):
            out[i, j] = r[i, j] + h * d[i, j]


@_inline
def _skew_rate(r: FloatArray, x: float, y: float, z: float, frame: int, out: FloatArray) -> None:
    """Ṙ = R·S(ω) (body) or S(ω)·R (world) into ``out``."""
    if frame == BODY:
        for i in range(3):
            r0, r1, r2 = r[i, 0], r[i, 1], r[i, 2]
            out[i, 0] = r1 * z - r2 * y
            out[i, 1] = r2 * x - r0 * z
            out[i, 2] = r0 * y - r1 * x
    else:
        for j in range(3):
            r0, r1, r2 = r[0, j], r[1, j], r[2, j]
            out[0, j] = y * r2 - z * r1
            out[1, j] = z * r0 - x * r2
            out[2, j] = x * r1 - y * r0


@_inline
def _orth_error(r: FloatArray) -> float:
    """‖RᵀR − I‖_F."""
    acc = 0.0
    for i in range(3):
        for j in range(3):
            g = r[0, i] * r[0, j] + r[1, i] * r[1, j] + r[2, i] * r[2, j]
            if i == j:
                g -= 1.0
            acc += g * g
    return math.sqrt(acc)


@_inline
def _det(r: FloatArray) -> float:
    d: float = (
        r[0, 0] * (r[1, 1] * r[2, 2] - r[1, 2] * r[2, 1])
        - r[0, 1] * (r[1, 0] * r[2, 2] - r[1, 2] * r[2, 0])
        + r[0, 2] * (r[1, 0] * r[2, 1] - r[1, 1] * r[2, 0])
    )
    return d


@_inline
def _matrix_to_quat(r: FloatArray) -> tuple[float, float, float, float]:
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


@_inline
def _quat_to_matrix(w: float, x: float, y: float, z: float, out: FloatArray) -> None:
    out[0, 0] = 1.0 - 2.0 * (y * y + z * z)
    out[0, 1] = 2.0 * (x * y - w * z)
    out[0, 2] = 2.0 * (x * z + w * y)
    out[1, 0] = 2.0 * (x * y + w * z)
    out[1, 1] = 1.0 - 2.0 * (x * x + z * z)
    out[1, 2] = 2.0 * (y * z - w * x)
    out[2, 0] = 2.0 * (x * z - w * y)
    out[2, 1] = 2.0 * (y * z + w * x)
    out[2, 2] = 1.0 - 2.0 * (x * x + y * y)


@_jit
def _orthonormalize(r: FloatArray, tmp: FloatArray, tmp2: FloatArray, err: float) -> None:
    """Replace R by its polar factor R·(RᵀR)^(−½) (Newton–Schulz: R ← ½·R·(3I − RᵀR)), in place.

    Newton–Schulz converges quadratically when ‖RᵀR − I‖ < 1; a state further
    off is first projected through its quaternion.
    """
    if err > 0.5:
        w, x, y, z = _matrix_to_quat(r)
        _quat_to_matrix(w, x, y, z, r)
        err = _orth_error(r)
    for _ in range(6):
        if err < 1e-15:
            return
        for i in range(3):
            for j in range(3):
                g = r[0, i] * r[0, j] + r[1, i] * r[1, j] + r[2, i] * r[2, j]
                tmp[i, j] = (1.5 if i == j else 0.0) - 0.5 * g
        _matmul(r, tmp, tmp2)
        r[:, :] = tmp2
        err = _orth_error(r)


@_inline
def _matrix_outputs(k: int, r: FloatArray, out_q: FloatArray, out_orth: FloatArray, out_det: FloatArray) -> float:
    err = _orth_error(r)
    out_orth[k] = err
    out_det[k] = _det(r) - 1.0
    out_q[k, 0], out_q[k, 1], out_q[k, 2], out_q[k, 3] = _matrix_to_quat(r)
    return err


@_jit
def matrix_integrate_run(  # noqa: PLR0912, PLR0915 (one loop body: see _BLOCK on helpers taking the index)
    t_ns: IntArray, w: FloatArray, bias: FloatArray, q0: FloatArray, model: int, frame: int, every: int,
    solver: int, screen: float, out_q: FloatArray, out_orth: FloatArray, out_det: FloatArray, out_runs: IntArray,
) -> tuple[int, int]:  # fmt: skip
    """Rotation-matrix integrator: Rodrigues exponential, RK4 or forward Euler on Ṙ = R·S(ω) / S(ω)·R.

    Args:
        t_ns: ``(N,)`` ns, checked to increase strictly.
        w: ``(N, 3)`` rad/s, checked to be finite.
        bias: ``(3,)`` rad/s subtracted from every rate as it is read.
        q0: ``(4,)`` initial wxyz, turned into R_0.
        model: ZOH, LINEAR or CUBIC.
        frame: BODY or WORLD.
        every: re-orthonormalise after every ``every``-th step; 0 never.
        solver: EXP, RK4 or FORWARD.
        screen: samples whose |sin pitch| exceeds this are recorded in ``out_runs``.
        out_q: ``(N, 4)`` the state as a unit quaternion.
        out_orth: ``(N,)`` ‖RᵀR − I‖_F before re-orthonormalisation.
        out_det: ``(N,)`` det R − 1 before re-orthonormalisation.
        out_runs: ``(M, 2)`` first and last index of the first M runs of screened samples.

    Returns:
        As :func:`quat_exp_run`.
    """
    n = t_ns.size
    if n == 0:
        return -1, 0
    if not _sample_ok(t_ns, w, 0):
        return 0, 0
    bias_x, bias_y, bias_z = bias[0], bias[1], bias[2]
    sign = 1.0 if frame == BODY else -1.0
    r = np.empty((3, 3))
    e = np.empty((3, 3))
    tmp = np.empty((3, 3))
    k1 = np.empty((3, 3))
    k2 = np.empty((3, 3))
    k3 = np.empty((3, 3))
    k4 = np.empty((3, 3))
    _quat_to_matrix(q0[0], q0[1], q0[2], q0[3], r)
    _matrix_outputs(0, r, out_q, out_orth, out_det)
    in_run, n_runs = _screen(out_q, 0, 1, screen, False, 0, out_runs)
    left = every
    for j0 in range(0, n - 1, _BLOCK):
        j1 = min(j0 + _BLOCK, n - 1)
        dt_min = np.int64(1)
        nonfinite = 0.0
        for k in range(j0, j1):
            dt_min = min(dt_min, t_ns[k + 1] - t_ns[k])
            nonfinite += (w[k + 1, 0] - w[k + 1, 0]) + (w[k + 1, 1] - w[k + 1, 1]) + (w[k + 1, 2] - w[k + 1, 2])
            h = (t_ns[k + 1] - t_ns[k]) * 1e-9
            if solver == EXP:
                x, y, z = _rotvec(t_ns, w, k, model, sign, bias_x, bias_y, bias_z)
                _rodrigues(x, y, z, e)
                if frame == BODY:
                    _matmul(r, e, tmp)
                else:
                    _matmul(e, r, tmp)
                r[:, :] = tmp
            elif solver == FORWARD:
                _skew_rate(r, w[k, 0] - bias_x, w[k, 1] - bias_y, w[k, 2] - bias_z, frame, k1)
                _axpy(r, h, k1, r)
            else:
                ax, ay, az, mx, my, mz, bx, by, bz = _rates3(t_ns, w, k, model, bias_x, bias_y, bias_z)
                _skew_rate(r, ax, ay, az, frame, k1)
                _axpy(r, 0.5 * h, k1, tmp)
                _skew_rate(tmp, mx, my, mz, frame, k2)
                _axpy(r, 0.5 * h, k2, tmp)
                _skew_rate(tmp, mx, my, mz, frame, k3)
                _axpy(r, h, k3, tmp)
                _skew_rate(tmp, bx, by, bz, frame, k4)
                h6 = h / 6.0
                for i in range(3):
                    for j in range(3):
                        r[i, j] += h6 * (k1[i, j] + 2.0 * (k2[i, j] + k3[i, j]) + k4[i, j])
            err = _matrix_outputs(k + 1, r, out_q, out_orth, out_det)
            left -= 1
            if left == 0:
                left = every
                _orthonormalize(r, tmp, e, err)
        if dt_min <= 0 or nonfinite != 0.0:
            return _first_bad(t_ns, w, j0 + 1, j1 + 1), n_runs
        in_run, n_runs = _screen(out_q, j0 + 1, j1 + 1, screen, in_run, n_runs, out_runs)
    return -1, n_runs


# --- Euler angles (ZYX) -------------------------------------------------------------


@_inline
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


@_inline
def _euler_rate(
    a: float, b: float, g: float, x: float, y: float, z: float, frame: int
) -> tuple[float, float, float, bool]:
    """(α̇, β̇, γ̇) = E_b(α, β)·ω_b or E_i(β, γ)·ω_i; the flag says |cos β| was floored."""
    o = a if frame == BODY else g
    return _euler_rate_sc(math.sin(o), math.cos(o), math.sin(b), math.cos(b), x, y, z, frame)


@_inline
def _sincos_step(s: float, c: float, angle: float, d: float) -> tuple[float, float]:
    """The sine and cosine of angle + d from s = sin(angle), c = cos(angle).

    By angle addition with Taylor polynomials of sin d and 1 − cos d when
    |d| < 0.125 rad (truncation below 1e-21, so the result is as good as libm's
    to a few ulp); the RK4 stages move the angles by a fraction of a step, so
    this replaces most sin/cos calls of the Euler-rate loop. Beyond, libm.
    """
    if abs(d) < 0.125:
        d2 = d * d
        sd = d * (1.0 - d2 * (_S3 - d2 * (_S5 - d2 * (_S7 - d2 * (_S9 - d2 * _S11)))))
        e = d2 * (_C2 - d2 * (_C4 - d2 * (_C6 - d2 * (_C8 - d2 * (_C10 - d2 * _C12)))))
        return s + (c * sd - s * e), c - (s * sd + c * e)
    x = angle + d
    return math.sin(x), math.cos(x)


@_inline
def _double_angle(s_half: float, c_half: float) -> tuple[float, float]:
    """(sin x, cos x) from sin(x/2), cos(x/2)."""
    return 2.0 * s_half * c_half, (c_half - s_half) * (c_half + s_half)


@_inline
def _euler_outputs(
    k: int, a: float, b: float, g: float, out_e: FloatArray, out_q: FloatArray
) -> tuple[float, float, float, float, float, float]:
    """Write the state and its quaternion at sample k; returns the half-angle sines and cosines."""
    out_e[k, 0], out_e[k, 1], out_e[k, 2] = a, b, g
    cr, sr = math.cos(0.5 * a), math.sin(0.5 * a)
    cp, sp = math.cos(0.5 * b), math.sin(0.5 * b)
    cy, sy = math.cos(0.5 * g), math.sin(0.5 * g)
    out_q[k, 0] = cy * cp * cr + sy * sp * sr
    out_q[k, 1] = cy * cp * sr - sy * sp * cr
    out_q[k, 2] = cy * sp * cr + sy * cp * sr
    out_q[k, 3] = sy * cp * cr - cy * sp * sr
    return sr, cr, sp, cp, sy, cy


@_jit
def euler_integrate_run(
    t_ns: IntArray, w: FloatArray, bias: FloatArray, e0: FloatArray, model: int, frame: int, solver: int,
    screen: float, out_e: FloatArray, out_q: FloatArray, out_floored: NDArray[np.uint8], out_runs: IntArray,
) -> tuple[int, int]:  # fmt: skip
    """ZYX Euler-rate ODE stepped by RK4 or forward Euler; it keeps going through gimbal lock.

    The sines and cosines a step needs come from the half angles the quaternion
    output computes anyway (stage 1) and from those by angle addition (RK4
    stages 2–4): six sin/cos calls a step instead of twenty-two.

    Args:
        t_ns: ``(N,)`` ns, checked to increase strictly.
        w: ``(N, 3)`` rad/s, checked to be finite.
        bias: ``(3,)`` rad/s subtracted from every rate as it is read.
        e0: ``(3,)`` initial (roll, pitch, yaw) rad.
        model: ZOH, LINEAR or CUBIC.
        frame: BODY (E_b) or WORLD (E_i).
        solver: RK4 or FORWARD.
        screen: samples whose |sin pitch| exceeds this are recorded in ``out_runs``.
        out_e: ``(N, 3)`` the unwrapped state.
        out_q: ``(N, 4)`` the state as a quaternion.
        out_floored: ``(N,)`` 1 where a stage of the step ending there hit |cos β| < COS_PITCH_FLOOR.
        out_runs: ``(M, 2)`` first and last index of the first M runs of screened samples.

    Returns:
        As :func:`quat_exp_run`.
    """
    n = t_ns.size
    if n == 0:
        return -1, 0
    if not _sample_ok(t_ns, w, 0):
        return 0, 0
    bias_x, bias_y, bias_z = bias[0], bias[1], bias[2]
    a, b, g = e0[0], e0[1], e0[2]
    sr, cr, sp, cp, sy, cy = _euler_outputs(0, a, b, g, out_e, out_q)
    out_floored[0] = 0
    in_run, n_runs = _screen(out_q, 0, 1, screen, False, 0, out_runs)
    for k0 in range(0, n - 1, _BLOCK):
        k1 = min(k0 + _BLOCK, n - 1)
        dt_min = np.int64(1)
        nonfinite = 0.0
        for k in range(k0, k1):
            dt_min = min(dt_min, t_ns[k + 1] - t_ns[k])
            nonfinite += (w[k + 1, 0] - w[k + 1, 0]) + (w[k + 1, 1] - w[k + 1, 1]) + (w[k + 1, 2] - w[k + 1, 2])
            h = (t_ns[k + 1] - t_ns[k]) * 1e-9
            sb, cb = _double_angle(sp, cp)
            # The other angle of the rate matrix: roll for body rates, yaw for world rates.
            if frame == BODY:
                o = a
                so, co = _double_angle(sr, cr)
            else:
                o = g
                so, co = _double_angle(sy, cy)
            if solver == FORWARD:
                da, db, dg, f1 = _euler_rate_sc(so, co, sb, cb, w[k, 0] - bias_x, w[k, 1] - bias_y, w[k, 2] - bias_z,
                                                frame)  # fmt: skip
                a, b, g = a + h * da, b + h * db, g + h * dg
                floored = f1
            else:
                ax, ay, az, mx, my, mz, bx, by, bz = _rates3(t_ns, w, k, model, bias_x, bias_y, bias_z)
                hh = 0.5 * h
                a1, b1, g1, f1 = _euler_rate_sc(so, co, sb, cb, ax, ay, az, frame)
                so2, co2 = _sincos_step(so, co, o, hh * (a1 if frame == BODY else g1))
                sb2, cb2 = _sincos_step(sb, cb, b, hh * b1)
                a2, b2, g2, f2 = _euler_rate_sc(so2, co2, sb2, cb2, mx, my, mz, frame)
                so3, co3 = _sincos_step(so, co, o, hh * (a2 if frame == BODY else g2))
                sb3, cb3 = _sincos_step(sb, cb, b, hh * b2)
                a3, b3, g3, f3 = _euler_rate_sc(so3, co3, sb3, cb3, mx, my, mz, frame)
                so4, co4 = _sincos_step(so, co, o, h * (a3 if frame == BODY else g3))
                sb4, cb4 = _sincos_step(sb, cb, b, h * b3)
                a4, b4, g4, f4 = _euler_rate_sc(so4, co4, sb4, cb4, bx, by, bz, frame)
                h6 = h / 6.0
                a += h6 * (a1 + 2.0 * (a2 + a3) + a4)
                b += h6 * (b1 + 2.0 * (b2 + b3) + b4)
                g += h6 * (g1 + 2.0 * (g2 + g3) + g4)
                floored = f1 or f2 or f3 or f4
            out_floored[k + 1] = 1 if floored else 0
            sr, cr, sp, cp, sy, cy = _euler_outputs(k + 1, a, b, g, out_e, out_q)
        if dt_min <= 0 or nonfinite != 0.0:
            return _first_bad(t_ns, w, k0 + 1, k1 + 1), n_runs
        in_run, n_runs = _screen(out_q, k0 + 1, k1 + 1, screen, in_run, n_runs, out_runs)
    return -1, n_runs


@_jit
def sin_pitch(quat_wxyz: FloatArray, out: FloatArray) -> None:
    """ZYX sin(pitch) = 2(wy − xz)/‖q‖² of ``(N, 4)`` quaternions into ``(N,)``, in one pass."""
    for k in range(quat_wxyz.shape[0]):
        w, x, y, z = quat_wxyz[k, 0], quat_wxyz[k, 1], quat_wxyz[k, 2], quat_wxyz[k, 3]
        out[k] = 2.0 * (w * y - x * z) / (w * w + x * x + y * y + z * z)


__all__ = [
    "BODY",
    "COS_PITCH_FLOOR",
    "CUBIC",
    "CUBIC_SPREAD",
    "EXP",
    "FORWARD",
    "LINEAR",
    "RK4",
    "SCREEN_OFF",
    "WORLD",
    "ZOH",
    "euler_integrate_run",
    "matrix_integrate_run",
    "quat_exp",
    "quat_exp_run",
    "quat_ode_run",
    "sin_pitch",
]
