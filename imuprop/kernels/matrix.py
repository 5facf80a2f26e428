"""Rotation-matrix kernels: each interval's increment M_k per solver, and the running product R ← R·M_k.

Ṙ = R·S(ω_b) = S(ω_i)·R is linear in R, so every solver's step is a
multiplication by a matrix of ω alone: the Rodrigues exponential of θ_k;
forward Euler I + S(θ_k); RK4 its stage polynomial (:func:`rk4_increment`).
Only the product is sequential. The exponential's and forward Euler's
increments are made, and each state's outputs written, in the product's loop
(:func:`chain_rotvec`); RK4's, a step's costliest part, by a kernel of their
own (:func:`increments_rk4`, then :func:`chain`), so that a run of one segment
makes them for the next block on another core while the product runs.

A long forward Euler run splits (:func:`imuprop.propagate.segments`): a
later segment is run from the identity by the same steps, writing each
product R·M whole instead of its figures (:func:`chain_forward_raw`), and
:func:`join_raw` multiplies the state before the segment in and writes the
figures, once that state is known.

Every 3×3 matrix here is nine scalars, row by row (:data:`M9`): held in
registers, where a small array would make each step wait on its own stores,
and compiled as a few arithmetic expressions instead of loops over indices.
"""

# ruff: noqa: PLR0917

from __future__ import annotations

import math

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
    block_end,
    inline,
    jit,
    screen_margin,
)

#: A 3×3 matrix as nine numbers, row by row.
M9 = tuple[float, float, float, float, float, float, float, float, float]


@inline
def rodrigues(x: float, y: float, z: float) -> M9:
    """Exp(S(θ)) = I + A·S(θ) + B·(θθᵀ − ‖θ‖²·I), A = sin t / t, B = (1 − cos t)/t², t = ‖θ‖."""
    t2 = x * x + y * y + z * z
    if t2 < 0.25:
        # Polynomials in t², truncation error below 1e-20, in Estrin's order (see quat._qexp_series).
        t4 = t2 * t2
        t8 = t4 * t4
        a = ((1.0 - t2 * S3) + t4 * (S5 - t2 * S7)) + t8 * ((S9 - t2 * S11) + t4 * (S13 - t2 * S15))
        b = ((0.5 - t2 * C4) + t4 * (C6 - t2 * C8)) + t8 * ((C10 - t2 * C12) + t4 * (C14 - t2 * C16))
    else:
        t = math.sqrt(t2)
        a = math.sin(t) / t
        b = (1.0 - math.cos(t)) / t2
    bx, by = b * x, b * y
    return (
        1.0 + b * (x * x - t2), bx * y - a * z, bx * z + a * y,
        bx * y + a * z, 1.0 + b * (y * y - t2), by * z - a * x,
        bx * z - a * y, by * z + a * x, 1.0 + b * (z * z - t2),
    )  # fmt: skip


@inline
def forward_increment(x: float, y: float, z: float) -> M9:
    """Forward Euler, R + h·R·S(ω): I + S(θ) from the zero-order hold's θ = h·ω."""
    return 1.0, -z, y, z, 1.0, -x, -y, x, 1.0


@inline
def _outer(mr: float, ur: float, pr: float, br: float, qc: float, mc: float, wc: float, vc: float) -> float:
    """Entry (r, c) of m qᵀ + u mᵀ + p wᵀ − b vᵀ, from the r-th entries of m, u, p, b and the c-th of q, m, w, v."""
    return (mr * qc + ur * mc) + (pr * wc - br * vc)


@inline
def rk4_increment(h: float, rates: FloatArray, j: int, sg: float) -> M9:
    """The classic RK4 step of Ṙ = R·S(ω(t)) over one interval of h s as one matrix M (S(ω)·R: every product reversed).

    With A, M, B = S(a), S(m), S(b) the rates at the start, middle and end of
    the interval (numbers 9j .. 9j + 8 of ``rates``), the stages sum to
    M = I + h/6·[A + 4M + B + h(AM + M² + MB) + ½h²(AM² + M²B) + ¼h³·AM²B].
    Products of skew matrices have closed forms, S(x)S(y) = y xᵀ − (x·y) I, so
    AM² = (a×m) mᵀ − |m|² A, M²B = m (m×b)ᵀ − |m|² B and
    AM²B = (a×m)(m×b)ᵀ − |m|² (b aᵀ − (a·b) I); gathered, M = d·I + h/6·[S(s) + m qᵀ + u mᵀ + p wᵀ − b vᵀ]
    with s = a + 4m + b − ½h²|m|²(a + b), q = h(a + m) + ½h²(m×b), u = h·b + ½h²(a×m),
    p = a×m, w = ¼h³(m×b), v = ¼h³|m|² a and d = 1 − h/6·[h(a·m + |m|² + m·b) − ¼h³|m|²(a·b)].
    ``sg`` multiplies the rates: −1 gives the transpose of the world-rate increment (see :func:`chain_rotvec`).
    ``rates`` holds the stage rates ``(B, 9)`` as one run of 9B numbers.
    """
    k = 9 * j
    a0, a1, a2 = sg * rates[k], sg * rates[k + 1], sg * rates[k + 2]
    m0, m1, m2 = sg * rates[k + 3], sg * rates[k + 4], sg * rates[k + 5]
    b0, b1, b2 = sg * rates[k + 6], sg * rates[k + 7], sg * rates[k + 8]
    p0, p1, p2 = a1 * m2 - a2 * m1, a2 * m0 - a0 * m2, a0 * m1 - a1 * m0
    n0, n1, n2 = m1 * b2 - m2 * b1, m2 * b0 - m0 * b2, m0 * b1 - m1 * b0
    mm = m0 * m0 + m1 * m1 + m2 * m2
    h6, h2, h3 = h / 6.0, 0.5 * h * h, 0.25 * h * h * h
    d = 1.0 - h6 * (h * ((a0 * m0 + a1 * m1 + a2 * m2) + mm + (m0 * b0 + m1 * b1 + m2 * b2))
                    - h3 * mm * (a0 * b0 + a1 * b1 + a2 * b2))  # fmt: skip
    g = h2 * mm
    s0, s1, s2 = (
        a0 + 4.0 * m0 + b0 - g * (a0 + b0),
        a1 + 4.0 * m1 + b1 - g * (a1 + b1),
        a2 + 4.0 * m2 + b2 - g * (a2 + b2),
    )
    q0, q1, q2 = h * (a0 + m0) + h2 * n0, h * (a1 + m1) + h2 * n1, h * (a2 + m2) + h2 * n2
    u0, u1, u2 = h * b0 + h2 * p0, h * b1 + h2 * p1, h * b2 + h2 * p2
    w0, w1, w2 = h3 * n0, h3 * n1, h3 * n2
    v0, v1, v2 = h3 * mm * a0, h3 * mm * a1, h3 * mm * a2
    r00 = d + h6 * _outer(m0, u0, p0, b0, q0, m0, w0, v0)
    r01 = h6 * (_outer(m0, u0, p0, b0, q1, m1, w1, v1) - s2)
    r02 = h6 * (_outer(m0, u0, p0, b0, q2, m2, w2, v2) + s1)
    r10 = h6 * (_outer(m1, u1, p1, b1, q0, m0, w0, v0) + s2)
    r11 = d + h6 * _outer(m1, u1, p1, b1, q1, m1, w1, v1)
    r12 = h6 * (_outer(m1, u1, p1, b1, q2, m2, w2, v2) - s0)
    r20 = h6 * (_outer(m2, u2, p2, b2, q0, m0, w0, v0) - s1)
    r21 = h6 * (_outer(m2, u2, p2, b2, q1, m1, w1, v1) + s0)
    r22 = d + h6 * _outer(m2, u2, p2, b2, q2, m2, w2, v2)
    return r00, r01, r02, r10, r11, r12, r20, r21, r22


@inline
def mul(a: M9, b: M9) -> M9:
    """The product a·b."""
    a00, a01, a02, a10, a11, a12, a20, a21, a22 = a
    b00, b01, b02, b10, b11, b12, b20, b21, b22 = b
    return (
        a00 * b00 + a01 * b10 + a02 * b20, a00 * b01 + a01 * b11 + a02 * b21, a00 * b02 + a01 * b12 + a02 * b22,
        a10 * b00 + a11 * b10 + a12 * b20, a10 * b01 + a11 * b11 + a12 * b21, a10 * b02 + a11 * b12 + a12 * b22,
        a20 * b00 + a21 * b10 + a22 * b20, a20 * b01 + a21 * b11 + a22 * b21, a20 * b02 + a21 * b12 + a22 * b22,
    )  # fmt: skip


@inline
def _gram(r: M9) -> tuple[float, float, float, float, float, float, float]:
    """‖RᵀR − I‖_F, then RᵀR − I as its diagonal and its entries (0, 1), (0, 2), (1, 2)."""
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = r
    g00 = r00 * r00 + r10 * r10 + r20 * r20 - 1.0
    g11 = r01 * r01 + r11 * r11 + r21 * r21 - 1.0
    g22 = r02 * r02 + r12 * r12 + r22 * r22 - 1.0
    g01 = r00 * r01 + r10 * r11 + r20 * r21
    g02 = r00 * r02 + r10 * r12 + r20 * r22
    g12 = r01 * r02 + r11 * r12 + r21 * r22
    err = math.sqrt((g00 * g00 + g11 * g11 + g22 * g22) + 2.0 * (g01 * g01 + g02 * g02 + g12 * g12))
    return err, g00, g11, g22, g01, g02, g12


@inline
def det(r: M9) -> float:
    """The determinant."""
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = r
    d: float = r00 * (r11 * r22 - r12 * r21) - r01 * (r10 * r22 - r12 * r20) + r02 * (r10 * r21 - r11 * r20)
    return d


@inline
def matrix_to_quat(r: M9) -> tuple[float, float, float, float]:
    """Unit quaternion (w ≥ 0) of a (nearly) orthonormal R, Shepperd's branch choice."""
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = r
    tr = r00 + r11 + r22
    if tr >= r00 and tr >= r11 and tr >= r22:
        w, x, y, z = 1.0 + tr, r21 - r12, r02 - r20, r10 - r01
    elif r00 >= r11 and r00 >= r22:
        w, x, y, z = r21 - r12, 1.0 + r00 - r11 - r22, r01 + r10, r02 + r20
    elif r11 >= r22:
        w, x, y, z = r02 - r20, r01 + r10, 1.0 - r00 + r11 - r22, r12 + r21
    else:
        w, x, y, z = r10 - r01, r02 + r20, r12 + r21, 1.0 - r00 - r11 + r22
    f = 1.0 / math.sqrt(w * w + x * x + y * y + z * z)
    if w < 0.0:
        f = -f
    return w * f, x * f, y * f, z * f


@inline
def quat_to_matrix(w: float, x: float, y: float, z: float) -> M9:
    """R(q) of a unit wxyz quaternion."""
    return (
        1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y - w * z), 2.0 * (x * z + w * y),
        2.0 * (x * y + w * z), 1.0 - 2.0 * (x * x + z * z), 2.0 * (y * z - w * x),
        2.0 * (x * z - w * y), 2.0 * (y * z + w * x), 1.0 - 2.0 * (x * x + y * y),
    )  # fmt: skip


#: The identity, as nine numbers.
EYE: M9 = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)


@inline
def product(r: M9, f: M9, project: bool) -> tuple[M9, float, float, tuple[float, float, float, float], M9]:
    """R·F with its ‖(RF)ᵀ(RF) − I‖_F, det(RF) and :func:`matrix_to_quat`; with ``project``, R·F's polar factor.

    The polar factor is (RF)·((RF)ᵀ(RF))^(−½), by Newton–Schulz: P ← P·(3I − PᵀP)/2,
    six steps at most after the product itself, through the same multiply,
    until ‖PᵀP − I‖_F < 1e-15. Newton–Schulz converges quadratically when
    ‖PᵀP − I‖ < 1 (a step takes each eigenvalue e of PᵀP − I to −¾e² + ¼e³);
    a product further off (> 0.5) is first projected through its quaternion.
    A step from below 1e-8 leaves less than 1e-16 but for rounding, so its
    Gram matrix is not taken: a tenth of a forward Euler or RK4 step. Of 340
    runs compared with the loop that took it, one (2·10⁶ samples, RK4
    re-orthonormalised every 5th step) stopped a step sooner where rounding
    had put it at 1e-15, and moved by 1.4e-14 rad. The figures returned are
    of R·F, before any projection; last, R·F itself.
    """
    err0, det0, q0, p0 = 0.0, 0.0, (1.0, 0.0, 0.0, 0.0), EYE
    last = False
    for it in range(7):
        r = mul(r, f)
        if last:
            break
        err, g00, g11, g22, g01, g02, g12 = _gram(r)
        if it == 0:
            err0, det0, q0, p0 = err, det(r), matrix_to_quat(r), r
            if project and err > 0.5:
                r, f = quat_to_matrix(q0[0], q0[1], q0[2], q0[3]), EYE  # Newton–Schulz goes on from there
                continue
        if not project or err < 1e-15:
            break
        last = err < 1e-8
        f = (1.0 - 0.5 * g00, -0.5 * g01, -0.5 * g02, -0.5 * g01, 1.0 - 0.5 * g11, -0.5 * g12,
             -0.5 * g02, -0.5 * g12, 1.0 - 0.5 * g22)  # fmt: skip
    return r, err0, det0, q0, p0


@inline
def _count(every: int, left: int) -> tuple[int, bool]:
    """The countdown after a step, and whether the step re-orthonormalises (it reaches 0: then it starts again)."""
    left -= 1
    if left == 0:
        return every, True
    return left, False


@inline
def _advance_raw(
    r: M9, m: M9, every: int, left: int, k: int,
    out_q: FloatArray, out_orth: FloatArray, out_det: FloatArray, rest: FloatArray, j: int,
) -> tuple[M9, int]:  # fmt: skip
    """One step of a later segment's product, R·M written whole at row k for :func:`join_raw`; as :func:`_advance`.

    Entries 0–3 go to ``out_q`` row k, 4 and 5 to ``out_orth`` and ``out_det``, 6–8 to ``rest`` row j.
    Returns (the state, the countdown).
    """
    left, project = _count(every, left)
    r, _, _, _, p = product(r, m, project)
    out_q[k, 0], out_q[k, 1], out_q[k, 2], out_q[k, 3] = p[0], p[1], p[2], p[3]
    out_orth[k], out_det[k] = p[4], p[5]
    rest[j, 0], rest[j, 1], rest[j, 2] = p[6], p[7], p[8]
    return r, left


@inline
def _advance(
    r: M9, m: M9, sg: float, every: int, left: int, k: int,
    out_q: FloatArray, out_orth: FloatArray, out_det: FloatArray,
) -> tuple[M9, int, tuple[float, float, float, float]]:  # fmt: skip
    """One step of the running product R·M, its outputs written at row k (``sg`` −1: R is the transposed state).

    The outputs are of the state before re-orthonormalisation: ‖RᵀR − I‖_F and
    det R are the transpose's, its quaternion the conjugate. Returns (the state,
    the countdown, the quaternion written).
    """
    left, project = _count(every, left)
    r, err, d, q, _ = product(r, m, project)
    out_orth[k] = err
    out_det[k] = d - 1.0
    written = (q[0], sg * q[1], sg * q[2], sg * q[3])
    out_q[k, 0], out_q[k, 1], out_q[k, 2], out_q[k, 3] = written
    return r, left, written


@jit
def chain_rotvec(
    rotvec: FloatArray, n: int, exact: bool, frame: int, every: int, left: int, state: FloatArray, k0: int,
    out_q: FloatArray, out_orth: FloatArray, out_det: FloatArray, screen: float, top: FloatArray,
) -> int:  # fmt: skip
    """The running product over one block of rotation vectors: R ← R·M_j (body) or M_j·R (world).

    M_j is the Rodrigues exponential of θ_j when ``exact``, else forward Euler's I + S(θ_j).
    World rates are run as body rates on the transpose, Rᵀ ← Rᵀ·M_jᵀ, where
    M_jᵀ is the increment of −θ_j: one product in the loop instead of two.

    Args:
        rotvec: ``(B, 3)`` the block's rotation vectors θ_j (rad).
        n: intervals to apply.
        exact: the exponential (``exp``); else forward Euler.
        frame: BODY or WORLD.
        every: re-orthonormalise after every ``every``-th step; 0 never.
        left: steps until the next re-orthonormalisation.
        state: ``(9,)`` R before the block row by row (Rᵀ for world rates), replaced by the one after it.
        k0: the block's first interval, the output row of the state before it; rows k0 + 1 .. k0 + n are written.
        out_q: ``(N, 4)`` the unit quaternion of each state.
        out_orth: ``(N,)`` ‖RᵀR − I‖_F before re-orthonormalisation.
        out_det: ``(N,)`` det R − 1 before re-orthonormalisation.
        screen: the gimbal screen's threshold on |sin pitch| (:func:`~imuprop.kernels.common.screen_margin`).
        top: ``(1,)`` written with the block's largest :func:`~imuprop.kernels.common.screen_margin`.

    Returns:
        The countdown after the block.
    """
    sg = 1.0 if frame == BODY else -1.0
    r = (state[0], state[1], state[2], state[3], state[4], state[5], state[6], state[7], state[8])
    top_v = -1.0
    for j in range(n):
        x, y, z = sg * rotvec[j, 0], sg * rotvec[j, 1], sg * rotvec[j, 2]
        m = rodrigues(x, y, z) if exact else forward_increment(x, y, z)
        r, left, q = _advance(r, m, sg, every, left, k0 + j + 1, out_q, out_orth, out_det)
        v = screen_margin(q, screen)
        top_v = v if v > top_v else top_v
    state[0], state[1], state[2], state[3], state[4], state[5], state[6], state[7], state[8] = r
    top[0] = top_v
    return left


@jit
def increments_rk4(t_ns: IntArray, rates: FloatArray, n: int, k0: int, frame: int, work: FloatArray) -> None:
    """M_j of n RK4 steps (:func:`rk4_increment`) into ``work`` ``(9, B)``, one row per entry, row by row.

    ``rates`` holds the stage rates ``(B, 9)`` as one run of 9B numbers. The
    interval of row j is [t_{k0+j}, t_{k0+j+1}] of ``t_ns`` ``(N,)``. For world
    rates, the transpose of the increment (see :func:`chain_rotvec`).
    """
    sg = 1.0 if frame == BODY else -1.0
    for j in range(n):
        h = (t_ns[k0 + j + 1] - t_ns[k0 + j]) * 1e-9
        m = rk4_increment(h, rates, j, sg)
        work[0, j], work[1, j], work[2, j], work[3, j], work[4, j] = m[0], m[1], m[2], m[3], m[4]
        work[5, j], work[6, j], work[7, j], work[8, j] = m[5], m[6], m[7], m[8]


@jit
def chain(
    work: FloatArray, n: int, frame: int, every: int, left: int, state: FloatArray, k0: int,
    out_q: FloatArray, out_orth: FloatArray, out_det: FloatArray, screen: float, top: FloatArray,
) -> int:  # fmt: skip
    """The running product over one block of increments made apart, ``work`` ``(9, B)`` (:func:`increments_rk4`).

    The other arguments as :func:`chain_rotvec`'s. The increments come from a
    kernel of their own so that, on a run of one segment, they are made for the
    next block on another core while this loop runs (:mod:`imuprop.propagate`).
    """
    sg = 1.0 if frame == BODY else -1.0
    r = (state[0], state[1], state[2], state[3], state[4], state[5], state[6], state[7], state[8])
    top_v = -1.0
    for j in range(n):
        m = (work[0, j], work[1, j], work[2, j], work[3, j], work[4, j], work[5, j], work[6, j], work[7, j],
             work[8, j])  # fmt: skip
        r, left, q = _advance(r, m, sg, every, left, k0 + j + 1, out_q, out_orth, out_det)
        v = screen_margin(q, screen)
        top_v = v if v > top_v else top_v
    state[0], state[1], state[2], state[3], state[4], state[5], state[6], state[7], state[8] = r
    top[0] = top_v
    return left


@jit
def chain_forward_raw(
    rotvec: FloatArray, n: int, frame: int, every: int, left: int, state: FloatArray, k0: int,
    out_q: FloatArray, out_orth: FloatArray, out_det: FloatArray, rest: FloatArray,
) -> int:  # fmt: skip
    """Forward Euler's :func:`chain_rotvec` for a later segment: each R·M written whole (:func:`_advance_raw`).

    ``rest`` ``(n, 3)`` takes entries 6–8 of the block's products; the other arguments as :func:`chain_rotvec`'s.
    """
    sg = 1.0 if frame == BODY else -1.0
    r = (state[0], state[1], state[2], state[3], state[4], state[5], state[6], state[7], state[8])
    for j in range(n):
        m = forward_increment(sg * rotvec[j, 0], sg * rotvec[j, 1], sg * rotvec[j, 2])
        r, left = _advance_raw(r, m, every, left, k0 + j + 1, out_q, out_orth, out_det, rest, j)
    state[0], state[1], state[2], state[3], state[4], state[5], state[6], state[7], state[8] = r
    return left


@jit
def join_raw(
    left: FloatArray, sg: float, out_q: FloatArray, out_orth: FloatArray, out_det: FloatArray, rest: FloatArray,
    screen: float, tops: FloatArray, first: int, block: int,
) -> None:  # fmt: skip
    """Rows a later segment wrote whole (:func:`chain_forward_raw`) made the run's: R_s·P, and each one's figures.

    The product is associative, and Newton–Schulz's step (and the polar
    factor) commutes with an orthonormal R_s on the left, so a segment
    re-orthonormalised every step and run from the identity is R_s·P_k row
    by row, R_s the state before it. Each row's figures are then those of
    :func:`_advance`: its quaternion (conjugated for ``sg`` −1, the world
    rates' transposed state), ‖MᵀM − I‖_F and det M − 1.

    Args:
        left: ``(9,)`` R_s row by row, as the kernels hold the state.
        sg: 1.0 (body) or −1.0 (world).
        out_q: ``(n, 4)`` rows ``first`` .. ``first`` + n − 1 of the run: entries 0–3 of P, replaced by the quaternions.
        out_orth: ``(n,)`` entry 4 of P, replaced by ‖MᵀM − I‖_F.
        out_det: ``(n,)`` entry 5 of P, replaced by det M − 1.
        rest: ``(n, 3)`` entries 6–8 of P.
        screen: the gimbal screen's threshold on |sin pitch| (:func:`~imuprop.kernels.common.screen_margin`).
        tops: ``(M,)`` one per block of ``block`` intervals, as :func:`~imuprop.kernels.common.join` sets them.
        first: the run's row number of the first row.
        block: intervals per block.
    """
    s = (left[0], left[1], left[2], left[3], left[4], left[5], left[6], left[7], left[8])
    n = out_q.shape[0]
    i = 0
    while i < n:
        b, end = block_end(first, i, n, block)
        above = 0
        for k in range(i, end):
            p = (out_q[k, 0], out_q[k, 1], out_q[k, 2], out_q[k, 3], out_orth[k], out_det[k], rest[k, 0], rest[k, 1],
                 rest[k, 2])  # fmt: skip
            m = mul(s, p)
            q = matrix_to_quat(m)
            written = (q[0], sg * q[1], sg * q[2], sg * q[3])
            out_q[k, 0], out_q[k, 1], out_q[k, 2], out_q[k, 3] = written
            out_orth[k] = _gram(m)[0]
            out_det[k] = det(m) - 1.0
            above += screen_margin(written, screen) > 0.0
        if above > 0:
            tops[b] = 1.0
        i = end


__all__ = [
    "EYE",
    "M9",
    "chain",
    "chain_forward_raw",
    "chain_rotvec",
    "det",
    "forward_increment",
    "increments_rk4",
    "join_raw",
    "matrix_to_quat",
    "mul",
    "product",
    "quat_to_matrix",
    "rk4_increment",
    "rodrigues",
]
