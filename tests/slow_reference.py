"""A slow, plain-Python reference of every integrator: one sample at a time, libm's sin and cos, numpy for 3×3.

It steps the ODEs themselves (RK4 stages on the state, not the increments'
polynomials the kernels use), so it checks the kernels' algebra as well as their
arithmetic. It re-normalises after every step, as ``renormalize="every"``.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from imuprop import so3
from imuprop.model import GyroStream

FloatArray = NDArray[np.float64]
CUBIC_SPREAD = 4
GAUSS = math.sqrt(3.0) / 6.0


def random_stream(n: int, seed: int) -> GyroStream:
    """Rates wandering up to a few rad/s, steps of 3–7 ms and one 40 ms gap (the cubic's fallback there)."""
    rng = np.random.default_rng(seed)
    dt = rng.integers(3_000_000, 7_000_000, n - 1)
    dt[n // 3] = 40_000_000
    t_ns = 1_400_000_000_000_000_000 + np.concatenate([[0], np.cumsum(dt)]).astype(np.int64)
    omega = np.cumsum(rng.normal(0.0, 0.3, (n, 3)), axis=0) * 0.3 + rng.normal(0.0, 0.1, (n, 3))
    return GyroStream(t_ns, omega, "random.csv", "csv")


def _cubic(t_ns: list[int], w: FloatArray, k: int, u: float) -> FloatArray:
    """ω at t_k + u·h from the cubic through the four samples around interval k (shifted inwards at the ends)."""
    s = min(max(k - 1, 0), len(t_ns) - 4)
    xs = [(t_ns[s + i] - t_ns[k]) * 1e-9 for i in range(4)]
    x = u * (t_ns[k + 1] - t_ns[k]) * 1e-9
    out = np.zeros(3)
    for i in range(4):
        li = 1.0
        for j in range(4):
            if j != i:
                li *= (x - xs[j]) / (xs[i] - xs[j])
        out += li * w[s + i]
    return out


def _cubic_ok(t_ns: list[int], k: int) -> bool:
    if len(t_ns) < 4:
        return False
    s = min(max(k - 1, 0), len(t_ns) - 4)
    d = [t_ns[s + i + 1] - t_ns[s + i] for i in range(3)]
    return max(d) <= CUBIC_SPREAD * min(d)


def stage_rates(t_ns: list[int], w: FloatArray, k: int, omega: str) -> tuple[FloatArray, FloatArray, FloatArray]:
    """ω at the start, middle and end of interval k."""
    a = w[k]
    if omega == "zoh":
        return a, a, a
    b = w[k + 1]
    if omega == "linear" or not _cubic_ok(t_ns, k):
        return a, 0.5 * (a + b), b
    return a, _cubic(t_ns, w, k, 0.5), b


def rotation_vector(t_ns: list[int], w: FloatArray, k: int, omega: str, sign: float) -> FloatArray:
    """θ of interval k: the zero-order hold, or the two-point Magnus expansion with its commutator."""
    h = (t_ns[k + 1] - t_ns[k]) * 1e-9
    if omega == "zoh":
        zoh: FloatArray = h * w[k]
        return zoh
    if omega == "linear" or not _cubic_ok(t_ns, k):
        a, b, c = w[k], w[k + 1], h * h / 12.0
    else:
        a, b = _cubic(t_ns, w, k, 0.5 - GAUSS), _cubic(t_ns, w, k, 0.5 + GAUSS)
        c = math.sqrt(3.0) / 12.0 * h * h
    magnus: FloatArray = 0.5 * h * (a + b) + sign * c * np.cross(a, b)
    return magnus


def _qmul(a: FloatArray, b: FloatArray) -> FloatArray:
    return np.asarray(so3.quat_multiply(a, b), dtype=np.float64)


def _qexp(v: FloatArray) -> FloatArray:
    t = math.sqrt(float(v @ v))
    if t == 0.0:
        return np.array([1.0, 0.0, 0.0, 0.0])
    return np.concatenate([[math.cos(0.5 * t)], math.sin(0.5 * t) / t * v])


def _skew(v: FloatArray) -> FloatArray:
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def _polar(r: FloatArray) -> FloatArray:
    u, _, vt = np.linalg.svd(r)
    return np.asarray(u @ vt, dtype=np.float64)


def _rk4(f: object, y: FloatArray, h: float, rates: tuple[FloatArray, FloatArray, FloatArray]) -> FloatArray:
    a, m, b = rates
    step = f  # f(y, ω) → ẏ
    k1 = step(y, a)  # type: ignore[operator]
    k2 = step(y + 0.5 * h * k1, m)  # type: ignore[operator]
    k3 = step(y + 0.5 * h * k2, m)  # type: ignore[operator]
    k4 = step(y + h * k3, b)  # type: ignore[operator]
    out: FloatArray = y + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    return out


def _euler_rate(e: FloatArray, v: FloatArray, body: bool) -> FloatArray:
    a, b, g = e
    cb = math.cos(b)
    if abs(cb) < 1e-12:
        cb = math.copysign(1e-12, cb)
    sb = math.sin(b)
    x, y, z = v
    if body:
        so, co = math.sin(a), math.cos(a)
        u = so * y + co * z
        return np.array([x + sb / cb * u, co * y - so * z, u / cb])
    so, co = math.sin(g), math.cos(g)
    u = co * x + so * y
    return np.array([u / cb, -so * x + co * y, sb / cb * u + z])


def integrate(
    t_ns: NDArray[np.int64],
    omega_b: FloatArray,
    q0: FloatArray,
    *,
    method: str,
    solver: str,
    omega: str,
    frame: str = "body",
    bias: FloatArray | None = None,
) -> FloatArray:
    """``(N, 4)`` wxyz orientation of every sample, one step at a time."""
    t = [int(v) for v in t_ns]
    w = np.asarray(omega_b, dtype=np.float64) - (np.zeros(3) if bias is None else bias)
    body = frame == "body"
    sign = 1.0 if body else -1.0
    out = np.empty((len(t), 4))
    q = np.asarray(q0, dtype=np.float64) / np.linalg.norm(q0)
    r = so3.quat_to_matrix(q)
    e = so3.quat_to_euler_zyx(q)
    out[0] = q

    def qdot(y: FloatArray, v: FloatArray) -> FloatArray:
        p = np.concatenate([[0.0], 0.5 * v])
        return _qmul(y, p) if body else _qmul(p, y)

    def rdot(y: FloatArray, v: FloatArray) -> FloatArray:
        s = _skew(v)
        out_: FloatArray = y @ s if body else s @ y
        return out_

    def edot(y: FloatArray, v: FloatArray) -> FloatArray:
        return _euler_rate(y, v, body)

    for k in range(len(t) - 1):
        h = (t[k + 1] - t[k]) * 1e-9
        rates = stage_rates(t, w, k, omega)
        if method == "quat":
            if solver == "exp":
                d = _qexp(rotation_vector(t, w, k, omega, sign))
                q = _qmul(q, d) if body else _qmul(d, q)
            elif solver == "rk4":
                q = _rk4(qdot, q, h, rates)
            else:
                q = q + h * qdot(q, w[k])
            q = q / np.linalg.norm(q)
            out[k + 1] = q
        elif method == "matrix":
            if solver == "exp":
                d = so3.quat_to_matrix(_qexp(rotation_vector(t, w, k, omega, sign)))
                r = r @ d if body else d @ r
            elif solver == "rk4":
                r = _rk4(rdot, r, h, rates)
            else:
                r = r + h * rdot(r, w[k])
            out[k + 1] = so3.matrix_to_quat(r)
            r = _polar(r)
        else:
            e = _rk4(edot, e, h, rates) if solver == "rk4" else e + h * edot(e, w[k])
            out[k + 1] = so3.euler_zyx_to_quat(e)
    return out


__all__ = ["integrate", "rotation_vector", "stage_rates"]
