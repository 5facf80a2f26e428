"""Every method × solver × ω model against a slow one-sample-at-a-time reference, within 1e-12 rad."""

from __future__ import annotations

import numpy as np
import pytest
import slow_reference

from imuprop import integrate, propagate, so3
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
        rotations = method == "quat" or (method, solver) == ("matrix", "exp")
        assert (len(propagate.segments(plan, stream.t_ns.size - 1, 1)) == 2) == rotations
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
