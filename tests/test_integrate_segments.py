"""A long run in segments on threads, each from the identity and joined: the same run as one segment."""

from __future__ import annotations

import os
from itertools import pairwise
from typing import Any

import numpy as np
import pytest
import slow_reference

from imuprop import integrate, ordered, propagate, so3
from imuprop.errors import TimingError
from imuprop.model import GyroStream, Trajectory
from imuprop.options import Method, OmegaModel, Solver
from imuprop.simulate import motion


@pytest.fixture
def small_segments(monkeypatch: pytest.MonkeyPatch) -> None:
    """Blocks of 7 intervals and segments of 2 blocks at least: a stream of a few hundred samples splits."""
    monkeypatch.setattr(propagate, "BLOCK", 7)
    monkeypatch.setattr(propagate, "SEGMENT_BLOCKS", 2)


def _whole(stream: GyroStream, monkeypatch: pytest.MonkeyPatch, **kw: Any) -> Trajectory:
    with monkeypatch.context() as m:
        m.setattr(propagate, "MAX_SEGMENTS", 1)
        return integrate(stream, **kw)


def test_segments_are_whole_blocks_covering_the_stream() -> None:
    quat = propagate.plan(Method.QUAT, Solver.EXP, OmegaModel.CUBIC)
    block, least = propagate.BLOCK, propagate.SEGMENT_BLOCKS * propagate.BLOCK
    assert propagate.segments(quat, least * 2 - 1, 1) == [(0, least * 2 - 1)]
    n = 5 * least + 3
    segs = propagate.segments(quat, n, 0)
    assert len(segs) == propagate.MAX_SEGMENTS
    assert segs[0][0] == 0
    assert segs[-1][1] == n
    assert all(b == c for (_, b), (c, _) in pairwise(segs))
    assert all(a % block == 0 for a, _ in segs)
    # The Euler ODE is not a product; a matrix product splits when re-orthonormalised every step, but RK4's,
    # whose increments are made on a second thread beside a run of one segment.
    euler = propagate.plan(Method.EULER, Solver.RK4, OmegaModel.CUBIC)
    assert propagate.segments(euler, n, 1) == [(0, n)]
    for solver in Solver:
        matrix = propagate.plan(Method.MATRIX, solver, OmegaModel.ZOH)
        assert propagate.segments(matrix, n, 5) == propagate.segments(matrix, n, 0) == [(0, n)]
        assert propagate.segments(matrix, n, 1) == (segs if solver is not Solver.RK4 else [(0, n)])
        # the exponential's states are rotations, joined as quaternions; forward Euler's products are joined whole
        assert matrix.joins_raw is (solver is Solver.FORWARD)
        assert (matrix.join in matrix.used(n, 1)) is (solver is Solver.EXP)
        assert (matrix.raw_join in matrix.used(n, 1)) is (solver is Solver.FORWARD)


def _qmul_pairs(a: tuple[float, ...], b: tuple[float, ...]) -> tuple[float, ...]:
    """a ⊗ b with each sum as two pairs, as the kernels sum it, in Python floats."""
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return (
        (aw * bw - ax * bx) - (ay * by + az * bz),
        (aw * bx + ax * bw) + (ay * bz - az * by),
        (aw * by - ax * bz) + (ay * bw + az * bx),
        (aw * bz + ax * by) + (az * bw - ay * bx),
    )


@pytest.mark.parametrize("canonical", [False, True], ids=["as is", "w >= 0"])
@pytest.mark.parametrize("frame", [0, 1], ids=["body", "world"])
def test_the_join_is_the_product_on_its_side_to_the_bit(
    frame: int, canonical: bool, monkeypatch: pytest.MonkeyPatch
) -> None:
    """q_s ⊗ P (body) and P ⊗ q_s (world), q_s at unit norm from ``renorm_row`` on, each as one product gives it.

    The world join multiplies conj(q_s) ⊗ conj(P) and conjugates the result, which is the
    same arithmetic; before ``renorm_row`` q_s is taken as it is, and the norm errors up to
    it are ‖q_s‖·‖P‖ − 1 summed as e + d + e·d.
    """
    from imuprop.kernels.common import join

    rng = np.random.default_rng(11 + frame + 2 * canonical)
    p_rows = rng.normal(size=(41, 4))
    norm_err = rng.normal(size=41) * 1e-16
    qs = rng.normal(size=4)
    qs *= (1.0 + 3e-16) / np.linalg.norm(qs)
    out, err = p_rows.copy(), norm_err.copy()
    joint = propagate.Joint.of(join, qs, frame=frame, canonical=canonical, renorm_row=17)
    monkeypatch.setattr(propagate, "BLOCK", 8)  # rows 3 .. 39 end intervals 2 .. 38: blocks 0 .. 4
    tops = np.full(6, -1.0)
    joint.rows(3, out[3:40], err[3:40], screen=0.9, tops=tops)
    norm = float(np.sqrt((qs[0] ** 2 + qs[1] ** 2) + (qs[2] ** 2 + qs[3] ** 2)))
    for k in range(41):
        if not 3 <= k < 40:
            assert out[k].tolist() == p_rows[k].tolist()
            assert err[k] == norm_err[k]
            continue
        s = tuple(float(v) * (1.0 / norm if k >= 17 else 1.0) for v in qs)
        p_k = tuple(float(v) for v in p_rows[k])
        want = np.array(_qmul_pairs(s, p_k) if frame == 0 else _qmul_pairs(p_k, s))
        if canonical and want[0] < 0.0:
            want = -want
        assert out[k].tolist() == want.tolist(), k
        e, d = float(norm_err[k]), norm - 1.0
        assert err[k] == (e + d + e * d if k <= 17 else e), k
    w, x, y, z = out.T
    near = np.abs(2.0 * (w * y - x * z)) > 0.9 * (w * w + x * x + y * y + z * z)
    for block in range(6):  # a block's top is raised where one of its joined rows is near, and left otherwise
        rows = [k for k in range(3, 40) if (k - 1) // 8 == block]
        assert (tops[block] > 0.0) == bool(rows and near[rows].any()), block
    assert 0 < (tops > 0.0).sum() < 5  # the random rows are near in some blocks, not all


@pytest.mark.usefixtures("small_segments")
@pytest.mark.parametrize("most", [2, 4], ids=["2 segments", "4 segments"])
@pytest.mark.parametrize("renormalize", ["every", "never", 5])
@pytest.mark.parametrize("frame", ["body", "world"])
@pytest.mark.parametrize("combo", [("quat", "exp", "cubic"), ("quat", "rk4", "linear"), ("quat", "forward", "zoh")])
def test_joined_quaternions_keep_the_whole_runs_norm_errors(
    combo: tuple[str, str, str], frame: str, renormalize: str | int, most: int, monkeypatch: pytest.MonkeyPatch
) -> None:
    """‖q‖ − 1 before re-normalisation, the method's own invariant, as one segment gives it, to its last digits.

    With more than two segments each one's start is the one before joined to its own start.
    """
    monkeypatch.setattr(propagate, "MAX_SEGMENTS", most)
    stream = slow_reference.random_stream(300, seed=3)
    plan = propagate.plan(Method(combo[0]), Solver(combo[1]), OmegaModel(combo[2]))
    assert len(propagate.segments(plan, 299, 1)) == most
    method, solver, omega = combo
    kw: dict[str, Any] = {"method": method, "solver": solver, "omega": omega, "omega_frame": frame}
    kw["renormalize"] = renormalize
    split = integrate(stream, **kw)
    whole = _whole(stream, monkeypatch, **kw)
    assert float(np.max(so3.geodesic_angle(split.quat_wxyz, whole.quat_wxyz))) < 1e-14
    np.testing.assert_allclose(split.quat_wxyz, whole.quat_wxyz, rtol=0, atol=1e-14)
    assert split.norm_error is not None
    assert whole.norm_error is not None
    # Never re-normalised, forward Euler's norm grows ~θ²/8 a step: joined, it goes on growing, not from 0 again.
    np.testing.assert_allclose(split.norm_error, whole.norm_error, rtol=1e-12, atol=2e-15)
    if renormalize == "never" and solver == "forward":
        assert float(whole.norm_error[-1]) > 1e-4


@pytest.mark.usefixtures("small_segments")
@pytest.mark.parametrize("most", [2, 4], ids=["2 segments", "4 segments"])
@pytest.mark.parametrize("frame", ["body", "world"])
@pytest.mark.parametrize("omega", ["zoh", "cubic"])
def test_joined_matrices_keep_the_whole_runs_invariants(
    omega: str, frame: str, most: int, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Re-orthonormalised every step, ‖RᵀR − I‖ and det R − 1 of a segment are the whole run's within 1e-15."""
    monkeypatch.setattr(propagate, "MAX_SEGMENTS", most)
    stream = slow_reference.random_stream(300, seed=4)
    kw: dict[str, Any] = {"method": "matrix", "solver": "exp", "omega": omega, "omega_frame": frame}
    split = integrate(stream, **kw)
    whole = _whole(stream, monkeypatch, **kw)
    np.testing.assert_allclose(split.quat_wxyz, whole.quat_wxyz, rtol=0, atol=1e-14)
    assert np.all(split.quat_wxyz[:, 0] >= 0.0)  # the matrix's quaternion, w ≥ 0, joined or not
    for name in ("orthogonality_error", "det_error"):
        np.testing.assert_allclose(getattr(split, name), getattr(whole, name), rtol=0, atol=2e-15)
    # Re-orthonormalised less often the run is not split: the same run to the bit.
    kw["renormalize"] = 5
    np.testing.assert_array_equal(integrate(stream, **kw).quat_wxyz, _whole(stream, monkeypatch, **kw).quat_wxyz)


@pytest.mark.usefixtures("small_segments")
@pytest.mark.parametrize("most", [2, 4], ids=["2 segments", "4 segments"])
@pytest.mark.parametrize("frame", ["body", "world"])
def test_joined_forward_euler_products_are_the_whole_run(
    frame: str, most: int, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A later segment's products written whole, then R_s·P: the whole run's quaternions, ‖RᵀR − I‖ and det R − 1.

    Forward Euler's steps are off SO(3) by 1e-5 and more here: joined as rotations they would be off by as much.
    """
    monkeypatch.setattr(propagate, "MAX_SEGMENTS", most)
    stream = slow_reference.random_stream(300, seed=5)
    plan = propagate.plan(Method.MATRIX, Solver.FORWARD, OmegaModel.ZOH)
    assert len(propagate.segments(plan, 299, 1)) == most
    kw: dict[str, Any] = {"method": "matrix", "solver": "forward", "omega": "zoh", "omega_frame": frame}
    split = integrate(stream, **kw)
    whole = _whole(stream, monkeypatch, **kw)
    assert float(np.max(so3.geodesic_angle(split.quat_wxyz, whole.quat_wxyz))) < 1e-14
    np.testing.assert_allclose(split.quat_wxyz, whole.quat_wxyz, rtol=0, atol=1e-14)
    assert np.all(split.quat_wxyz[:, 0] >= 0.0)
    for name in ("orthogonality_error", "det_error"):
        np.testing.assert_allclose(getattr(split, name), getattr(whole, name), rtol=1e-12, atol=2e-15)
    assert whole.orthogonality_error is not None
    assert float(np.max(whole.orthogonality_error)) > 1e-5


@pytest.mark.usefixtures("small_segments")
@pytest.mark.parametrize(
    "combo", [("quat", "exp", "cubic"), ("matrix", "exp", "linear"), ("matrix", "forward", "zoh")], ids="/".join
)
def test_segments_do_not_depend_on_the_threads(combo: tuple[str, str, str], monkeypatch: pytest.MonkeyPatch) -> None:
    """One thread runs the same segments one after the other: the run is the same to the bit."""
    stream = slow_reference.random_stream(300, seed=8)
    method, solver, omega = combo
    two = integrate(stream, method=method, solver=solver, omega=omega)
    monkeypatch.setattr(propagate, "threads", lambda: 1)
    one = integrate(stream, method=method, solver=solver, omega=omega)
    np.testing.assert_array_equal(one.quat_wxyz, two.quat_wxyz)
    for name in ("norm_error", "orthogonality_error", "det_error"):
        if getattr(one, name) is not None:
            np.testing.assert_array_equal(getattr(one, name), getattr(two, name))


@pytest.mark.parametrize(("method", "solver"), [("quat", "exp"), ("matrix", "exp"), ("matrix", "forward")])
def test_gimbal_events_across_a_join_are_the_whole_runs(
    method: str, solver: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Pitch through ±90° eight times in 20 s, the second half in a joined segment: the same events."""
    m = motion("constant", duration_s=20.0, axis=(0.0, 1.0, 0.0), rate_rad_s=1.3, noise_rad_s=0.01, seed=2)
    stream = GyroStream(m.t_ns, m.omega_b, "passes.csv", "csv")
    monkeypatch.setattr(propagate, "BLOCK", 64)
    monkeypatch.setattr(propagate, "SEGMENT_BLOCKS", 4)
    omega = "zoh" if solver == "forward" else "cubic"
    kw: dict[str, Any] = {"method": method, "solver": solver, "omega": omega, "gimbal_margin_deg": 2.0}
    split = integrate(stream, **kw)
    whole = _whole(stream, monkeypatch, **kw)
    assert len(whole.events) >= 8
    assert len(split.events) == len(whole.events)
    for ours, full in zip(split.events, whole.events, strict=True):
        assert (ours.t0_ns, ours.t1_ns) == (full.t0_ns, full.t1_ns)
        a, b = dict(ours.data), dict(full.data)
        cos_ours, cos_full = a.pop("min_abs_cos_pitch"), b.pop("min_abs_cos_pitch")
        assert a == b
        assert cos_ours == pytest.approx(cos_full, rel=0, abs=2e-12)  # the runs' rounding, 1e-16 a step
    assert float(np.max(so3.geodesic_angle(split.quat_wxyz, whole.quat_wxyz))) < 1e-12


@pytest.mark.usefixtures("small_segments")
@pytest.mark.parametrize("bad_at", [[250], [40, 250]])
def test_the_first_bad_sample_is_named_whichever_segment_it_is_in(bad_at: list[int]) -> None:
    n = 300
    t = np.arange(n, dtype=np.int64) * 5_000_000
    w = np.full((n, 3), 0.1)
    w[bad_at, 1] = np.nan
    with pytest.raises(TimingError, match=f"at sample {bad_at[0]}$"):
        integrate(GyroStream(t, w, "bad.csv", "csv"), method="quat", solver="exp", omega="cubic")


def test_omp_num_threads_caps_the_threads(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("OMP_NUM_THREADS", "1")
    assert ordered.threads() == 1
    monkeypatch.delenv("OMP_NUM_THREADS")
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1
    assert ordered.threads() == cores
    monkeypatch.setenv("OMP_NUM_THREADS", "not a number")  # not a count: no limit
    assert ordered.threads() == cores
