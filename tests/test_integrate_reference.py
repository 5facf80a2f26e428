"""Every method × solver × ω model against a slow one-sample-at-a-time reference, within 1e-12 rad."""

from __future__ import annotations

import numpy as np
import pytest
import slow_reference

from imuprop import integrate, propagate, so3
from imuprop.model import GyroStream
from imuprop.options import VALID_COMBINATIONS, Method, OmegaModel, Solver


@pytest.mark.parametrize("split", [False, True], ids=["whole", "split"])
@pytest.mark.parametrize("frame", ["body", "world"])
@pytest.mark.parametrize("combo", VALID_COMBINATIONS, ids="/".join)
def test_every_combination_equals_the_slow_reference(
    combo: tuple[str, str, str], frame: str, split: bool, monkeypatch: pytest.MonkeyPatch
) -> None:
    """In one segment, and cut into segments where the run splits (blocks of 7, segments of 2 blocks at least)."""
    stream = slow_reference.random_stream(400, seed=11)
    method, solver, omega = combo
    if split:
        monkeypatch.setattr(propagate, "BLOCK", 7)
        monkeypatch.setattr(propagate, "SEGMENT_BLOCKS", 2)
        plan = propagate.plan(Method(method), Solver(solver), OmegaModel(omega))
        products = method == "quat" or (method == "matrix" and solver != "rk4")  # RK4's increments go ahead instead
        assert (len(propagate.segments(plan, stream.t_ns.size - 1, 1)) == 2) == products
    bias = np.array([0.012, -0.034, 0.0056])
    q0 = so3.euler_zyx_to_quat([0.2, 0.3, -0.5])
    got = integrate(stream, method=method, solver=solver, omega=omega, omega_frame=frame, bias=bias, initial=q0)
    expected = slow_reference.integrate(
        stream.t_ns, stream.omega_b, q0, method=method, solver=solver, omega=omega, frame=frame, bias=bias
    )
    err = so3.geodesic_angle(got.quat_wxyz, expected)
    assert float(np.max(err)) < 1e-12


@pytest.mark.parametrize("combo", [("quat", "exp", "cubic"), ("matrix", "rk4", "linear"), ("euler", "rk4", "cubic")])
def test_blocks_change_nothing(combo: tuple[str, str, str], monkeypatch: pytest.MonkeyPatch) -> None:
    """The running product carries its state across blocks: a block of 7 intervals gives the same run."""
    stream = slow_reference.random_stream(300, seed=5)
    method, solver, omega = combo
    whole = integrate(stream, method=method, solver=solver, omega=omega, renormalize=5)
    monkeypatch.setattr(propagate, "BLOCK", 7)
    monkeypatch.setattr(propagate, "MAX_SEGMENTS", 1)
    blocked = integrate(stream, method=method, solver=solver, omega=omega, renormalize=5)
    np.testing.assert_array_equal(blocked.quat_wxyz, whole.quat_wxyz)
    for name in ("norm_error", "orthogonality_error", "det_error", "euler_rpy_rad"):
        a, b = getattr(whole, name), getattr(blocked, name)
        assert (a is None) == (b is None)
        if a is not None:
            np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize("frame", ["body", "world"])
@pytest.mark.parametrize("combo", [c for c in VALID_COMBINATIONS if c[1] == "exp"], ids="/".join)
def test_rotations_past_the_series_equal_the_slow_reference(combo: tuple[str, str, str], frame: str) -> None:
    """Every fifth interval turns by 0.5–6 rad, past the exponential's series: those are made by sin and cos."""
    stream = slow_reference.random_stream(300, seed=7)
    h_s = np.diff(stream.t_ns)[:, None] * 1e-9
    turn = np.random.default_rng(8).uniform(0.5, 6.0, (stream.t_ns.size - 1, 1))
    unit = stream.omega_b[:-1] / np.linalg.norm(stream.omega_b[:-1], axis=1, keepdims=True)
    omega = stream.omega_b.copy()
    omega[:-1:5] = (unit * turn / h_s)[::5]
    fast = type(stream)(stream.t_ns, omega, "fast.csv", "csv")
    method, solver, omega_model = combo
    got = integrate(fast, method=method, solver=solver, omega=omega_model, omega_frame=frame)
    expected = slow_reference.integrate(
        fast.t_ns, fast.omega_b, np.array([1.0, 0.0, 0.0, 0.0]), method=method, solver=solver, omega=omega_model,
        frame=frame,
    )  # fmt: skip
    if omega_model == "zoh":  # the held rate alone decides the turn
        assert np.count_nonzero(np.linalg.norm(omega[:-1] * h_s, axis=1) >= 0.5) >= 50
    assert float(np.max(so3.geodesic_angle(got.quat_wxyz, expected))) < 1e-12


@pytest.mark.parametrize("where", [0, 1, 50, 97, 98])
@pytest.mark.parametrize("method", ["quat", "matrix"])
def test_a_gap_of_more_than_2_53_ns_keeps_the_cubics_abscissae_exact(method: str, where: int) -> None:
    """Every interval's cubic is the slow reference's before a 208-day gap, across it and after.

    Stamps spanning 2⁵³ ns or more are not all exact as float offsets from one
    of them, so such a piece of a block is run an interval at a time. The gap's
    own interval holds zero rates (its turn would be ω times 208 days).
    """
    rng = np.random.default_rng(where)
    dt = rng.integers(3_000_000, 7_000_000, 99)
    dt[where] = 2**54 + 3
    t_ns = 1_000_000 + np.concatenate([[0], np.cumsum(dt)]).astype(np.int64)
    omega = rng.normal(0.0, 1.0, (100, 3))
    omega[where : where + 2] = 0.0
    stream = GyroStream(t_ns, omega, "gap.csv", "csv")
    got = integrate(stream, method=method, solver="exp", omega="cubic")
    expected = slow_reference.integrate(
        t_ns, omega, np.array([1.0, 0.0, 0.0, 0.0]), method=method, solver="exp", omega="cubic"
    )
    assert float(np.max(so3.geodesic_angle(got.quat_wxyz, expected))) < 1e-12
