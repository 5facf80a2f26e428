"""ω kernels, one per ω model: each interval's rotation vector, or the rates at the RK4 stage times.

For a stream of rotation increments (``delta``, ``coning``) the samples are
the increments themselves and the kernels give each interval's rotation vector
from them, never through rates.

They depend on the samples alone. Each fills rows ``0 .. k1 − k0 − 1`` of its
output for the intervals ``[t_k, t_k+1]``, k in ``[k0, k1)``, subtracts the bias
as it reads ω, and checks on the way that the block's timestamps increase and
its rates are finite: it returns ``False`` when they do not (the caller then
names the sample). Inside the loop the check only accumulates, off the critical
path, the smallest step and a count of the samples with a rate that is not
finite (:func:`_nonfinite`).

The kernels that read only an interval's two samples (zoh, linear, delta, and
the zoh and linear RK4 rates: :data:`VIEWS`) take the block's views, made by
:func:`over_block`: ``t`` ``(n + 1,)`` the stamps t_k0 .. t_k1, ``w``
``(3(n + 1),)`` their samples as one run of numbers, ``n`` the intervals and
``out`` the output's rows as one run. The cubic's, rotation vectors and RK4
rates (:data:`NODES`), take their nodes' views, made by :func:`over_nodes`,
and coning's (:data:`PAIRS`) views from the sample before the block, made by
:func:`with_previous`; :data:`DRIVERS` names each kernel's. Their loops are
vectorised, but for the zoh RK4 rates' and the copy of the cubic rates'
interval ends, which LLVM judges not worth it (stores of samples, bound by
the stores).

Each call runs on one thread; a long run's segments call them on threads of
their own (:func:`imuprop.propagate.segments`). The cubic's kernel with
``prange`` over both cores of the machine it was measured on ran 1.9 times as
fast while the other core was idle and 20 times as slow while another process
held it, and took 1.8 s more CPU to compile; the threads of a run's segments
never wait for one another.

LLVM vectorises a numba loop only over flat arrays (constant strides: index
``3 * i + c``), with every index one it can see is never negative (numba wraps
negative indices, a branch at each load: an index ``k0 + i`` with ``k0`` an
argument is enough to stop it), no branch but a select, no sum of floats (held
to its order), few enough arrays and stores for its run-time overlap checks,
and few int64 → float64 conversions on AVX2, which has none packed (the
cubic's four a row, one per node, kept it scalar). Where the caller
makes the flat views they cost nothing to compile (a slice and reshape inside
a kernel cost the join 0.4 s of CPU), and a kernel read once as a writable and
once as a read-only array is compiled twice. So written, to the same bits:
zoh 3.0 → 2.15 ns a sample, linear 5.3 → 3.4, the cubic 24-26 → 10-12 (its
nodes' abscissae from float offsets, its first and last interval in calls of
their own, the node each interval starts at chosen by selects), for 0.06-0.1 s
more CPU on the default run's first compile; the RK4 rates' cubic 16.6 →
9.5-10.6, for 0.2 s more on its first.
"""

# ruff: noqa: PLR0917

from __future__ import annotations

import math
from typing import Any

import numpy as np

from imuprop.kernels.common import CUBIC_SPREAD, FloatArray, IntArray, inline, jit
from imuprop.model import frozen

_GAUSS = math.sqrt(3.0) / 6.0
_MAGNUS = math.sqrt(3.0) / 12.0


@inline
def _nonfinite(x: float, y: float, z: float) -> int:
    """1 where one of the three is not finite (x − x is NaN for ±inf and NaN), 0 otherwise.

    Counted, not summed as NaN: an integer sum does not hold the loop to its order, so it vectorises.
    """
    return int(((x - x) != 0.0) | ((y - y) != 0.0) | ((z - z) != 0.0))


@inline
def lagrange4(x0: float, x1: float, x2: float, x3: float, x: float) -> tuple[float, float, float, float]:
    """Lagrange weights at x of the cubic through the nodes x0..x3 (any spacing)."""
    d0, d1, d2, d3 = x - x0, x - x1, x - x2, x - x3
    l0 = d1 * d2 * d3 / ((x0 - x1) * (x0 - x2) * (x0 - x3))
    l1 = d0 * d2 * d3 / ((x1 - x0) * (x1 - x2) * (x1 - x3))
    l2 = d0 * d1 * d3 / ((x2 - x0) * (x2 - x1) * (x2 - x3))
    l3 = d0 * d1 * d2 / ((x3 - x0) * (x3 - x1) * (x3 - x2))
    return l0, l1, l2, l3


@inline
def _gauss_weights(x0: float, x1: float, x2: float, x3: float, h: float) -> tuple[float, ...]:
    """The Lagrange weights of nodes at x0..x3 at u1·h and u2·h, the Gauss points of an interval [0, h].

    Abscissae are ns relative to the interval's start, integer differences
    (exact as floats below 2⁵³ ns), so large epochs lose nothing; the weights
    do not depend on the unit. Both points share the weights' denominators,
    and those one division (as :func:`lagrange4`, with the reciprocals shared).
    """
    d01, d02, d03, d12, d13, d23 = x0 - x1, x0 - x2, x0 - x3, x1 - x2, x1 - x3, x2 - x3
    e0, e1, e2, e3 = d01 * d02 * d03, -(d01 * d12 * d13), d02 * d12 * d23, -(d03 * d13 * d23)
    e01, e23 = e0 * e1, e2 * e3
    inv = 1.0 / (e01 * e23)
    r0, r1, r2, r3 = e1 * e23 * inv, e0 * e23 * inv, e3 * e01 * inv, e2 * e01 * inv
    x, y = (0.5 - _GAUSS) * h, (0.5 + _GAUSS) * h
    p0, p1, p2, p3 = x - x0, x - x1, x - x2, x - x3
    q0, q1, q2, q3 = y - x0, y - x1, y - x2, y - x3
    p01, p23, q01, q23 = p0 * p1, p2 * p3, q0 * q1, q2 * q3
    return (
        p1 * p23 * r0, p0 * p23 * r1, p01 * p3 * r2, p01 * p2 * r3,
        q1 * q23 * r0, q0 * q23 * r1, q01 * q3 * r2, q01 * q2 * r3,
    )  # fmt: skip


@inline
def _even(d0: int, d1: int, d2: int) -> bool:
    """False where the four cubic nodes' steps d0, d1, d2 (ns) are more uneven than 1:CUBIC_SPREAD.

    A cubic through two close pairs either side of a gap takes its slopes from
    the close pairs and bulges across the gap by the noise those slopes carry;
    there the first-order hold is the honest assumption.
    """
    hi = d0 if d0 > d1 else d1
    lo = d0 if d0 < d1 else d1
    hi = hi if hi > d2 else d2
    lo = lo if lo < d2 else d2
    ok: bool = hi <= CUBIC_SPREAD * lo
    return ok


@inline
def _magnus(
    h: float, c: float, ax: float, ay: float, az: float, bx: float, by: float, bz: float
) -> tuple[float, float, float]:
    """½h(a + b) + c·(a × b): the two-point Magnus rotation vector with its commutator term."""
    return (
        0.5 * h * (ax + bx) + c * (ay * bz - az * by),
        0.5 * h * (ay + by) + c * (az * bx - ax * bz),
        0.5 * h * (az + bz) + c * (ax * by - ay * bx),
    )


@jit
def rotvec_zoh(t: IntArray, w: FloatArray, bias: FloatArray, sign: float, n: int, out: FloatArray) -> bool:
    """θ_k = h·(ω_k − b): the zero-order hold, over the block's views (the module says which); ``sign`` is unused."""
    b0, b1, b2 = bias[0], bias[1], bias[2]
    dt_min = np.int64(1)
    bad = 0
    for i in range(n):
        dt = t[i + 1] - t[i]
        dt_min = dt if dt < dt_min else dt_min
        bad += _nonfinite(w[3 * i + 3], w[3 * i + 4], w[3 * i + 5])
        h = dt * 1e-9
        out[3 * i] = h * (w[3 * i] - b0)
        out[3 * i + 1] = h * (w[3 * i + 1] - b1)
        out[3 * i + 2] = h * (w[3 * i + 2] - b2)
    return bool(dt_min > 0) and bad == 0


@jit
def rotvec_delta(t: IntArray, w: FloatArray, bias: FloatArray, sign: float, n: int, out: FloatArray) -> bool:
    """θ_k = Δθ_{k+1} − b·h: a stream of rotation increments, ``w`` holding Δθ (rad) over [t_k, t_k+1].

    Exact for a fixed axis; without the coning term the run is second order
    (``docs/kinematics.md``, "Rotation increments"). Over the block's views; ``sign`` is unused.
    """
    b0, b1, b2 = bias[0], bias[1], bias[2]
    dt_min = np.int64(1)
    bad = 0
    for i in range(n):
        dt = t[i + 1] - t[i]
        dt_min = dt if dt < dt_min else dt_min
        x, y, z = w[3 * i + 3], w[3 * i + 4], w[3 * i + 5]
        bad += _nonfinite(x, y, z)
        h = dt * 1e-9
        out[3 * i], out[3 * i + 1], out[3 * i + 2] = x - h * b0, y - h * b1, z - h * b2
    return bool(dt_min > 0) and bad == 0


@jit
def rotvec_coning(t: IntArray, w: FloatArray, bias: FloatArray, sign: float, coned: bool, n: int,
                  out: FloatArray) -> bool:  # fmt: skip
    """:func:`rotvec_delta` plus the two-sample coning correction ``sign``·c·(d_k × d_k+1).

    d are the bias-corrected increments, c = h₂² / (6 h₁ (h₁ + h₂)) with h₁, h₂
    the previous and this interval (1/12 on a regular clock): exact for a rate
    linear over the pair, so the run is third order; ``sign`` is −1 for
    world-frame increments. Over the views from the sample before the block's
    first interval (:func:`with_previous` makes them): ``t`` ``(n + 2,)`` and
    ``w`` ``(3(n + 2),)``. The stream's first interval has no previous increment
    and takes none (``coned`` False, its previous sample a stand-in).
    """
    b0, b1, b2 = bias[0], bias[1], bias[2]
    dt_min = np.int64(1)
    bad = 0
    for i in range(n):
        dt = t[i + 2] - t[i + 1]
        dt_min = dt if dt < dt_min else dt_min
        bad += _nonfinite(w[3 * i + 6], w[3 * i + 7], w[3 * i + 8])
        h2 = dt * 1e-9
        x, y, z = w[3 * i + 6] - h2 * b0, w[3 * i + 7] - h2 * b1, w[3 * i + 8] - h2 * b2
        h1 = (t[i + 1] - t[i]) * 1e-9
        c = sign * (h2 * h2 / (6.0 * h1 * (h1 + h2)))
        px, py, pz = w[3 * i + 3] - h1 * b0, w[3 * i + 4] - h1 * b1, w[3 * i + 5] - h1 * b2
        cx, cy, cz = x + c * (py * z - pz * y), y + c * (pz * x - px * z), z + c * (px * y - py * x)
        out[3 * i], out[3 * i + 1], out[3 * i + 2] = (cx if coned else x), (cy if coned else y), (cz if coned else z)
    return bool(dt_min > 0) and bad == 0


@jit
def rotvec_linear(t: IntArray, w: FloatArray, bias: FloatArray, sign: float, n: int, out: FloatArray) -> bool:
    """θ_k of ω linear between samples (Magnus, fourth order in h, with its commutator), over the block's views.

    ``sign`` is +1 for body rates (q ← q ⊗ exp θ) and −1 for world rates
    (q ← exp θ ⊗ q): the commutator term changes sign with the side.
    """
    b0, b1, b2 = bias[0], bias[1], bias[2]
    dt_min = np.int64(1)
    bad = 0
    for i in range(n):
        dt = t[i + 1] - t[i]
        dt_min = dt if dt < dt_min else dt_min
        bx, by, bz = w[3 * i + 3], w[3 * i + 4], w[3 * i + 5]
        bad += _nonfinite(bx, by, bz)
        h = dt * 1e-9
        ax, ay, az = w[3 * i] - b0, w[3 * i + 1] - b1, w[3 * i + 2] - b2
        bx, by, bz = bx - b0, by - b1, bz - b2
        out[3 * i], out[3 * i + 1], out[3 * i + 2] = _magnus(h, sign * h * h / 12.0, ax, ay, az, bx, by, bz)
    return bool(dt_min > 0) and bad == 0


@jit
def rotvec_cubic(
    t: IntArray, tf: FloatArray, w: FloatArray, bias: FloatArray, sign: float, o: int, cubic: bool, n: int,
    out: FloatArray,
) -> bool:  # fmt: skip
    """θ of n intervals from the cubic through four samples (Magnus at the Gauss points), linear where it is uneven.

    Both are the two-point Magnus formula: at the Gauss points with √3/12, or
    at the interval's ends with 1/12 (ω linear between samples). Over the
    nodes' views (:func:`over_nodes` makes them): interval i is [node i + o,
    node i + o + 1] of the samples i .. i + 3 of ``t`` (int64 ns), ``tf`` (the
    same as float offsets from ``t[o]``) and ``w`` (their samples, 3 numbers
    each, as one run); ``o`` is 1 inside the stream (nodes k − 1 .. k + 2), 0
    for its first interval and 2 for its last, chosen in the loop by selects.
    ``cubic`` False (fewer than four samples) takes the linear hold throughout.
    """
    b0, b1, b2 = bias[0], bias[1], bias[2]
    first, inner = o == 0, o == 1
    dt_min = np.int64(1)
    bad = 0
    for i in range(n):
        t0, t1, t2, t3 = t[i], t[i + 1], t[i + 2], t[i + 3]
        d0, d1, d2 = t1 - t0, t2 - t1, t3 - t2
        dt = d0 if first else (d1 if inner else d2)
        dt_min = dt if dt < dt_min else dt_min
        ok = cubic & _even(d0, d1, d2)
        f0, f1, f2, f3 = tf[i], tf[i + 1], tf[i + 2], tf[i + 3]
        fa = f0 if first else (f1 if inner else f2)
        hf = (f1 if first else (f2 if inner else f3)) - fa
        a0, a1, a2, a3, c0, c1, c2, c3 = _gauss_weights(f0 - fa, f1 - fa, f2 - fa, f3 - fa, hf)
        w0x, w0y, w0z = w[3 * i] - b0, w[3 * i + 1] - b1, w[3 * i + 2] - b2
        w1x, w1y, w1z = w[3 * i + 3] - b0, w[3 * i + 4] - b1, w[3 * i + 5] - b2
        w2x, w2y, w2z = w[3 * i + 6] - b0, w[3 * i + 7] - b1, w[3 * i + 8] - b2
        w3x, w3y, w3z = w[3 * i + 9] - b0, w[3 * i + 10] - b1, w[3 * i + 11] - b2
        lbx = w1x if first else (w2x if inner else w3x)  # the interval's end: its sample is checked
        lby = w1y if first else (w2y if inner else w3y)
        lbz = w1z if first else (w2z if inner else w3z)
        bad += _nonfinite(lbx, lby, lbz)
        ax = a0 * w0x + a1 * w1x + a2 * w2x + a3 * w3x if ok else (w0x if first else (w1x if inner else w2x))
        ay = a0 * w0y + a1 * w1y + a2 * w2y + a3 * w3y if ok else (w0y if first else (w1y if inner else w2y))
        az = a0 * w0z + a1 * w1z + a2 * w2z + a3 * w3z if ok else (w0z if first else (w1z if inner else w2z))
        bx = c0 * w0x + c1 * w1x + c2 * w2x + c3 * w3x if ok else lbx
        by = c0 * w0y + c1 * w1y + c2 * w2y + c3 * w3y if ok else lby
        bz = c0 * w0z + c1 * w1z + c2 * w2z + c3 * w3z if ok else lbz
        h = hf * 1e-9
        c = _MAGNUS if ok else 1.0 / 12.0
        out[3 * i], out[3 * i + 1], out[3 * i + 2] = _magnus(h, sign * c * h * h, ax, ay, az, bx, by, bz)
    return bool(dt_min > 0) and bad == 0


def over_block(kernel: Any, t_ns: IntArray, w: FloatArray, bias: FloatArray, sign: float, k0: int, k1: int,
               out: FloatArray) -> bool:  # fmt: skip
    """Intervals [k0, k1) of the stream by a kernel of :data:`VIEWS`, over the block's views, made here."""
    return bool(kernel(t_ns[k0 : k1 + 1], w[k0 : k1 + 1].reshape(-1), bias, sign, k1 - k0, out.reshape(-1)))


def over_nodes(kernel: Any, t_ns: IntArray, w: FloatArray, bias: FloatArray, sign: float, k0: int, k1: int,
               out: FloatArray) -> bool:  # fmt: skip
    """Intervals [k0, k1) of the stream by a kernel of :data:`NODES`, over its nodes' views; as the module's kernels.

    The nodes of interval k are k − 1 .. k + 2, but 0 .. 3 for the first and
    N − 4 .. N − 1 for the last (``o``), so a block is run in up to three calls.
    The float offsets are taken from the first interval's start, so that every
    abscissa is the integer difference converted, as :func:`_gauss_weights`
    has it, while a call's stamps span less than 2⁵³ ns (104 days); a piece of
    a block that spans more is called an interval at a time. The steps the
    kernel checks are the integers'. A stream of fewer than four samples is
    given four (the last repeated), which only the linear hold reads.
    """
    size, width = t_ns.size, out.shape[1]
    flat = out.reshape(-1)
    if size < 4:
        t4 = np.concatenate([t_ns, np.full(4 - size, t_ns[-1])])
        w4 = np.concatenate([w, np.zeros((4 - size, 3))]).reshape(-1)
        rows = range(k0, k1)
        return all(_nodes_call(kernel, t4, w4, bias, sign, k, False, 1, flat[width * (k - k0) :]) for k in rows)
    ok = True
    for a, b, o in ((k0, min(k1, 1), 0), (max(k0, 1), min(k1, size - 2), 1), (max(k0, size - 2), k1, 2)):
        if b <= a:
            continue
        if int(t_ns[b - o + 2]) - int(t_ns[a - o]) < _EXACT_SPAN_NS:
            ok &= _nodes_call(kernel, t_ns[a - o : b - o + 3], w[a - o : b - o + 3].reshape(-1), bias, sign, o, True,
                              b - a, flat[width * (a - k0) :])  # fmt: skip
        else:
            for k in range(a, b):
                ok &= _nodes_call(kernel, t_ns[k - o : k - o + 4], w[k - o : k - o + 4].reshape(-1), bias, sign, o,
                                  True, 1, flat[width * (k - k0) :])  # fmt: skip
    return ok


#: Stamps spanning less than this are exact as float offsets from any one of them.
_EXACT_SPAN_NS = 2**53


def _nodes_call(kernel: Any, t: IntArray, w: FloatArray, bias: FloatArray, sign: float, o: int, cubic: bool, n: int,
                out: FloatArray) -> bool:  # fmt: skip
    """``kernel`` over the views ``t`` and ``w``, with float offsets from the first interval's start."""
    tf = (t - t[o]).astype(np.float64)
    return bool(kernel(frozen(t), tf, frozen(w), bias, sign, o, cubic, n, out))


def with_previous(kernel: Any, t_ns: IntArray, w: FloatArray, bias: FloatArray, sign: float, k0: int, k1: int,
                  out: FloatArray) -> bool:  # fmt: skip
    """Intervals [k0, k1) of the stream by a kernel of :data:`PAIRS`, over views from the sample before; as the others.

    The stream's first interval has no sample before it: it is run alone, with
    its own first sample as the stand-in it does not read.
    """
    flat = out.reshape(-1)
    ok = True
    a = k0
    if k0 == 0:
        t3 = frozen(np.array([t_ns[0], t_ns[0], t_ns[1]]))
        w3 = frozen(np.concatenate([w[0], w[0], w[1]]))
        ok &= bool(kernel(t3, w3, bias, sign, False, 1, flat))
        a = 1
    if k1 > a:
        view = frozen(w[a - 1 : k1 + 1].reshape(-1))
        ok &= bool(kernel(frozen(t_ns[a - 1 : k1 + 1]), view, bias, sign, True, k1 - a, flat[3 * (a - k0) :]))
    return ok


@inline
def _store9(out: FloatArray, i: int, ax: float, ay: float, az: float, mx: float, my: float, mz: float,
                 bx: float, by: float, bz: float) -> None:  # fmt: skip
    out[9 * i], out[9 * i + 1], out[9 * i + 2] = ax, ay, az
    out[9 * i + 3], out[9 * i + 4], out[9 * i + 5] = mx, my, mz
    out[9 * i + 6], out[9 * i + 7], out[9 * i + 8] = bx, by, bz


@jit
def rates_zoh(t: IntArray, w: FloatArray, bias: FloatArray, sign: float, n: int, out: FloatArray) -> bool:
    """ω_k − b at the start, middle and end of interval k (all three the same), 9 numbers a row; over the views."""
    b0, b1, b2 = bias[0], bias[1], bias[2]
    dt_min = np.int64(1)
    bad = 0
    for i in range(n):
        dt = t[i + 1] - t[i]
        dt_min = dt if dt < dt_min else dt_min
        bad += _nonfinite(w[3 * i + 3], w[3 * i + 4], w[3 * i + 5])
        ax, ay, az = w[3 * i] - b0, w[3 * i + 1] - b1, w[3 * i + 2] - b2
        _store9(out, i, ax, ay, az, ax, ay, az, ax, ay, az)
    return bool(dt_min > 0) and bad == 0


@jit
def rates_linear(t: IntArray, w: FloatArray, bias: FloatArray, sign: float, n: int, out: FloatArray) -> bool:
    """ω − b at the start, middle and end of interval k, linear between samples; over the block's views."""
    b0, b1, b2 = bias[0], bias[1], bias[2]
    dt_min = np.int64(1)
    bad = 0
    for i in range(n):
        dt = t[i + 1] - t[i]
        dt_min = dt if dt < dt_min else dt_min
        bx, by, bz = w[3 * i + 3], w[3 * i + 4], w[3 * i + 5]
        bad += _nonfinite(bx, by, bz)
        ax, ay, az = w[3 * i] - b0, w[3 * i + 1] - b1, w[3 * i + 2] - b2
        bx, by, bz = bx - b0, by - b1, bz - b2
        _store9(out, i, ax, ay, az, 0.5 * (ax + bx), 0.5 * (ay + by), 0.5 * (az + bz), bx, by, bz)
    return bool(dt_min > 0) and bad == 0


@jit
def rates_cubic(
    t: IntArray, tf: FloatArray, w: FloatArray, bias: FloatArray, sign: float, o: int, cubic: bool, n: int,
    out: FloatArray,
) -> bool:  # fmt: skip
    """ω − b at the start, middle and end of n intervals; the middle from the cubic, linear where it is uneven.

    Over the nodes' views, as :func:`rotvec_cubic`; ``out`` is the rows, 9
    numbers each, as one run. The Euler-angle stepper is chaotic through
    gimbal lock, so its rates are kept to the last bit as they always were:
    the weights by :func:`lagrange4`, in seconds. The interval's ends are
    written in a loop of their own: nine stores in one loop are more than the
    vectoriser's run-time checks allow.
    """
    b0, b1, b2 = bias[0], bias[1], bias[2]
    first, inner = o == 0, o == 1
    dt_min = np.int64(1)
    bad = 0
    for i in range(n):
        # The reads are rotvec_cubic's: an inline helper shared by both cost the default's first compile 0.2 s.
        t0, t1, t2, t3 = t[i], t[i + 1], t[i + 2], t[i + 3]
        d0, d1, d2 = t1 - t0, t2 - t1, t3 - t2
        dt = d0 if first else (d1 if inner else d2)
        dt_min = dt if dt < dt_min else dt_min
        ok = cubic & _even(d0, d1, d2)
        f0, f1, f2, f3 = tf[i], tf[i + 1], tf[i + 2], tf[i + 3]
        fa = f0 if first else (f1 if inner else f2)
        h = ((f1 if first else (f2 if inner else f3)) - fa) * 1e-9
        l0, l1, l2, l3 = lagrange4((f0 - fa) * 1e-9, (f1 - fa) * 1e-9, (f2 - fa) * 1e-9, (f3 - fa) * 1e-9, 0.5 * h)
        w0x, w0y, w0z = w[3 * i] - b0, w[3 * i + 1] - b1, w[3 * i + 2] - b2
        w1x, w1y, w1z = w[3 * i + 3] - b0, w[3 * i + 4] - b1, w[3 * i + 5] - b2
        w2x, w2y, w2z = w[3 * i + 6] - b0, w[3 * i + 7] - b1, w[3 * i + 8] - b2
        w3x, w3y, w3z = w[3 * i + 9] - b0, w[3 * i + 10] - b1, w[3 * i + 11] - b2
        ax = w0x if first else (w1x if inner else w2x)
        ay = w0y if first else (w1y if inner else w2y)
        az = w0z if first else (w1z if inner else w2z)
        bx = w1x if first else (w2x if inner else w3x)
        by = w1y if first else (w2y if inner else w3y)
        bz = w1z if first else (w2z if inner else w3z)
        bad += _nonfinite(bx, by, bz)
        mx = l0 * w0x + l1 * w1x + l2 * w2x + l3 * w3x if ok else 0.5 * (ax + bx)
        my = l0 * w0y + l1 * w1y + l2 * w2y + l3 * w3y if ok else 0.5 * (ay + by)
        mz = l0 * w0z + l1 * w1z + l2 * w2z + l3 * w3z if ok else 0.5 * (az + bz)
        out[9 * i + 3], out[9 * i + 4], out[9 * i + 5] = mx, my, mz
    for i in range(n):
        j = 3 * i if first else (3 * i + 3 if inner else 3 * i + 6)
        out[9 * i], out[9 * i + 1], out[9 * i + 2] = w[j] - b0, w[j + 1] - b1, w[j + 2] - b2
        out[9 * i + 6], out[9 * i + 7], out[9 * i + 8] = w[j + 3] - b0, w[j + 4] - b1, w[j + 5] - b2
    return bool(dt_min > 0) and bad == 0


#: The kernels that take the block's views (the module says how).
VIEWS = frozenset({rotvec_zoh, rotvec_delta, rotvec_linear, rates_zoh, rates_linear})
#: The kernels that take their nodes' views (:func:`over_nodes`).
NODES = frozenset({rotvec_cubic, rates_cubic})
#: The kernels that take views from the sample before the block (:func:`with_previous`).
PAIRS = frozenset({rotvec_coning})
#: Each kernel's driver: what makes its views and calls it over a block of the stream.
DRIVERS: dict[Any, Any] = {
    **dict.fromkeys(VIEWS, over_block),
    **dict.fromkeys(NODES, over_nodes),
    **dict.fromkeys(PAIRS, with_previous),
}

__all__ = [
    "DRIVERS",
    "NODES",
    "PAIRS",
    "VIEWS",
    "lagrange4",
    "over_block",
    "over_nodes",
    "rates_cubic",
    "rates_linear",
    "rates_zoh",
    "rotvec_cubic",
    "rotvec_linear",
    "rotvec_zoh",
    "with_previous",
]
