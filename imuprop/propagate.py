"""One run's kernels, block by block: the ω kernel, the running product (or Euler stepper), the gimbal screen.

A run compiles only the kernels its method, solver and ω model use
(:func:`plan`), each small, so a first run compiles in seconds; it says so on a
terminal before compiling, and draws a progress bar when it lasts. The blocks
are sized so that their intermediate arrays stay in cache; memory is the
outputs plus those few blocks. A long run of a product is cut in segments on
threads, joined after; a run in one piece makes each block's ω kernel and
increments on a second thread while it steps the block before.
"""

from __future__ import annotations

import math
import os
import sys
import time
from dataclasses import dataclass
from functools import cached_property, partial
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from imuprop import so3
from imuprop.options import Method, OmegaModel, Solver
from imuprop.ordered import threads
from imuprop.progress import Progress, notice

if TYPE_CHECKING:
    from concurrent.futures import Executor

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

#: Intervals per block.
BLOCK = 16384
#: Blocks per segment at least: a shorter stream is one segment.
SEGMENT_BLOCKS = 8
#: Segments at most.
MAX_SEGMENTS = 2
#: Whether the first plan has numba skip its probes of SciPy's BLAS and of cffi
#: (:func:`imuprop.kernels.skip_probes`), keep the signatures it types for scalars
#: (:func:`imuprop.kernels.remember_scalar_typing`) and load cached kernels without its
#: registries (:func:`imuprop.kernels.load_cached_alone`): set by :func:`own_process`.
OWN_PROCESS = False


def own_process() -> None:
    """Say that this process is imuprop's own: the command line, a worker of its cluster, its compiling process.

    From the first plan on (:data:`OWN_PROCESS`) numba then skips its probes,
    keeps the signatures it types for scalars and loads cached kernels without
    loading its registries; and, when it is not imported
    yet, it leaves uncoloured the messages of the typing errors it raises and
    catches while compiling: it colours each with colorama (about 25 µs; 4114
    of them, 0.1 s, for the default run's kernels) unless
    ``NUMBA_DISABLE_ERROR_MESSAGE_HIGHLIGHTING`` is set when it is imported.
    The processes this one starts inherit that setting. The library leaves all
    four alone: they are the caller's process's.
    """
    global OWN_PROCESS  # noqa: PLW0603  (a process-wide switch, set once)
    OWN_PROCESS = True
    if "numba" not in sys.modules:
        os.environ.setdefault("NUMBA_DISABLE_ERROR_MESSAGE_HIGHLIGHTING", "1")


@dataclass(frozen=True)
class Plan:
    """The kernels of one (method, solver, ω model): what is compiled for it, and nothing else."""

    method: Method
    solver: Solver
    omega_kernel: Any  # ω model → rotation vectors (exp, forward) or stage rates (rk4)
    step: Any  # the running product (over the increments, or making them: matrix exp, forward), or the Euler stepper
    start: Any  # writes row 0 of the Euler outputs; None otherwise
    width: int  # numbers in one row of the ω kernel's block
    join: Any = None  # joins a segment run from the identity to the state before it; None for Euler
    increments: Any = None  # makes a block's increments for the product; None where the step makes them
    raw_step: Any = None  # matrix forward Euler's step for a later segment, writing each product whole
    raw_join: Any = None  # joins what raw_step wrote (kernels.matrix.join_raw); None where join joins

    @property
    def work_rows(self) -> int:
        """Rows of the increments' work array ``(rows, B)``: E and ½‖E‖² (quat), M row by row (matrix); 0 without."""
        if self.increments is None:
            return 0
        return 5 if self.method is Method.QUAT else 9

    @cached_property
    def omega_driver(self) -> Any:
        """What makes the ω kernel's views and calls it over a block (:data:`imuprop.kernels.omega.DRIVERS`)."""
        from imuprop.kernels.omega import DRIVERS

        return DRIVERS[self.omega_kernel]

    @property
    def kernels(self) -> tuple[Any, ...]:
        """Every compiled function a run of one segment calls (a longer one: :meth:`used`)."""
        return tuple(k for k in (self.omega_kernel, self.increments, self.step, self.start) if k is not None)

    @property
    def joins_raw(self) -> bool:
        """Whether a later segment writes its products whole for :attr:`raw_join` (matrix forward Euler)."""
        return self.raw_join is not None

    def joins(self, n_intervals: int, every: int) -> tuple[Any, ...]:
        """What a run of ``n_intervals`` adds to :attr:`kernels` when it splits: its join (or two); none otherwise."""
        if len(segments(self, n_intervals, every)) < 2:
            return ()
        return (self.raw_step, self.raw_join) if self.joins_raw else (self.join,)

    def used(self, n_intervals: int, every: int) -> tuple[Any, ...]:
        """Every compiled function a run of ``n_intervals`` calls: :attr:`kernels`, and the joins if it splits."""
        return self.kernels + self.joins(n_intervals, every)


def plan(method: Method, solver: Solver, omega: OmegaModel) -> Plan:
    """The kernels of a valid combination (:func:`imuprop.options.combination_error` says which are)."""
    from imuprop.kernels import euler, load_cached_alone, matrix, quat, remember_scalar_typing, skip_probes
    from imuprop.kernels import omega as om
    from imuprop.kernels.common import join

    if OWN_PROCESS:
        skip_probes()
        remember_scalar_typing()
        load_cached_alone()
    rotvec = {
        OmegaModel.ZOH: om.rotvec_zoh,
        OmegaModel.LINEAR: om.rotvec_linear,
        OmegaModel.CUBIC: om.rotvec_cubic,
        OmegaModel.DELTA: om.rotvec_delta,
        OmegaModel.CONING: om.rotvec_coning,
    }
    rates = {OmegaModel.ZOH: om.rates_zoh, OmegaModel.LINEAR: om.rates_linear, OmegaModel.CUBIC: om.rates_cubic}
    if method is Method.EULER:
        step = euler.rk4 if solver is Solver.RK4 else euler.forward
        return Plan(method, solver, rates[omega], step, euler.start, 9)
    if method is Method.QUAT:
        if solver is Solver.RK4:
            return Plan(method, solver, rates[omega], quat.product, None, 9, join, quat.increments_rk4)
        inc = quat.increments_exp if solver is Solver.EXP else quat.increments_forward
        return Plan(method, solver, rotvec[omega], quat.product, None, 3, join, inc)
    if solver is Solver.RK4:
        return Plan(method, solver, rates[omega], matrix.chain, None, 9, join, matrix.increments_rk4)
    if solver is Solver.EXP:
        return Plan(method, solver, rotvec[omega], matrix.chain_rotvec, None, 3, join)
    raw = (None, matrix.chain_forward_raw, matrix.join_raw)
    return Plan(method, solver, rotvec[omega], matrix.chain_rotvec, None, 3, join, *raw)


@dataclass
class Output:
    """What one run wrote: the per-sample arrays, the screened runs, the loop's rate, the first bad sample."""

    quat: FloatArray
    runs: IntArray
    rate: float = float("nan")
    bad: int = -1
    n_runs: int = 0
    norm_error: FloatArray | None = None
    orth_error: FloatArray | None = None
    det_error: FloatArray | None = None
    euler: FloatArray | None = None
    floored: NDArray[np.uint8] | None = None


def allocate(p: Plan, n: int, max_runs: int) -> Output:
    """The output arrays of ``n`` samples for the plan's method."""
    out = Output(np.empty((n, 4)), np.empty((max_runs, 2), dtype=np.int64))
    if p.method is Method.QUAT:
        out.norm_error = np.empty(n)
    elif p.method is Method.MATRIX:
        out.orth_error, out.det_error = np.empty(n), np.empty(n)
    else:
        out.euler, out.floored = np.empty((n, 3)), np.empty(n, dtype=np.uint8)
    return out


def _state(p: Plan, q0: FloatArray, e0: FloatArray, frame: int, out: Output) -> FloatArray:
    """The state before the first step, with row 0 of the outputs written."""
    if p.method is Method.QUAT:
        out.quat[0] = q0
        assert out.norm_error is not None
        out.norm_error[0] = float(np.sqrt(q0 @ q0)) - 1.0
        return q0.copy()
    if p.method is Method.MATRIX:
        assert out.orth_error is not None
        assert out.det_error is not None
        r = so3.quat_to_matrix(q0)
        out.quat[0] = so3.matrix_to_quat(r)
        out.orth_error[0] = float(np.linalg.norm(r.T @ r - np.eye(3)))
        out.det_error[0] = float(np.linalg.det(r)) - 1.0
        # The kernels hold world-rate states transposed (imuprop.kernels.matrix.chain_rotvec).
        return np.ascontiguousarray(r if frame == 0 else r.T).reshape(9)
    state = np.empty(9)
    p.start(e0, state, out.euler, out.quat)
    assert out.floored is not None
    out.floored[0] = 0
    return state


@dataclass(frozen=True)
class Inputs:
    """The checked-as-it-goes input of one run, in the kernels' dtypes."""

    t_ns: IntArray
    w: FloatArray
    bias: FloatArray
    q0: FloatArray
    e0: FloatArray
    frame: int
    every: int
    screen: float


def _produce(p: Plan, x: Inputs, k0: int, k1: int, bufs: tuple[FloatArray, FloatArray]) -> bool:
    """Intervals [k0, k1): the ω kernel into ``bufs[0]``, then the increments into ``bufs[1]`` where made apart.

    Returns whether the block's input is finite.
    """
    buf, work = bufs
    n = k1 - k0
    sign = 1.0 if x.frame == 0 else -1.0
    if not p.omega_driver(p.omega_kernel, x.t_ns, x.w, x.bias, sign, k0, k1, buf):
        return False
    if p.increments is None:
        return True
    if p.solver is Solver.RK4:  # they read the ω kernel's (B, 9) rows as one run of numbers
        p.increments(x.t_ns, buf.reshape(-1), n, k0, x.frame, work)
    elif p.increments(buf.reshape(-1), n, x.frame, work):  # the exponential's rows past its series
        from imuprop.kernels.quat import exp_large

        exp_large(buf[:n], x.frame, work)
    return True


def _consume(
    p: Plan,
    x: Inputs,
    k0: int,
    k1: int,
    *,
    buf: FloatArray,
    work: FloatArray,
    state: Any,
    left: int,
    out: Output,
    top: FloatArray,
    rest: FloatArray | None = None,
) -> int:
    """Intervals [k0, k1) of what :func:`_produce` made: the product or the stepper. Returns the countdown.

    With ``rest`` (the block's rows of it), a later segment's :attr:`Plan.raw_step`.
    """
    n = k1 - k0
    if rest is not None:
        return int(p.raw_step(buf, n, x.frame, x.every, left, state, k0, out.quat, out.orth_error, out.det_error, rest))
    if p.method is Method.EULER:
        p.step(x.t_ns, k0, buf, n, x.frame, state, out.euler, out.quat, out.floored, x.screen, top)
        return left
    outs = (out.quat, out.norm_error) if p.method is Method.QUAT else (out.quat, out.orth_error, out.det_error)
    if p.increments is not None:
        return int(p.step(work, n, x.frame, x.every, left, state, k0, *outs, x.screen, top))
    exact = p.solver is Solver.EXP
    return int(p.step(buf, n, exact, x.frame, x.every, left, state, k0, *outs, x.screen, top))


def screen_rows(
    quat: FloatArray, first: int, screen: float, *, in_run: bool, n_runs: int, runs: IntArray
) -> tuple[bool, int]:
    """Screen states ``(B, 4)``, samples first .. first + B − 1, for |sin pitch| > screen; record their runs.

    The arithmetic is :func:`imuprop.kernels.common.screen_margin`'s, so a
    block whose margin was positive has a sample that passes here. ``runs``
    ``(M, 2)`` holds the first and last sample of the first M runs; ``n_runs``
    counts every run, past M too. Returns (whether the last state passed, runs so far).
    """
    w, x, y, z = quat[:, 0], quat[:, 1], quat[:, 2], quat[:, 3]
    with np.errstate(over="ignore", invalid="ignore"):  # a diverging run's states: not near, and said elsewhere
        near = np.abs(2.0 * (w * y - x * z)) > screen * (w * w + x * x + y * y + z * z)
    idx = np.flatnonzero(near)
    if idx.size == 0:
        return False, n_runs
    breaks = np.flatnonzero(np.diff(idx) != 1)
    starts = first + idx[np.concatenate([[0], breaks + 1])]
    ends = first + idx[np.concatenate([breaks, [idx.size - 1]])]
    if in_run and idx[0] == 0:  # the run of the sample before goes on
        if n_runs <= runs.shape[0]:
            runs[n_runs - 1, 1] = ends[0]
        starts, ends = starts[1:], ends[1:]
    room = max(0, min(runs.shape[0] - n_runs, starts.size))
    runs[n_runs : n_runs + room, 0] = starts[:room]
    runs[n_runs : n_runs + room, 1] = ends[:room]
    return bool(near[-1]), n_runs + int(starts.size)


def segments(p: Plan, n_intervals: int, every: int) -> list[tuple[int, int]]:
    """The stream's segments: intervals [a, b), whole blocks, one per thread's share of the work.

    Only a running product splits (the Euler-angle ODE is not linear in its
    state). A matrix product splits when it is re-orthonormalised every step,
    with the exponential or forward Euler: Newton–Schulz's step commutes with
    an orthonormal matrix on the left. The exponential's states are then
    rotations to 1e-15, a segment's ‖RᵀR − I‖ and det R − 1 from the identity
    are the whole product's within that, and the quaternion of a product is
    the product of the quaternions (:attr:`Plan.join`). Forward Euler's steps
    are off SO(3) by their truncation error, and the quaternion of R_s·P is
    then not q_s ⊗ q(P) by as much: a later segment writes each P whole and
    the join makes R_s·P's figures (:attr:`Plan.raw_join`). Re-orthonormalised
    every few steps, R_s itself is off SO(3) by a few steps' error; never, the
    product is cheap beside its ω kernel, made on a second thread (as are RK4's
    increments, a step's costliest part), and a second segment and its join
    measured no faster. Those runs do not split. The segments depend on the
    stream alone, not on the machine: a run's rounding is the same everywhere.
    """
    count = min(MAX_SEGMENTS, n_intervals // (SEGMENT_BLOCKS * BLOCK))
    product = p.method is Method.QUAT or (p.method is Method.MATRIX and p.solver is not Solver.RK4 and every == 1)
    if count < 2 or not product:
        return [(0, n_intervals)]
    size = -(-n_intervals // (count * BLOCK)) * BLOCK
    return [(a, min(a + size, n_intervals)) for a in range(0, n_intervals, size)]


def _countdown(every: int, steps: int) -> int:
    """The re-normalisation countdown after ``steps`` steps from its start at ``every``."""
    return -steps if every == 0 else every - steps % every


def _segment(p: Plan, x: Inputs, seg: tuple[int, int], state: FloatArray, *, out: Output, tops: FloatArray,
             progress: Progress | None, index: int = 0, halt: list[int] | None = None,
             ahead: Executor | None = None, rest: FloatArray | None = None) -> int:  # fmt: skip
    """Blocks [a, b) of one segment from ``state``; ``tops`` gets each block's screen margin.

    With ``rest`` ``(b − a, 3)``, a later segment of a run that writes its
    products whole (:attr:`Plan.joins_raw`): ``tops`` is left to the join.

    Segment ``index`` stops before its next block once ``halt[0]`` is below
    it: an earlier segment met a bad sample (which is then the first), or the
    run was interrupted (−1). With ``ahead`` (one thread), each block's ω
    kernel and increments are made there while the block before is stepped,
    into the other of two buffers: the same kernels on the same numbers, a
    core's work moved off the sequential loop. Returns the first bad sample, or −1.
    """
    a, b = seg
    rows = min(BLOCK, b - a)
    pairs = [(np.empty((rows, p.width)), np.empty((p.work_rows, rows))) for _ in range(1 if ahead is None else 2)]
    starts = range(a, b, BLOCK)

    def make(i: int) -> bool:
        return _produce(p, x, starts[i], min(starts[i] + BLOCK, b), pairs[i % len(pairs)])

    pending = ahead.submit(make, 0) if ahead is not None else None
    left = _countdown(x.every, a)
    for i, k0 in enumerate(starts):
        if halt is not None and halt[0] < index:
            return -1
        k1 = min(k0 + BLOCK, b)
        ok = make(i) if pending is None else pending.result()
        if not ok:
            if halt is not None:
                halt[0] = min(halt[0], index)
            return _first_bad(x.t_ns, x.w, k0 + 1, k1 + 1)
        if ahead is not None and i + 1 < len(starts):
            pending = ahead.submit(make, i + 1)
        buf, work = pairs[i % len(pairs)]
        top = tops[k0 // BLOCK : k0 // BLOCK + 1]
        mine = None if rest is None else rest[k0 - a : k1 - a]
        left = _consume(p, x, k0, k1, buf=buf, work=work, state=state, left=left, out=out, top=top, rest=mine)
        if progress is not None:
            progress.advance(k1 - k0)
    return -1


def _join_args(p: Plan, x: Inputs, a: int, out: Output) -> tuple[bool, int, FloatArray]:
    """:class:`Joint`'s canonical flag, re-normalised row and norm errors for the segment starting at row a."""
    if p.method is Method.QUAT:
        assert out.norm_error is not None
        first = a + _countdown(x.every, a) if x.every > 0 else out.quat.shape[0]
        return False, first, out.norm_error
    return True, -1, np.empty(0)


@dataclass(frozen=True)
class Joint:
    """The state q_s a segment run from the identity is joined to, as :func:`imuprop.kernels.common.join` takes it.

    The segment's products were re-normalised from row ``renorm_row`` on, so from
    there q_s is taken at unit norm, and before there (and at it, whose norm
    is taken before re-normalisation) each ‖P_k‖ − 1 becomes ‖q_s‖·‖P_k‖ − 1,
    summed as e + d + e·d with d = ‖q_s‖ − 1 to keep its digits. ``canonical``
    turns each result to w ≥ 0 (a rotation matrix's quaternion).
    """

    kernel: Any  # imuprop.kernels.common.join
    sg: float  # 1.0 body, −1.0 world
    flip: float  # 2.0 canonical, 0.0 not
    d: float
    left: tuple[FloatArray, FloatArray]  # q_s as it is, and at unit norm: each as the kernel takes it
    renorm_row: int  # below 0: every row at unit norm, no norm error to adjust

    @classmethod
    def of(cls, kernel: Any, qs: FloatArray, *, frame: int, canonical: bool, renorm_row: int) -> Joint:
        """The joint of ``qs`` ``(4,)`` wxyz for products on the side of ``frame`` (BODY or WORLD)."""
        from imuprop.kernels.common import BODY

        sw, sx, sy, sz = (float(v) for v in qs)
        norm = math.sqrt((sw * sw + sx * sx) + (sy * sy + sz * sz))  # the kernels' norm2, in its order
        sg = 1.0 if frame == BODY else -1.0
        left = tuple(np.array([g * sw, sg * (g * sx), sg * (g * sy), sg * (g * sz)]) for g in (1.0, 1.0 / norm))
        return cls(kernel, sg, 2.0 if canonical else 0.0, norm - 1.0, (left[0], left[1]), renorm_row)

    def rows(self, first: int, q: FloatArray, norm_err: FloatArray, *, screen: float, tops: FloatArray) -> None:
        """Rows ``q`` ``(n, 4)`` of the run, from row ``first`` on, made q_s ⊗ P_k (body) or P_k ⊗ q_s (world).

        In place. ``norm_err`` ``(n,)`` (‖q‖ − 1 before re-normalisation) is
        adjusted up to ``renorm_row``; ``tops`` gets 1.0 for each block of
        :data:`BLOCK` intervals with a row past the gimbal screen's margin
        (:func:`imuprop.kernels.common.join`), and is left as it was for the others.
        """
        n = q.shape[0]
        split = min(max(self.renorm_row - first, 0), n)
        for a, b, left in ((0, split, self.left[0]), (split, n, self.left[1])):
            if b > a:
                self.kernel(left, self.sg, self.flip, q[a:b].reshape(-1), screen, tops, first + a, BLOCK)
        adjusted = min(n, self.renorm_row + 1 - first)
        if adjusted > 0:
            e = norm_err[:adjusted]
            e[...] = e + self.d + e * self.d


def _join(p: Plan, x: Inputs, segs: list[tuple[int, int]], *, out: Output, tops: FloatArray, pool: Any) -> None:
    """Join every segment after the first to the state before it (:class:`Joint`), a share of it per thread."""
    from imuprop.kernels.common import SCREEN_OFF

    starts = [np.ascontiguousarray(out.quat[segs[0][1]])]
    for a, b in segs[1:-1]:  # each segment's last state joined: the next one's start
        canonical, first, norm = _join_args(p, x, a, out)
        last = out.quat[b : b + 1].copy()
        joint = Joint.of(p.join, starts[-1], frame=x.frame, canonical=canonical, renorm_row=first)
        joint.rows(b, last, norm[b : b + 1].copy(), screen=SCREEN_OFF, tops=np.full(tops.size, -1.0))
        starts.append(last[0])
    jobs = []
    for (a, b), qs in zip(segs[1:], starts, strict=True):
        canonical, first, norm = _join_args(p, x, a, out)
        joint = Joint.of(p.join, qs, frame=x.frame, canonical=canonical, renorm_row=first)
        for r0, r1 in _shares(a, b, tops):
            jobs.append(pool.submit(joint.rows, r0, out.quat[r0:r1], norm[r0:r1], screen=x.screen, tops=tops))
    for job in jobs:
        job.result()


def _shares(a: int, b: int, tops: FloatArray) -> list[tuple[int, int]]:
    """The rows of segment [a, b) in a share per thread, whole blocks each (no two threads share a block's top).

    The segment's own screen margins (of its states from the identity) are
    dropped: its blocks' ``tops`` are those of the joined states.
    """
    tops[a // BLOCK : -(-b // BLOCK)] = -1.0
    size = -(-(b - a) // (threads() * BLOCK)) * BLOCK
    return [(k0 + 1, min(k0 + size, b) + 1) for k0 in range(a, b, size)]  # intervals [k0, k0 + size) end at these rows


def _join_raw(
    p: Plan, x: Inputs, segs: list[tuple[int, int]], states: list[FloatArray], rests: list[FloatArray | None], *,
    out: Output, tops: FloatArray, pool: Any,
) -> None:  # fmt: skip
    """Join every later segment of a matrix run that wrote its products whole (:attr:`Plan.raw_join`).

    Segment i starts from R_s, the state before it: segment 0's last state,
    and for each later one the last before it times that segment's own (from
    the identity), each ``(9,)`` row by row.
    """
    from imuprop.kernels.common import BODY

    starts = [states[0]]
    for y in states[1:-1]:
        starts.append((starts[-1].reshape(3, 3) @ y.reshape(3, 3)).reshape(9))
    sg = 1.0 if x.frame == BODY else -1.0
    orth, det = out.orth_error, out.det_error
    assert orth is not None
    assert det is not None
    jobs = []
    for (a, b), rs, rest in zip(segs[1:], starts, rests[1:], strict=True):
        assert rest is not None
        for r0, r1 in _shares(a, b, tops):
            rows = (out.quat[r0:r1], orth[r0:r1], det[r0:r1], rest[r0 - a - 1 : r1 - a - 1])
            jobs.append(pool.submit(p.raw_join, rs, sg, *rows, x.screen, tops, r0, BLOCK))
    for job in jobs:
        job.result()


def _loop(p: Plan, x: Inputs, out: Output, progress: Progress | None) -> None:
    """Every segment on a thread of its own, joined; then the blocks that came near the screen, sample by sample.

    Stops at the first bad sample.
    """
    n = x.t_ns.size
    segs = segments(p, n - 1, x.every)
    tops = np.full(-(-(n - 1) // BLOCK) + 1, -1.0)
    states = [_state(p, x.q0, x.e0, x.frame, out)] + [_identity(p) for _ in segs[1:]]
    raw = len(segs) > 1 and p.joins_raw
    rests = [None] + [np.empty((b - a, 3)) if raw else None for a, b in segs[1:]]
    from concurrent.futures import ThreadPoolExecutor

    if len(segs) == 1 and (n - 1 <= BLOCK or threads() < 2):
        out.bad = _segment(p, x, segs[0], states[0], out=out, tops=tops, progress=progress)
    elif len(segs) == 1:
        with ThreadPoolExecutor(1, thread_name_prefix="imuprop-ahead") as ahead:
            out.bad = _segment(p, x, segs[0], states[0], out=out, tops=tops, progress=progress, ahead=ahead)
    else:
        halt = [len(segs)]
        with ThreadPoolExecutor(min(len(segs), threads())) as pool:
            try:
                run = partial(_segment, p, x, out=out, tops=tops, progress=progress, halt=halt)
                jobs = [
                    pool.submit(run, seg, st, index=i, rest=rest)
                    for i, (seg, st, rest) in enumerate(zip(segs, states, rests, strict=True))
                ]
                out.bad = next((k for k in (job.result() for job in jobs) if k >= 0), -1)
            except BaseException:  # Ctrl-C: the threads stop at their next block
                halt[0] = -1
                raise
            if out.bad < 0 and raw:
                _join_raw(p, x, segs, states, rests, out=out, tops=tops, pool=pool)
            elif out.bad < 0:
                _join(p, x, segs, out=out, tops=tops, pool=pool)
    if out.bad >= 0:
        return
    in_run, n_runs = screen_rows(out.quat[:1], 0, x.screen, in_run=False, n_runs=0, runs=out.runs)
    for block, k0 in enumerate(range(0, n - 1, BLOCK)):
        if tops[block] > 0.0:
            rows = out.quat[k0 + 1 : min(k0 + BLOCK, n - 1) + 1]
            in_run, n_runs = screen_rows(rows, k0 + 1, x.screen, in_run=in_run, n_runs=n_runs, runs=out.runs)
        else:
            in_run = False
    out.n_runs = n_runs


def _identity(p: Plan) -> FloatArray:
    """The identity state of a segment after the first: a quaternion, or a matrix row by row."""
    return np.array([1.0, 0.0, 0.0, 0.0]) if p.method is Method.QUAT else np.eye(3).reshape(9)


def _first_bad(t_ns: IntArray, w: FloatArray, k0: int, k1: int) -> int:
    """The first sample in [k0, k1) whose stamp does not increase or whose rates are not finite."""
    bad = (t_ns[k0:k1] <= t_ns[k0 - 1 : k1 - 1]) | ~np.isfinite(w[k0:k1]).all(axis=1)
    return k0 + int(np.argmax(bad))


def load_joins(p: Plan, *, frame: int, every: int, screen: float) -> None:
    """Compile or load what a split run of ``p`` adds to :attr:`Plan.kernels`, by calling it on no rows.

    Its join, or a matrix forward run's later-segment product and join, with
    the argument types of a run's (one signature each).
    """
    if p.joins_raw:
        rows, q, z, eye = np.empty((0, 3)), np.empty((0, 4)), np.empty(0), np.eye(3).reshape(9)
        p.raw_step(rows, 0, frame, every, 1, eye.copy(), 0, q, z, z, rows)
        p.raw_join(eye, 1.0, q, z, z, rows, screen, np.empty(1), 1, BLOCK)
    elif p.join is not None:
        p.join(np.array([1.0, 0.0, 0.0, 0.0]), 1.0, 0.0, np.empty(0), screen, np.empty(1), 1, BLOCK)


def run(p: Plan, x: Inputs, out: Output, *, label: str, progress: bool = False) -> Output:
    """Integrate the whole stream into ``out``; ``out.rate`` is the compiled loop's samples per second.

    The kernels are first run on the stream's first interval, which compiles
    them or loads them from numba's cache (saying so on a terminal when it
    compiles), so the rate measured is the loop's, not the compiler's.
    """
    from imuprop.kernels import is_cached
    from imuprop.kernels.common import cache_dir

    n = x.t_ns.size
    if not np.isfinite(x.w[0]).all():
        out.bad = 0
        return out
    used = p.used(n - 1, x.every)
    missing = [k for k in used if not is_cached(k)]
    if missing:
        notice(f"compiling the {label} integrator once; cached in {cache_dir(missing[0])}", enabled=progress)
    small = Inputs(x.t_ns[:2], x.w[:2], x.bias, x.q0, x.e0, x.frame, x.every, x.screen)
    _loop(p, small, allocate(p, 2, 1), None)
    if p.joins(n - 1, x.every):
        load_joins(p, frame=x.frame, every=x.every, screen=x.screen)
    start = time.perf_counter()
    with Progress(n, f"integrating {label}", enabled=progress) as bar:
        _loop(p, x, out, bar)
    elapsed = time.perf_counter() - start
    out.rate = n / elapsed if elapsed > 0 else float("inf")
    return out


__all__ = [
    "BLOCK",
    "Inputs",
    "Joint",
    "Output",
    "Plan",
    "allocate",
    "load_joins",
    "own_process",
    "plan",
    "run",
    "screen_rows",
    "segments",
]
