"""Gimbal lock of the ZYX Euler angles: where it happens, what the integrator did, what it cost.

Euler angles (roll, pitch, yaw), ZYX, are singular at pitch β = ±90°, where
roll and yaw describe one rotation. An interval is *near* the singularity when
|cos β| < sin(margin), margin in degrees. For the Euler-angle method this is
where its ODE's 1/cos β blows up; for the quaternion and matrix methods only
the Euler angles written from their state are ill-defined there.

The integration kernels screen every sample in the same pass that integrates
(:func:`screen_threshold`); the events are built here from the screened samples,
in numpy: nothing here is compiled, and :mod:`imuprop.kernels` is imported
only inside the function that reads its constant, so importing this module
does not load numba.
"""

from __future__ import annotations

import math
from typing import TypedDict

import numpy as np
from numpy.typing import ArrayLike, NDArray

from imuprop import so3
from imuprop.errors import ConfigError
from imuprop.eventdata import GimbalData, payload
from imuprop.model import Event, Trajectory
from imuprop.options import Method, check_gimbal_margin

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


def gimbal_intervals(
    pitch_rad: ArrayLike, t_ns: ArrayLike, margin_deg: float = 1.0, *, action: str = "", method: str | None = None
) -> list[Event]:
    """Intervals where the ZYX Euler angles are near their singularity, |cos β| < sin(margin).

    Args:
        pitch_rad: ``(N,)`` pitch β in rad (any unwrapped value).
        t_ns: ``(N,)`` int64 sample times.
        margin_deg: distance from ±90° pitch, in degrees, that counts as locked.
        action: what the integrator did there, stored as ``data["action"]``.
        method: the run's method, stored as ``data["method"]`` when given.

    Returns:
        One ``gimbal_lock`` event per maximal run of samples inside the margin,
        t0_ns/t1_ns the first and last such sample, with ``min_abs_cos_pitch``,
        ``t_min_ns`` (where it is reached), ``samples`` and the first/last indices
        (:class:`~imuprop.eventdata.GimbalData`).
    """
    beta = np.asarray(pitch_rad, dtype=np.float64)
    t = np.asarray(t_ns, dtype=np.int64)
    return _gimbal_events(np.arange(beta.size), beta, t, margin_deg, action=action, method=method)


def _gimbal_events(
    idx: IntArray, pitch: FloatArray, t_ns: IntArray, margin_deg: float, *, action: str, method: str | None
) -> list[Event]:
    """:func:`gimbal_intervals` over the samples ``idx`` (increasing) of a run, ``pitch`` at those samples.

    Samples left out are taken to be outside the margin: a run inside it is
    contiguous in the run's own indices.
    """
    check_gimbal_margin(margin_deg)
    abs_cos = np.abs(np.cos(pitch))
    inside = np.flatnonzero(abs_cos < np.sin(np.radians(margin_deg)))
    if inside.size == 0:
        return []
    sample = idx[inside]
    breaks = np.flatnonzero(np.diff(sample) != 1)
    firsts = np.concatenate([[0], breaks + 1]).tolist()
    lasts = np.concatenate([breaks, [inside.size - 1]]).tolist()
    events = []
    for a, b in zip(firsts, lasts, strict=True):
        at = inside[a : b + 1]
        j = int(at[int(np.argmin(abs_cos[at]))])
        i0, i1 = int(sample[a]), int(sample[b])
        info = GimbalData(
            min_abs_cos_pitch=float(abs_cos[j]),
            t_min_ns=int(t_ns[idx[j]]),
            samples=i1 - i0 + 1,
            index0=i0,
            index1=i1,
            margin_deg=float(margin_deg),
        )
        if method is not None:
            info["method"] = method
        if action:
            info["action"] = action
        detail = (
            f"pitch within {margin_deg:g}° of ±90° for {i1 - i0 + 1} samples "
            f"(min |cos pitch| {abs_cos[j]:.3g}): roll and yaw are ill-defined here"
        )
        if action:
            detail += f"; {action}"
        events.append(Event("gimbal_lock", int(t_ns[i0]), int(t_ns[i1]), detail, info))
    return events


class Departure(TypedDict):
    """How far an Euler run left another run around one ``gimbal_lock`` event (degrees, geodesic)."""

    t0_ns: int
    t1_ns: int
    against: str
    before_deg: float
    after_deg: float
    jump_deg: float
    max_after_deg: float
    end_deg: float


def departure_after_events(euler_traj: Trajectory, quat_traj: Trajectory) -> list[Departure]:
    """How far an Euler-method run departs from a quaternion (or matrix) run around each gimbal event.

    Both runs must share ``t_ns``. For every ``gimbal_lock`` event of
    ``euler_traj``: the geodesic angle in degrees between the two runs at the
    last sample before the event (``before_deg``), at the first sample after it
    (``after_deg``), its increase (``jump_deg``), the largest value from the
    event's start until the next event or the end (``max_after_deg``), and at
    the end of that stretch (``end_deg``).
    """
    if euler_traj.t_ns.shape != quat_traj.t_ns.shape or not np.array_equal(euler_traj.t_ns, quat_traj.t_ns):
        raise ConfigError("departure_after_events: expected two runs over the same samples")
    events = [e for e in euler_traj.events if e.kind == "gimbal_lock"]
    if not events:  # nothing to measure: the angle over a long run is the costly part
        return []
    angle = np.degrees(so3.geodesic_angle(euler_traj.quat_wxyz, quat_traj.quat_wxyz))
    n = angle.size
    out = []
    for idx, e in enumerate(events):
        i0 = int(np.searchsorted(euler_traj.t_ns, e.t0_ns, side="left"))
        i1 = int(np.searchsorted(euler_traj.t_ns, e.t1_ns, side="right")) - 1
        stop = n - 1
        if idx + 1 < len(events):
            stop = int(np.searchsorted(euler_traj.t_ns, events[idx + 1].t0_ns, side="left")) - 1
        before = float(angle[max(i0 - 1, 0)])
        after = float(angle[min(i1 + 1, n - 1)])
        out.append(
            Departure(
                t0_ns=e.t0_ns,
                t1_ns=e.t1_ns,
                against=quat_traj.label,
                before_deg=before,
                after_deg=after,
                jump_deg=after - before,
                max_after_deg=float(angle[i0 : stop + 1].max()),
                end_deg=float(angle[stop]),
            )
        )
    return out


FLAG_ACTION = "the run itself is unaffected; the Euler angles written from it are ill-defined here"
# Runs of screened samples a run records; more than this are found again by one pass over the output.
MAX_SCREENED_RUNS = 1 << 16


def screen_threshold(margin_deg: float) -> float:
    """The kernels' gimbal screen: |cos β| < sin(margin) ⇔ |sin β| > cos(margin), loosened by 0.1 %.

    Every sample inside the margin passes the screen whatever the rounding, so
    the events built on the screened runs alone are the events of the whole run.
    """
    return 0.999 * math.cos(math.radians(margin_deg))


def sin_pitch(quat_wxyz: FloatArray) -> FloatArray:
    """ZYX sin(pitch) = 2(wy − xz)/‖q‖² of ``(N, 4)`` quaternions, ``(N,)``, a block of rows at a time.

    The arithmetic, left to right, is the kernels' screen's (:func:`imuprop.kernels.common.screen_margin`).
    """
    return so3.blockwise(_sin_pitch, quat_wxyz)


def _sin_pitch(q: FloatArray) -> FloatArray:
    w, x, y, z = q[:, 0], q[:, 1], q[:, 2], q[:, 3]
    out: FloatArray = 2.0 * (w * y - x * z) / (w * w + x * x + y * y + z * z)
    return out


def screened_samples(n_runs: int, recorded: IntArray, quat: FloatArray, margin_deg: float) -> IntArray:
    """Indices of the samples that passed a kernel's screen, from the runs it recorded.

    When there were more runs than the kernel could hold, the screen is run
    again over the whole output.
    """
    if n_runs > recorded.shape[0]:
        found: IntArray = np.flatnonzero(np.abs(sin_pitch(quat)) > screen_threshold(margin_deg))
        return found
    runs = recorded[:n_runs]
    lengths = runs[:, 1] - runs[:, 0] + 1
    # The concatenated ranges runs[i, 0] .. runs[i, 1].
    shift = np.repeat(runs[:, 0] - (np.cumsum(lengths) - lengths), lengths)
    samples: IntArray = np.arange(int(lengths.sum()), dtype=np.int64) + shift
    return samples


def flag_euler_output(
    quat: FloatArray, t_ns: IntArray, margin_deg: float, method: Method, samples: IntArray
) -> list[Event]:
    """Gimbal intervals of the Euler angles written from a quaternion or matrix run, on the screened samples."""
    if samples.size == 0:
        return []
    pitch = np.arcsin(np.clip(sin_pitch(quat[samples]), -1.0, 1.0))
    return _gimbal_events(samples, pitch, t_ns, margin_deg, action=FLAG_ACTION, method=method.value)


def euler_events(
    euler: FloatArray, t_ns: IntArray, margin_deg: float, floored: NDArray[np.uint8], samples: IntArray
) -> list[Event]:
    """Gimbal events of an Euler-method run, each saying how its ODE went through (``floored`` steps counted)."""
    from imuprop import kernels

    if samples.size == 0:
        return []
    pitch = euler[samples, 1]
    events = _gimbal_events(samples, pitch, t_ns, margin_deg, action="", method=Method.EULER.value)
    out = []
    for e in events:
        lock = payload(e, "gimbal_lock")
        i0, i1 = lock["index0"], lock["index1"]
        # A step's floor flag is stored at its end sample: the steps into, through and out of the interval.
        hits = int(floored[i0 : min(i1 + 2, floored.size)].sum())
        action = (
            "the Euler-rate ODE was integrated through it unchanged (1/cos pitch as computed"
            + (f"; |cos pitch| floored at {kernels.COS_PITCH_FLOOR:g} in {hits} steps" if hits else "")
            + "); expect it to depart from the quaternion and matrix runs from here"
        )
        data: GimbalData = {**lock, "action": action, "floored_steps": hits}
        out.append(Event(e.kind, e.t0_ns, e.t1_ns, f"{e.detail}; {action}", data))
    return out


def gimbal_departures(euler: Trajectory, baseline: Trajectory) -> tuple[Event, ...]:
    """The Euler run's events, each ``gimbal_lock`` one with how far it left the baseline.

    The figures are :func:`departure_after_events`'s, merged
    into each event's ``data``: ``before_deg`` (geodesic angle between the runs
    at the last sample before the event), ``after_deg`` (first sample after
    it), ``jump_deg`` (their difference: what the pass through the singularity
    cost), ``max_after_deg`` and ``end_deg`` (largest, and last, until the next
    event or the end), and ``against`` (the baseline's label). Other events are
    returned unchanged.

    Args:
        euler: a run of the Euler-angle method.
        baseline: a run of another method over the same ``t_ns``.
    """
    figures = iter(departure_after_events(euler, baseline))
    out: list[Event] = []
    for event in euler.events:
        if event.kind != "gimbal_lock":
            out.append(event)
            continue
        found = next(figures)
        data: GimbalData = {
            **payload(event, "gimbal_lock"),
            "against": found["against"],
            "before_deg": found["before_deg"],
            "after_deg": found["after_deg"],
            "jump_deg": found["jump_deg"],
            "max_after_deg": found["max_after_deg"],
            "end_deg": found["end_deg"],
        }
        out.append(Event(event.kind, event.t0_ns, event.t1_ns, event.detail, data))
    return tuple(out)


__all__ = [
    "FLAG_ACTION",
    "MAX_SCREENED_RUNS",
    "departure_after_events",
    "euler_events",
    "flag_euler_output",
    "gimbal_departures",
    "gimbal_intervals",
    "screen_threshold",
    "screened_samples",
]
