"""The calibration fit's analytic Jacobian: against a slow sum-by-sum reference and against finite differences."""

from __future__ import annotations

import dataclasses
import itertools
from typing import Any

import numpy as np
import pytest

from imuprop import calibrate, simulate, so3
from imuprop.calibrate import FitProblem, ModelSpec
from imuprop.options import FitModel, RunSpec
from imuprop.reference import associate, reference_gap_ns

BIAS = (0.01, -0.02, 0.005)  # rad/s


def _problem(parts: int, thin: int) -> FitProblem:
    m = simulate.motion("euler-sine", rate_hz=200.0, duration_s=12.0, bias_rad_s=BIAS, noise_rad_s=1e-3, seed=7)
    stream = simulate.to_stream(m)
    assert stream.reference is not None
    cuts = np.linspace(0, len(stream), parts + 1).astype(int)
    pieces = [slice(int(a), int(b)) for a, b in itertools.pairwise(cuts)]
    problem = calibrate.make_problem(
        stream, pieces, stream.reference, offset_ns=0, q_bs=None, spec=RunSpec.with_defaults(), drift_mask=None
    )
    return dataclasses.replace(problem, rows=problem.rows[::thin])


def _layout(problem: FitProblem, fit: FitModel, drift_s: float | None) -> Any:
    t = problem.stream.t_ns
    knots = calibrate._knots(int(t[0]), int(t[problem.rows[-1]]), drift_s)
    return calibrate._Layout(knots, ModelSpec(fit, drift_s), False, False)


def _theta(layout: Any, seed: int) -> Any:
    """Near the truth: the simulated bias at every knot, M near I."""
    rng = np.random.default_rng(seed)
    theta = layout.start(np.asarray(BIAS))
    theta[: layout.n_bias] += rng.normal(0.0, 1e-4, layout.n_bias)
    theta[layout.n_bias :] += rng.normal(0.0, 1e-3, layout.n_matrix)
    return theta


def _jacobian_sum_by_sum(ev: Any, layout: Any, problem: FitProblem) -> Any:
    """The rate Jacobian accumulated interval by interval into the measured samples after it (np.add.at)."""
    stream, rows = problem.stream, problem.rows
    n_b, n_m, k = layout.n_bias, layout.n_matrix, layout.knots_ns.size
    rot = so3.quat_to_matrix(so3.quat_normalize(ev.quat_wxyz))
    h = np.diff(stream.t_ns).astype(np.float64) * 1e-9
    q_j = -np.einsum("nab,bc->nac", rot[:-1], np.linalg.inv(ev.matrix)) * h[:, None, None]
    jac = np.zeros((rows.size, 3, n_b + n_m))
    idx, u = calibrate._knot_index(stream.t_ns[:-1], layout.knots_ns) if k > 1 else (None, None)
    for part in problem.parts:
        a, b = int(part.start), int(part.stop)
        mine = np.flatnonzero((rows >= a) & (rows < b))
        j = np.arange(a, b - 1)
        bucket = np.searchsorted(rows[mine], j + 1, side="left")  # the first measured sample after interval j
        if n_b:
            acc = np.zeros((mine.size + 1, k, 3, 3))
            if idx is None or u is None:
                np.add.at(acc[:, 0], bucket, q_j[j])
            else:
                np.add.at(acc, (bucket, idx[j]), (1.0 - u[j])[:, None, None] * q_j[j])
                np.add.at(acc, (bucket, idx[j] + 1), u[j][:, None, None] * q_j[j])
            cum = np.cumsum(acc, axis=0)[: mine.size]
            jac[mine, :, :n_b] = np.einsum("qab,qiac->qbic", rot[rows[mine]], cum).reshape(mine.size, 3, n_b)
        if n_m:
            contrib = np.stack([q_j[j][:, :, r] * ev.omega[j][:, c, None] for r, c in layout.entries], axis=2)
            acc_m = np.zeros((mine.size + 1, 3, n_m))
            np.add.at(acc_m, bucket, contrib)
            cum_m = np.cumsum(acc_m, axis=0)[: mine.size]
            jac[mine, :, n_b:] = np.einsum("qab,qap->qbp", rot[rows[mine]], cum_m)
    return jac.reshape(rows.size * 3, n_b + n_m)


@pytest.mark.parametrize(
    ("fit", "drift_s", "parts", "thin"),
    [
        (FitModel.BIAS, None, 1, 1),
        (FitModel.BIAS, 4.0, 2, 1),  # three knots and two segments
        (FitModel.BIAS_SCALE, None, 1, 7),  # every 7th sample measured
        (FitModel.FULL, 3.0, 3, 3),
    ],
)
def test_the_rate_jacobian_equals_the_sum_by_sum_reference(
    fit: FitModel, drift_s: float | None, parts: int, thin: int
) -> None:
    problem = _problem(parts, thin)
    layout = _layout(problem, fit, drift_s)
    theta = _theta(layout, seed=parts)
    ev = calibrate._evaluate(theta, layout, problem)
    fast = calibrate._rate_jacobian(ev, layout, problem)
    slow = _jacobian_sum_by_sum(ev, layout, problem)
    assert fast.shape == slow.shape == (3 * problem.rows.size, layout.size)
    scale = np.abs(slow).max(axis=0)
    assert np.all(scale > 0)
    assert np.abs(fast - slow).max(axis=0) / scale == pytest.approx(0.0, abs=1e-11)


@pytest.mark.parametrize(("fit", "drift_s"), [(FitModel.BIAS, 4.0), (FitModel.FULL, None)])
def test_the_rate_jacobian_matches_central_differences_of_the_residual(fit: FitModel, drift_s: float | None) -> None:
    problem = _problem(2, 5)
    layout = _layout(problem, fit, drift_s)
    theta = _theta(layout, seed=11)
    jac = calibrate._rate_jacobian(calibrate._evaluate(theta, layout, problem), layout, problem)
    for i in range(layout.size):
        step = 1e-6 if i < layout.n_bias else 1e-5
        plus, minus = theta.copy(), theta.copy()
        plus[i] += step
        minus[i] -= step
        r_plus = calibrate._evaluate(plus, layout, problem).residual.reshape(-1)
        r_minus = calibrate._evaluate(minus, layout, problem).residual.reshape(-1)
        column = (r_plus - r_minus) / (2.0 * step)
        # The propagation is first order in the error (~1e-2 rad here), and so is its distance to the
        # discrete integrator's differences: a wrong sign, knot or segment would be off by the column itself.
        assert np.abs(jac[:, i] - column).max() <= 2e-2 * np.abs(column).max(), i


def test_a_problem_replaced_at_another_offset_slerps_its_own_reference() -> None:
    problem = _problem(1, 1)
    layout = _layout(problem, FitModel.BIAS, None)
    theta = _theta(layout, seed=3)
    calibrate._evaluate(theta, layout, problem)  # keeps the reference at the problem's offset
    moved = dataclasses.replace(problem, offset_ns=problem.offset_ns + 7_000_000)
    assert moved.reference is not None
    expected = associate(moved.reference, moved.stream.t_ns, moved.offset_ns, reference_gap_ns(moved.reference))
    got = calibrate._associated(moved, moved.offset_ns, moved.q_bs)
    finite = np.isfinite(expected[:, 0])
    assert np.array_equal(np.isfinite(got[:, 0]), finite)
    np.testing.assert_array_equal(got[finite], expected[finite])
    assert not np.array_equal(got[finite], calibrate._associated(problem, problem.offset_ns, problem.q_bs)[finite])


def test_a_problem_measured_at_other_rows_keeps_what_does_not_depend_on_them() -> None:
    problem = _problem(1, 1)
    layout = _layout(problem, FitModel.BIAS, None)
    calibrate._evaluate(_theta(layout, seed=5), layout, problem)
    fewer = problem.measured_at(problem.rows[::4])
    assert fewer.rows.size < problem.rows.size
    assert fewer.kept["reference"] is problem.kept["reference"]
    assert "reference" not in dataclasses.replace(problem, rows=problem.rows[::4]).kept


@pytest.mark.parametrize(
    "bounds", [[0, 0, 3, 3, 7, 10], [10], [0], [1, 2, 3, 4, 5, 6, 7, 8, 9, 10], [0, 5, 5, 5]], ids=str
)
def test_sums_up_to_bounds_equal_a_running_sum_read_at_them(bounds: list[int]) -> None:
    x = np.random.default_rng(4).normal(size=10)
    at = np.array(bounds, dtype=np.int64)
    expected = np.concatenate([[0.0], np.cumsum(x)])[at]
    np.testing.assert_allclose(calibrate._sums_up_to(x, at), expected, rtol=1e-13, atol=1e-15)
