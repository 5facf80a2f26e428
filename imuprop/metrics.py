"""Drift metrics: how far a run is from a reference or from another run.

All errors compare two orientation series sample by sample. With q_est the
run's q_ib and q_ref the yardstick's, the **error rotation** is taken in the
world frame,

    δ = q_est ⊗ q_ref⁻¹,    so that    q_est = δ ⊗ q_ref,

and is summarised three ways (angles in rad here, degrees in reports):

* **total**: the geodesic angle of δ, 2·atan2(‖vec δ‖, |w_δ|), the same as
  :func:`imuprop.so3.geodesic_angle` (q_ref, q_est);
* **heading** (yaw): the signed angle ψ of the *twist* of δ about the world
  vertical z in the swing–twist decomposition δ = s ⊗ t, t = (cos ψ/2, 0, 0,
  sin ψ/2), ψ = 2·atan2(z_δ, w_δ) wrapped to (−π, π]. Positive ψ means the run
  is turned counter-clockwise about +z (seen from above) relative to the
  yardstick;
* **tilt** (roll/pitch): the angle θ of the *swing* s, a rotation about a
  horizontal axis, θ = 2·atan2(√(x_δ² + y_δ²), √(w_δ² + z_δ²)). It equals the
  angle between the world vertical as each orientation sees it in body
  coordinates, ∠(R_estᵀ·z, R_refᵀ·z): the part of the error an accelerometer
  would observe, whatever the heading.

The three satisfy cos(total/2) = cos(tilt/2)·cos(heading/2). The world z axis
is taken as vertical (z up, as in EuRoC's Vicon frame, ENU and the simulated
motions); where the yardstick's world frame has another vertical the split is
about its z axis all the same.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from imuprop import so3
from imuprop.errors import ReferenceDataError
from imuprop.gimbal import gimbal_departures
from imuprop.model import Drift, RunResult, Trajectory
from imuprop.options import Method
from imuprop.ordered import in_order, threads
from imuprop.progress import Progress

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

# Accuracy order of each ω model (the ω model sets the order, docs/kinematics.md).
_OMEGA_ORDER = {"cubic": 4, "linear": 2, "zoh": 1}
_SOLVER_ORDER = {"exp": 2, "rk4": 2, "forward": 0}
# Euler angles lose accuracy near their singularity; the other two never do.
_METHOD_ORDER = {"quat": 2, "matrix": 1, "euler": 0}


@dataclass(frozen=True)
class AttitudeError:
    """Per-sample error of one orientation series against another, in rad.

    Attributes:
        total_rad: ``(N,)`` geodesic angle in [0, π].
        tilt_rad: ``(N,)`` swing angle about a horizontal axis, in [0, π].
        heading_rad: ``(N,)`` signed twist about the world vertical, in (−π, π].
    """

    total_rad: FloatArray
    tilt_rad: FloatArray
    heading_rad: FloatArray


def attitude_error(q_est_wxyz: ArrayLike, q_ref_wxyz: ArrayLike) -> AttitudeError:
    """Total, tilt and heading error of ``q_est`` against ``q_ref`` (module docstring).

    Args:
        q_est_wxyz: ``(N, 4)`` the run's q_ib; need not be exactly unit.
        q_ref_wxyz: ``(N, 4)`` the yardstick's q_ib; NaN rows give NaN errors.

    Returns:
        The three ``(N,)`` error angles in rad.
    """
    est, ref = np.asarray(q_est_wxyz, dtype=np.float64), np.asarray(q_ref_wxyz, dtype=np.float64)
    shape = np.broadcast_shapes(est.shape, ref.shape)
    est, ref = np.broadcast_to(est, shape).reshape(-1, 4), np.broadcast_to(ref, shape).reshape(-1, 4)
    out = np.empty((3, est.shape[0]))
    for k in range(0, est.shape[0], so3.BLOCK_ROWS):  # a block at a time: temporaries in cache (so3.blockwise)
        part = slice(k, k + so3.BLOCK_ROWS)
        _error_angles(est[part], ref[part], out[:, part])
    total, tilt, heading = out.reshape(3, *shape[:-1])
    return AttitudeError(total, tilt, heading)


def _error_angles(est: FloatArray, ref: FloatArray, out: FloatArray) -> None:
    """Total, tilt and heading angle of δ = est ⊗ ref⁻¹ ``(M, 4)`` into ``out`` ``(3, M)`` (:func:`attitude_error`).

    δ is :func:`imuprop.so3.quat_multiply` of ``est`` and ``ref``'s conjugate, to
    the bit: the same products and sums, the conjugate's signs taken into them.
    The heading is 2·atan2(z, w) wrapped to (−π, π] as one atan2 of the
    double angle, atan2(2zw, w² − z²).
    """
    pw, px, py, pz = est[..., 0], est[..., 1], est[..., 2], est[..., 3]
    qw, qx, qy, qz = ref[..., 0], ref[..., 1], ref[..., 2], ref[..., 3]
    w = pw * qw + px * qx + py * qy + pz * qz
    x = px * qw - pw * qx - py * qz + pz * qy
    y = px * qz - pw * qy + py * qw - pz * qx
    z = py * qx - (pw * qz + px * qy) + pz * qw
    xy2, z2 = x * x + y * y, z * z
    np.arctan2(np.sqrt(xy2 + z2), np.abs(w), out=out[0])
    np.arctan2(np.sqrt(xy2), np.sqrt(w * w + z2), out=out[1])
    out[:2] *= 2.0
    np.arctan2(2.0 * z * w, (w - z) * (w + z), out=out[2])


def _summary(error_deg: FloatArray, signed_final: bool = False) -> dict[str, float]:
    final = float(error_deg[-1])
    return {
        "final_deg": final if signed_final else abs(final),
        "max_deg": float(np.max(np.abs(error_deg))),
        "rms_deg": float(np.sqrt(np.mean(error_deg**2))),
    }


def drift(error: AttitudeError, t_ns: IntArray, against: str, gaps_ns: Sequence[tuple[int, int]] = ()) -> Drift:
    """Summarise per-sample errors into the report's ``drift`` block.

    Only samples where the yardstick is defined (finite error) count.
    ``rate_deg_per_min`` is the final total error divided by the time from the
    first to the last counted sample. ``tilt`` and ``heading`` hold
    blocks (``final_deg``, ``max_deg``, ``rms_deg``; the heading's ``final_deg``
    is signed, its ``max_deg`` is of the magnitude), ``samples`` and
    ``duration_s`` of the counted span; ``gaps_deg`` :func:`gap_cost_deg`.

    Args:
        error: from :func:`attitude_error`.
        t_ns: ``(N,)`` the samples' times.
        against: ``reference`` or ``run:LABEL``.
        gaps_ns: the bridged gaps, each (last stamp before it, first after it).

    Raises:
        ReferenceDataError: no sample has a finite error.
    """
    finite = np.isfinite(error.total_rad)
    if not np.any(finite):
        raise ReferenceDataError(f"drift against {against}: expected overlapping samples, found none")
    ok = slice(None) if finite.all() else finite  # every sample, as a view rather than copies
    t = t_ns[ok]
    total = _summary(np.degrees(error.total_rad[ok]))
    minutes = float(t[-1] - t[0]) / 60e9
    return Drift(
        against=against,
        final_deg=total["final_deg"],
        max_deg=total["max_deg"],
        rms_deg=total["rms_deg"],
        rate_deg_per_min=total["final_deg"] / minutes if minutes > 0 else float("nan"),
        tilt=_summary(np.degrees(error.tilt_rad[ok])),
        heading=_summary(np.degrees(error.heading_rad[ok]), signed_final=True),
        samples=int(np.count_nonzero(finite)),
        duration_s=float(t[-1] - t[0]) * 1e-9,
        gaps_deg=gap_cost_deg(error.total_rad, t_ns, gaps_ns),
    )


def gap_cost_deg(error_rad: FloatArray, t_ns: IntArray, gaps_ns: Sequence[tuple[int, int]]) -> float | None:
    """What the error grew by across the gaps, in degrees: Σ error(after) − error(before), or ``None``.

    A gap bridged by the ω model leaves out the motion during it, so a jump
    of the error from the last sample before it to the first after it is its
    cost. Gaps outside ``t_ns`` or without an error on both sides do not count;
    ``None`` when none does.

    Args:
        error_rad: ``(N,)`` the run's error at ``t_ns`` (NaN where it has none).
        t_ns: ``(N,)`` strictly increasing.
        gaps_ns: each gap's (last stamp before it, first after it).
    """
    if not gaps_ns:
        return None
    ends = np.array(gaps_ns, dtype=np.int64).reshape(-1, 2)
    at = np.searchsorted(t_ns, ends)
    inside = (at < t_ns.size).all(axis=1)
    at = at[inside]
    found = (t_ns[at] == ends[inside]).all(axis=1)
    jumps = np.diff(error_rad[at[found]], axis=1)[:, 0]
    jumps = jumps[np.isfinite(jumps)]
    return float(np.degrees(jumps.sum())) if jumps.size else None


def accuracy_rank(method: str, solver: str, omega: str) -> tuple[int, int, int]:
    """A sort key: larger means a formulation expected to be more accurate.

    The ω model's order comes first (it sets the accuracy order),
    then the solver (forward Euler is first order whatever ω does), then the
    method (the Euler-angle ODE degrades near pitch ±90°; matrix and quaternion
    do not, the quaternion state needing no re-orthogonalisation).
    """
    return (_OMEGA_ORDER.get(omega, 0), _SOLVER_ORDER.get(solver, 0), _METHOD_ORDER.get(method, 0))


def most_accurate(trajectories: Sequence[Trajectory]) -> int:
    """Index of the run used as the yardstick when there is no reference (first of equals)."""
    if not trajectories:
        raise ValueError("expected at least one trajectory")
    return _best([(t.method, t.solver, t.omega_model) for t in trajectories], range(len(trajectories)))


def _best(kinds: Sequence[tuple[str, str, str]], among: Sequence[int]) -> int:
    """The index in ``among`` of the most accurate of ``kinds`` (method, solver, ω model), first of equals."""
    return max(among, key=lambda i: (accuracy_rank(*kinds[i]), -i))


@dataclass(frozen=True)
class Yardsticks:
    """What a scoring measures its runs against, chosen from what the runs are before any is integrated.

    Attributes:
        against: ``reference``, ``run:LABEL`` or ``None`` (one run, no reference).
        index: the run the others are measured against, without a reference.
        baseline: the most accurate run not of the Euler-angle ODE, which Euler
            runs' gimbal-lock events are measured against (:func:`gimbal_departures`).
        note: what the figures mean when they are differences between methods.
    """

    against: str | None
    index: int | None = None
    baseline: int | None = None
    note: str | None = None


def yardsticks(kinds: Sequence[tuple[str, str, str]], *, reference: bool) -> Yardsticks:
    """The yardsticks of runs of ``kinds`` (method, solver, ω model), with a reference or without."""
    others = [i for i, kind in enumerate(kinds) if kind[0] != Method.EULER]
    baseline = _best(kinds, others) if others else None
    if reference:
        return Yardsticks("reference", None, baseline)
    if len(kinds) < 2:
        return Yardsticks(None, None, baseline)
    index = _best(kinds, range(len(kinds)))
    label = "/".join(kinds[index])
    note = (
        f"no reference: every run is compared against the most accurate one, {label} "
        "(highest-order ω model and solver); these figures are differences between methods, not errors"
    )
    return Yardsticks(f"run:{label}", index, baseline, note)


def numerical_drift(trajectory: Trajectory) -> dict[str, float | None]:
    """Largest departure of the integrated state from its manifold.

    Returns:
        ``max_norm_error`` (max |‖q‖ − 1|, quaternion state) and
        ``max_orthogonality_error`` (max ‖RᵀR − I‖_F, matrix state); ``None``
        where the method has no such state.
    """
    norm = trajectory.norm_error
    orth = trajectory.orthogonality_error
    return {
        "max_norm_error": None if norm is None or norm.size == 0 else float(np.max(np.abs(norm))),
        "max_orthogonality_error": None if orth is None or orth.size == 0 else float(np.max(np.abs(orth))),
    }


def with_departures(trajectories: Sequence[Trajectory]) -> list[Trajectory]:
    """Euler runs with each gimbal-lock event measured against the most accurate other run."""
    baseline = yardsticks([(t.method, t.solver, t.omega_model) for t in trajectories], reference=True).baseline
    return _departed(trajectories, None if baseline is None else trajectories[baseline])


def _departed(trajectories: Sequence[Trajectory], baseline: Trajectory | None) -> list[Trajectory]:
    """Euler runs with each gimbal-lock event measured against ``baseline``; the others as they are."""
    if baseline is None:
        return list(trajectories)
    return [
        dataclasses.replace(t, events=gimbal_departures(t, baseline)) if t.method == Method.EULER else t
        for t in trajectories
    ]


@dataclass(frozen=True)
class RunOutput:
    """A run's trajectory, its summary and its per-sample error in degrees.

    ``error_deg`` is ``(N,)`` against what ``result.drift.against`` names, NaN
    where that yardstick has no value (outside the reference's span).
    ``error`` holds the same error in rad split into tilt and heading
    (:func:`attitude_error`).
    """

    trajectory: Trajectory
    result: RunResult
    error_deg: FloatArray | None
    error: AttitudeError | None = None


@dataclass(frozen=True)
class Scoring:
    """The scoring stage's result.

    Attributes:
        runs: every run with its summary and error, in the order given; empty for a
            scoring that kept the summaries alone (``pipeline.run(keep_samples=False)``).
        against: ``reference``, ``run:LABEL`` or ``None`` (one run, no reference).
        yardstick: index of the run the others were measured against, without a reference.
        note: what the figures mean when they are differences between methods.
        results: every run's summary, in the order given: those of ``runs`` whenever
            there are runs (so a ``dataclasses.replace`` of ``runs`` brings theirs).
    """

    runs: tuple[RunOutput, ...]
    against: str | None
    yardstick: int | None = None
    note: str | None = None
    results: tuple[RunResult, ...] = ()

    def __post_init__(self) -> None:
        if self.runs:
            object.__setattr__(self, "results", tuple(o.result for o in self.runs))


def _masked(err: AttitudeError, mask: NDArray[np.bool_]) -> AttitudeError:
    """``err`` with the samples outside ``mask`` set to NaN (not counted by :func:`drift`)."""
    return AttitudeError(*(np.where(mask, a, np.nan) for a in (err.total_rad, err.tilt_rad, err.heading_rad)))


def score(
    trajectories: Sequence[Trajectory],
    reference_wxyz: FloatArray | None,
    drift_mask: NDArray[np.bool_] | None = None,
    *,
    gaps_ns: Sequence[tuple[int, int]] = (),
    progress: bool = False,
) -> Scoring:
    """Measure every run's drift and numerical drift: the scoring stage.

    Against the reference where there is one (at ``drift_mask``'s samples for a
    sparse reference), else against the most accurate run
    (:func:`most_accurate`) when there are several; Euler runs' gimbal events
    gain their departure figures (:func:`with_departures`).

    Args:
        trajectories: runs over the same samples.
        reference_wxyz: ``(N, 4)`` the reference at those samples, NaN where it has none.
        drift_mask: ``(N,)`` the samples drift is measured at, or ``None`` for all.
        gaps_ns: the stream's bridged gaps, each (last stamp before it, first after it): ``Drift.gaps_deg``.
        progress: a progress bar on a terminal, by run, when scoring lasts.
    """
    kinds = [(t.method, t.solver, t.omega_model) for t in trajectories]
    sticks = yardsticks(kinds, reference=reference_wxyz is not None)
    held = {i: trajectories[i] for i in (sticks.index, sticks.baseline) if i is not None}
    scored = score_runs(
        trajectories,
        range(len(trajectories)),
        sticks,
        held,
        reference_wxyz=reference_wxyz,
        drift_mask=drift_mask,
        gaps_ns=gaps_ns,
        progress=progress,
    )
    return Scoring(tuple(scored), sticks.against, sticks.index, sticks.note)


def score_runs(
    trajectories: Sequence[Trajectory],
    indices: Sequence[int],
    sticks: Yardsticks,
    held: Mapping[int, Trajectory],
    *,
    reference_wxyz: FloatArray | None,
    drift_mask: NDArray[np.bool_] | None = None,
    gaps_ns: Sequence[tuple[int, int]] = (),
    progress: bool = False,
) -> list[RunOutput]:
    """Some of a scoring's runs, measured as :func:`score` measures them: a scoring run by run.

    Args:
        trajectories: the runs to measure, runs ``indices`` of the scoring.
        indices: their places among the scoring's runs.
        sticks: the scoring's :func:`yardsticks`.
        held: the trajectories of the runs ``sticks`` names (its ``index`` and ``baseline``), by place.
        reference_wxyz: as for :func:`score`.
        drift_mask: as for :func:`score`.
        gaps_ns: as for :func:`score`.
        progress: as for :func:`score`.
    """
    baseline = None if sticks.baseline is None else held[sticks.baseline]
    runs = _departed(trajectories, baseline)
    yard_q = reference_wxyz if sticks.index is None else held[sticks.index].quat_wxyz

    def one(k: int) -> RunOutput:
        yardstick = indices[k] == sticks.index
        args = (runs[k], yard_q, sticks.against, reference_wxyz, drift_mask)
        return _score_run(*args, gaps_ns=gaps_ns, yardstick=yardstick)

    outputs = []
    with Progress(len(runs), "measuring drift", enabled=progress) as bar:
        # Runs are scored apart, by numpy over blocks that release the GIL: on threads, in order.
        for output in in_order(one, range(len(runs)), threads(), "imuprop-metrics"):
            outputs.append(output)
            bar.advance()
    return outputs


def _score_run(
    traj: Trajectory,
    yard_q: FloatArray | None,
    against: str | None,
    reference_wxyz: FloatArray | None,
    drift_mask: NDArray[np.bool_] | None,
    *,
    gaps_ns: Sequence[tuple[int, int]],
    yardstick: bool,
) -> RunOutput:
    """One run's drift against the yardstick ``yard_q`` and its numerical drift.

    The yardstick measured against itself is 0 wherever it is defined, not
    the rounding of its error rotation's sums (a few 1e-15°).
    """
    err = None
    if yard_q is not None and yardstick:  # NaN where its state is not a number, as against any other run
        zero = np.where(np.all(np.isfinite(yard_q), axis=1), 0.0, np.nan)
        err = AttitudeError(zero, zero.copy(), zero.copy())
    elif yard_q is not None:
        err = attitude_error(traj.quat_wxyz, yard_q)
    measured = err if err is None or drift_mask is None or reference_wxyz is None else _masked(err, drift_mask)
    numerical = numerical_drift(traj)
    result = RunResult(
        method=traj.method,
        solver=traj.solver,
        omega=traj.omega_model,
        samples_per_s=traj.samples_per_s,
        final_quat_wxyz=(
            float(traj.quat_wxyz[-1, 0]),
            float(traj.quat_wxyz[-1, 1]),
            float(traj.quat_wxyz[-1, 2]),
            float(traj.quat_wxyz[-1, 3]),
        ),
        drift=drift(measured, traj.t_ns, against, gaps_ns) if measured is not None and against is not None else None,
        max_norm_error=numerical["max_norm_error"],
        max_orthogonality_error=numerical["max_orthogonality_error"],
        events=traj.events,
        yardstick=yardstick,
    )
    return RunOutput(traj, result, None if err is None else np.degrees(err.total_rad), err)


__all__ = [
    "AttitudeError",
    "RunOutput",
    "Scoring",
    "Yardsticks",
    "accuracy_rank",
    "attitude_error",
    "drift",
    "gap_cost_deg",
    "most_accurate",
    "numerical_drift",
    "score",
    "score_runs",
    "with_departures",
    "yardsticks",
]
