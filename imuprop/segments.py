"""Segments between gaps: where they are, and each integrated on its own (``on_gap="split"``).

With ``on_gap="bridge"`` (the default) a stream is one segment and the ω model
integrates across its gaps; with ``split`` each run of samples between two gap
events is integrated separately and the results are joined
(:func:`integrate_segments`).
"""

from __future__ import annotations

import itertools
from collections.abc import Iterable, Sequence
from dataclasses import replace

import numpy as np
from numpy.typing import ArrayLike, NDArray

from imuprop import so3
from imuprop.errors import InputError
from imuprop.integration import integrate
from imuprop.model import Event, GyroStream, Trajectory
from imuprop.options import (
    DEFAULT_GIMBAL_MARGIN_DEG,
    DEFAULT_RENORMALIZE,
    DEFAULT_RUN,
    Method,
    OmegaFrame,
    OnGap,
    RunSpec,
    TimingPolicy,
)
from imuprop.quality import finite_rows, take

FloatArray = NDArray[np.float64]


def split_points(stream: GyroStream, events: Iterable[Event], policy: TimingPolicy) -> list[slice]:
    """The slices integrated on their own: :func:`segments` under ``on_gap="split"``, else the whole stream."""
    return segments(stream, events) if policy.on_gap is OnGap.SPLIT else [slice(0, len(stream))]


def segments(stream: GyroStream, events: Iterable[Event]) -> list[slice]:
    """The runs of samples between gaps, as slices of ``stream``.

    Args:
        stream: the repaired stream (strictly increasing ``t_ns``).
        events: events of that stream; only ``gap`` events are used, each
            splitting before the first sample at or after its ``t1_ns``.

    Returns:
        Consecutive slices covering the whole stream; one slice when there is no
        gap. A segment may hold a single sample (between two gaps).
    """
    t = stream.t_ns
    at = {int(np.searchsorted(t, e.t1_ns, side="left")) for e in events if e.kind == "gap"}
    bounds = [0, *sorted(at - {0, int(t.size)}), int(t.size)]
    return [slice(a, b) for a, b in itertools.pairwise(bounds) if b > a]


def join_trajectories(parts: Sequence[Trajectory]) -> Trajectory:
    """Concatenate the trajectories of consecutive segments into one.

    Per-sample arrays are concatenated (an array present in one part must be
    present in all), events are collected and ``samples_per_s`` is the total
    sample count over the total integration time.
    """
    if not parts:
        raise ValueError("join_trajectories: expected at least one trajectory")
    if len(parts) == 1:
        return parts[0]
    first = parts[0]

    def cat(name: str) -> FloatArray | None:
        arrays = [getattr(p, name) for p in parts]
        if all(a is None for a in arrays):
            return None
        return np.concatenate([np.asarray(a) for a in arrays])

    seconds = sum(len(p) / p.samples_per_s for p in parts if p.samples_per_s > 0)
    total = sum(len(p) for p in parts)
    return replace(
        first,
        t_ns=np.concatenate([p.t_ns for p in parts]),
        quat_wxyz=np.concatenate([p.quat_wxyz for p in parts]),
        norm_error=cat("norm_error"),
        orthogonality_error=cat("orthogonality_error"),
        det_error=cat("det_error"),
        euler_rpy_rad=cat("euler_rpy_rad"),
        events=tuple(e for p in parts for e in p.events),
        samples_per_s=total / seconds if seconds > 0 else float("nan"),
    )


def _one_sample(
    stream: GyroStream, quat_wxyz: FloatArray, spec: RunSpec, omega_frame: str, renormalize: str
) -> Trajectory:
    """The trajectory of a lone sample between two gaps: its initial orientation."""
    zero = np.zeros(1)
    method = spec.method
    return Trajectory(
        t_ns=stream.t_ns,
        quat_wxyz=quat_wxyz[None, :],
        method=method,
        solver=spec.solver,
        omega_model=spec.omega,
        omega_frame=omega_frame,
        renormalize=renormalize,
        norm_error=zero if method == Method.QUAT else None,
        orthogonality_error=zero if method == Method.MATRIX else None,
        det_error=zero if method == Method.MATRIX else None,
        euler_rpy_rad=so3.quat_to_euler_zyx(quat_wxyz)[None, :] if method == Method.EULER else None,
    )


def integrate_segments(
    stream: GyroStream,
    parts: Sequence[slice],
    initial: ArrayLike,
    reference_wxyz: FloatArray | None = None,
    *,
    spec: RunSpec = DEFAULT_RUN,
    omega_frame: str = OmegaFrame.BODY,
    bias: ArrayLike | None = None,
    renormalize: str | int = DEFAULT_RENORMALIZE,
    gimbal_margin_deg: float = DEFAULT_GIMBAL_MARGIN_DEG,
    progress: bool = False,
) -> Trajectory:
    """Integrate each segment on its own (``on_gap="split"``) and join the results.

    The first segment starts from ``initial``. Each later one starts from the
    reference at its first sample where the reference has a value there, else
    from the orientation the previous segment ended with (no rotation is
    assumed across the gap; the gap event says so).

    Args:
        stream: the repaired stream.
        parts: slices of ``stream`` from :func:`segments`; one slice covering it
            integrates the whole stream at once.
        initial: ``(4,)`` wxyz orientation at the first sample.
        reference_wxyz: ``(N, 4)`` the reference at every sample of ``stream``,
            NaN where it has none, or ``None``.
        spec: the method, solver and ω model.
        omega_frame: ``body`` or ``world``.
        bias: ``(3,)`` rad/s subtracted from every rate, or ``None``.
        renormalize: see :func:`imuprop.integration.integrate`.
        gimbal_margin_deg: see :func:`imuprop.integration.integrate`.
        progress: see :func:`imuprop.integration.integrate`.

    Returns:
        One trajectory over the whole stream.
    """
    out: list[Trajectory] = []
    q = np.asarray(initial, dtype=np.float64)
    for k, part in enumerate(parts):
        if k > 0:
            start = int(part.start or 0)
            if reference_wxyz is not None and np.all(np.isfinite(reference_wxyz[start])):
                q = reference_wxyz[start]
            else:
                q = out[-1].quat_wxyz[-1]
            q = q / np.linalg.norm(q)
        whole = part.start in (0, None) and part.stop is not None and part.stop >= len(stream)
        seg = stream if whole else take(stream, part)
        if len(seg) > 1:
            out.append(
                integrate(
                    seg,
                    method=spec.method,
                    solver=spec.solver,
                    omega=spec.omega,
                    omega_frame=omega_frame,
                    bias=None if bias is None else np.asarray(bias, dtype=np.float64),
                    initial=q,
                    renormalize=renormalize,
                    gimbal_margin_deg=gimbal_margin_deg,
                    progress=progress,
                )
            )
        else:
            out.append(_one_sample(seg, q, spec, str(omega_frame), str(renormalize)))
    return join_trajectories(out)


def check_finite(traj: Trajectory, work: GyroStream, bias_vec: FloatArray) -> None:
    """Raise InputError when the run's orientation is not finite: NaN must never read as a small drift."""
    bad = np.flatnonzero(~finite_rows(traj.quat_wxyz))
    if bad.size == 0:
        return
    k = int(bad[0])
    i = min(int(np.searchsorted(work.t_ns, traj.t_ns[k])), len(work) - 1)
    with np.errstate(over="ignore", invalid="ignore"):
        rate = float(np.linalg.norm(work.omega_b[max(i - 1, 0)] - bias_vec))
    raise InputError(
        f"{work.source}: run {traj.label} became non-finite at t_ns={int(traj.t_ns[k])} (sample {i}, |omega - bias| "
        f"= {rate:.6g} rad/s); expected rates and bias a gyro can measure"
    )


def integrate_run(
    work: GyroStream,
    parts: Sequence[slice],
    initial: ArrayLike,
    reference_wxyz: FloatArray | None,
    spec: RunSpec,
    *,
    omega_frame: str = OmegaFrame.BODY,
    bias_rad_s: FloatArray,
    renormalize: str | int = DEFAULT_RENORMALIZE,
    gimbal_margin_deg: float = DEFAULT_GIMBAL_MARGIN_DEG,
    progress: bool = False,
) -> Trajectory:
    """The integration stage for one run: :func:`integrate_segments`, then :func:`check_finite`.

    Raises:
        InputError: the run's orientation became non-finite.
    """
    traj = integrate_segments(
        work,
        parts,
        initial,
        reference_wxyz,
        spec=spec,
        omega_frame=omega_frame,
        bias=bias_rad_s,
        renormalize=renormalize,
        gimbal_margin_deg=gimbal_margin_deg,
        progress=progress,
    )
    check_finite(traj, work, bias_rad_s)
    return traj


__all__ = ["check_finite", "integrate_run", "integrate_segments", "join_trajectories", "segments", "split_points"]
