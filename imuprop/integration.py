"""Orientation propagation: the public entry point :func:`integrate`.

Three formulations of the same kinematics (DESIGN conventions, ``docs/kinematics.md``):

* ``quat``: q̇ = ½ q ⊗ (0, ω_b) = ½ (0, ω_i) ⊗ q;
* ``matrix``: Ṙ = R·S(ω_b) = S(ω_i)·R;
* ``euler``: ZYX (roll, pitch, yaw) rates ė = E_b(e)·ω_b = E_i(e)·ω_i.

Each is stepped by a solver (``exp``, ``rk4``, ``forward``) under an assumption on
how ω varies between samples (``zoh``, ``linear``, ``cubic``). The sequential
loops live in :mod:`imuprop.kernels` (numba); that module is imported on the
first integration only, so importing :mod:`imuprop` stays fast.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from enum import StrEnum
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from imuprop import so3
from imuprop.bias import parse_bias
from imuprop.errors import ConfigError, TimingError
from imuprop.model import Event, GyroStream, Trajectory

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


class Method(StrEnum):
    """Which kinematics ODE is integrated."""

    QUAT = "quat"
    MATRIX = "matrix"
    EULER = "euler"


class Solver(StrEnum):
    """How one interval of the ODE is stepped."""

    EXP = "exp"
    RK4 = "rk4"
    FORWARD = "forward"


class OmegaModel(StrEnum):
    """How ω is assumed to vary between samples."""

    ZOH = "zoh"
    LINEAR = "linear"
    CUBIC = "cubic"


DEFAULT_METHOD = Method.QUAT
DEFAULT_SOLVER = Solver.EXP
DEFAULT_OMEGA = OmegaModel.CUBIC


def default_solver(method: str) -> str:
    """The default solver of a method: ``exp`` where it exists, ``rk4`` for ``euler``."""
    m = _parse(Method, method, "--method")
    return Solver.RK4.value if m is Method.EULER else DEFAULT_SOLVER.value


def _is_valid(method: Method, solver: Solver, omega: OmegaModel) -> bool:
    if method is Method.EULER and solver is Solver.EXP:
        return False
    # Forward Euler evaluates ω only at t_k: every ω model would give the same run.
    return not (solver is Solver.FORWARD and omega is not OmegaModel.ZOH)


VALID_COMBINATIONS: tuple[tuple[str, str, str], ...] = tuple(
    (m.value, s.value, o.value) for m in Method for s in Solver for o in OmegaModel if _is_valid(m, s, o)
)
"""Every (method, solver, ω model) that :func:`integrate` accepts."""


def _parse(enum: type[StrEnum], value: Any, option: str) -> Any:
    try:
        return enum(str(value).strip().lower())
    except ValueError:
        names = "|".join(e.value for e in enum)
        raise ConfigError(f"{option} {value!r}: unknown; expected {names}") from None


def parse_renormalize(value: str | int) -> int:
    """``every`` → 1, ``never`` → 0, ``N`` (a positive integer) → N: steps between re-normalisations."""
    text = str(value).strip().lower()
    if text == "every":
        return 1
    if text == "never":
        return 0
    try:
        every = int(text)
    except ValueError:
        every = -1
    if every < 1:
        raise ConfigError(f"--renormalize {value!r}: expected every, never or a positive integer N")
    # Beyond any log's length N means never; capping keeps it an int64 for the kernels.
    return min(every, 2**62)


def check_stream(t_ns: IntArray, omega: FloatArray, source: str) -> None:
    """Raise :class:`TimingError` naming the first sample that cannot be integrated.

    Integration needs at least two samples, strictly increasing ``t_ns`` and
    finite rates; the timing stage normally repairs the stream before.
    """
    if t_ns.size < 2:
        raise TimingError(f"{source}: expected at least 2 gyro samples to integrate, found {t_ns.size}")
    dt = np.diff(t_ns)
    if np.any(dt <= 0):
        i = int(np.argmax(dt <= 0)) + 1
        raise TimingError(
            f"{source}: expected strictly increasing timestamps, found t_ns[{i}]={t_ns[i]} after {t_ns[i - 1]}"
        )
    finite = np.isfinite(omega).all(axis=1)
    if not finite.all():
        i = int(np.argmin(finite))
        raise TimingError(f"{source}: expected finite angular rates, found {omega[i].tolist()} at sample {i}")


MAX_INITIAL_DEG = 360_000.0
"""Largest |angle| ``--initial`` accepts, in degrees (a thousand turns)."""


def parse_initial(initial: str | ArrayLike) -> FloatArray:
    """The orientation at the first sample when no reference aligns the runs, wxyz ``(4,)``.

    ``initial`` is ``--initial``'s text (``identity``, ``auto`` — identity
    here —, ``"ROLL,PITCH,YAW"`` in degrees) or a wxyz quaternion (normalised).

    Raises:
        ConfigError: ``reference`` (there is none to start from), or anything else.
    """
    if isinstance(initial, str):
        name = initial.strip().lower()
        if name in ("identity", "auto"):
            return np.array([1.0, 0.0, 0.0, 0.0])
        if name == "reference":
            raise ConfigError("--initial reference: expected a reference overlapping the log, found none")
        try:
            rpy = np.asarray(so3.parse_rpy_deg(initial), dtype=np.float64)
        except ValueError as exc:
            raise ConfigError(f"--initial: {exc} (or identity|reference)") from None
        # Beyond a thousand turns an angle has lost its degrees to rounding (1e300° is no angle at all).
        rpy_deg = np.degrees(rpy)
        if not np.all(np.isfinite(rpy)) or np.any(np.abs(rpy_deg) > MAX_INITIAL_DEG):
            raise ConfigError(
                f"--initial {initial}: expected angles within ±{MAX_INITIAL_DEG:g}° (roll, pitch, yaw), "
                f"found {', '.join(f'{v:g}' for v in rpy_deg)}"
            )
        return so3.euler_zyx_to_quat(rpy)
    q = np.asarray(initial, dtype=np.float64).reshape(-1)
    if q.shape != (4,) or not np.all(np.isfinite(q)) or np.linalg.norm(q) == 0.0:
        raise ConfigError(
            f"initial orientation: expected a finite non-zero (w, x, y, z) quaternion, found {q.tolist()}"
        )
    out: FloatArray = np.ascontiguousarray(q / np.linalg.norm(q))
    return out


def _initial_quat(initial: str | ArrayLike | None) -> FloatArray:
    return np.array([1.0, 0.0, 0.0, 0.0]) if initial is None else parse_initial(initial)


def _bias(bias: str | ArrayLike | None) -> FloatArray | None:
    if bias is None:
        return None
    choice = parse_bias(bias)
    if isinstance(choice, str):
        if choice == "none":
            return None
        raise ConfigError(
            f"bias {choice!r}: estimating a bias needs the whole stream and a reference or still intervals; "
            f"use imuprop.compare(..., bias={choice!r}) or give X,Y,Z in rad/s"
        )
    return choice


def _check_margin(margin_deg: float) -> None:
    if not 0.0 < margin_deg < 90.0:
        raise ConfigError(f"--gimbal-margin {margin_deg}: expected degrees in (0, 90)")


def gimbal_intervals(
    pitch_rad: ArrayLike, t_ns: ArrayLike, margin_deg: float = 1.0, *, action: str = "", **data: Any
) -> list[Event]:
    """Intervals where the ZYX Euler angles are near their singularity, |cos β| < sin(margin).

    Args:
        pitch_rad: ``(N,)`` pitch β in rad (any unwrapped value).
        t_ns: ``(N,)`` int64 sample times.
        margin_deg: distance from ±90° pitch, in degrees, that counts as locked.
        action: what the integrator did there, stored as ``data["action"]``.
        **data: further JSON-safe entries added to every event's data.

    Returns:
        One ``gimbal_lock`` event per maximal run of samples inside the margin,
        t0_ns/t1_ns the first and last such sample, with ``min_abs_cos_pitch``,
        ``t_min_ns`` (where it is reached), ``samples`` and the first/last indices.
    """
    beta = np.asarray(pitch_rad, dtype=np.float64)
    t = np.asarray(t_ns, dtype=np.int64)
    return _gimbal_events(np.arange(beta.size), beta, t, margin_deg, action=action, data=data)


def _gimbal_events(
    idx: IntArray, pitch: FloatArray, t_ns: IntArray, margin_deg: float, *, action: str, data: dict[str, Any]
) -> list[Event]:
    """:func:`gimbal_intervals` over the samples ``idx`` (increasing) of a run, ``pitch`` at those samples.

    Samples left out are taken to be outside the margin: a run inside it is
    contiguous in the run's own indices.
    """
    _check_margin(margin_deg)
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
        info: dict[str, Any] = {
            "min_abs_cos_pitch": float(abs_cos[j]),
            "t_min_ns": int(t_ns[idx[j]]),
            "samples": i1 - i0 + 1,
            "index0": i0,
            "index1": i1,
            "margin_deg": float(margin_deg),
        }
        if action:
            info["action"] = action
        info.update(data)
        detail = (
            f"pitch within {margin_deg:g}° of ±90° for {i1 - i0 + 1} samples "
            f"(min |cos pitch| {abs_cos[j]:.3g}): roll and yaw are ill-defined here"
        )
        if action:
            detail += f"; {action}"
        events.append(Event("gimbal_lock", int(t_ns[i0]), int(t_ns[i1]), detail, info))
    return events


def departure_after_events(euler_traj: Trajectory, quat_traj: Trajectory) -> list[dict[str, Any]]:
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
    angle = np.degrees(so3.geodesic_angle(euler_traj.quat_wxyz, quat_traj.quat_wxyz))
    events = [e for e in euler_traj.events if e.kind == "gimbal_lock"]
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
            {
                "t0_ns": e.t0_ns,
                "t1_ns": e.t1_ns,
                "against": quat_traj.label,
                "before_deg": before,
                "after_deg": after,
                "jump_deg": after - before,
                "max_after_deg": float(angle[i0 : stop + 1].max()),
                "end_deg": float(angle[stop]),
            }
        )
    return out


_FLAG_ACTION = "the run itself is unaffected; the Euler angles written from it are ill-defined here"
# Runs of screened samples the kernels record; more than this are found again by one pass over the output.
_MAX_RUNS = 1 << 16


def _screen(margin_deg: float) -> float:
    """The kernels' gimbal screen: |cos β| < sin(margin) ⇔ |sin β| > cos(margin), loosened by 0.1 %.

    Every sample inside the margin passes the screen whatever the rounding, so
    the events built on the screened runs alone are the events of the whole run.
    """
    return 0.999 * math.cos(math.radians(margin_deg))


def _screened_samples(n_runs: int, recorded: IntArray, quat: FloatArray, margin_deg: float) -> IntArray:
    """Indices of the samples that passed a kernel's screen, from the runs it recorded.

    When there were more runs than the kernel could hold, the screen is run
    again over the whole output (one compiled pass).
    """
    from imuprop import kernels as kn

    if n_runs > recorded.shape[0]:
        sin_p = np.empty(quat.shape[0])
        kn.sin_pitch(quat, sin_p)
        found: IntArray = np.flatnonzero(np.abs(sin_p) > _screen(margin_deg))
        return found
    runs = recorded[:n_runs]
    lengths = runs[:, 1] - runs[:, 0] + 1
    # The concatenated ranges runs[i, 0] .. runs[i, 1].
    shift = np.repeat(runs[:, 0] - (np.cumsum(lengths) - lengths), lengths)
    samples: IntArray = np.arange(int(lengths.sum()), dtype=np.int64) + shift
    return samples


def _flag_euler_output(
    quat: FloatArray, t_ns: IntArray, margin_deg: float, method: Method, samples: IntArray
) -> list[Event]:
    """Gimbal intervals of the Euler angles written from a quaternion or matrix run, on the screened samples."""
    from imuprop import kernels as kn

    if samples.size == 0:
        return []
    sin_p = np.empty(samples.size)
    kn.sin_pitch(np.ascontiguousarray(quat[samples]), sin_p)
    pitch = np.arcsin(np.clip(sin_p, -1.0, 1.0))
    return _gimbal_events(samples, pitch, t_ns, margin_deg, action=_FLAG_ACTION, data={"method": method.value})


def _euler_events(
    euler: FloatArray, t_ns: IntArray, margin_deg: float, floored: NDArray[np.uint8], samples: IntArray
) -> list[Event]:
    from imuprop.kernels import COS_PITCH_FLOOR

    if samples.size == 0:
        return []
    pitch = euler[samples, 1]
    events = _gimbal_events(samples, pitch, t_ns, margin_deg, action="", data={"method": Method.EULER.value})
    out = []
    for e in events:
        i0, i1 = int(e.data["index0"]), int(e.data["index1"])
        # A step's floor flag is stored at its end sample: the steps into, through and out of the interval.
        hits = int(floored[i0 : min(i1 + 2, floored.size)].sum())
        action = (
            "the Euler-rate ODE was integrated through it unchanged (1/cos pitch as computed"
            + (f"; |cos pitch| floored at {COS_PITCH_FLOOR:g} in {hits} steps" if hits else "")
            + "); expect it to depart from the quaternion and matrix runs from here"
        )
        data = {**e.data, "action": action, "floored_steps": hits}
        out.append(Event(e.kind, e.t0_ns, e.t1_ns, f"{e.detail}; {action}", data))
    return out


def _run_kernel(
    kernel: Any, n: int, args: Sequence[Any], outs: Sequence[NDArray[Any]], runs: IntArray
) -> tuple[float, int, int]:
    """Run ``kernel(*args, *outs, runs)``.

    A two-sample call first compiles the kernel or loads it from numba's cache,
    so the rate measured is the loop, not the compiler.

    Returns:
        (samples per second of the compiled loop alone, first sample failing the
        kernel's checks or −1, number of screened runs).
    """
    t_small, w_small = args[0][:2], args[1][:2]
    kernel(t_small, w_small, *args[2:], *(o[:2] for o in outs), runs)
    start = time.perf_counter()
    bad, n_runs = kernel(*args, *outs, runs)
    elapsed = time.perf_counter() - start
    return (n / elapsed if elapsed > 0 else float("inf")), int(bad), int(n_runs)


def _parse_run(method: str, solver: str, omega: str, omega_frame: str) -> tuple[Method, Solver, OmegaModel, str]:
    """The run's method, solver, ω model and frame, or the ConfigError saying what is wrong."""
    m = _parse(Method, method, "--method")
    s = _parse(Solver, solver, "--solver")
    o = _parse(OmegaModel, omega, "--omega")
    frame = str(omega_frame).strip().lower()
    if frame not in ("body", "world"):
        raise ConfigError(f"--omega-frame {omega_frame!r}: unknown; expected body|world")
    if m is Method.EULER and s is Solver.EXP:
        raise ConfigError(
            "--solver exp is undefined for --method euler (Euler angles have no exponential map); use rk4 or forward"
        )
    if s is Solver.FORWARD and o is not OmegaModel.ZOH:
        raise ConfigError(
            f"--solver forward evaluates ω only at each interval's start, so --omega {o} would change nothing; "
            "use --omega zoh"
        )
    return m, s, o, frame


def integrate(
    stream: GyroStream,
    *,
    method: str = DEFAULT_METHOD,
    solver: str = DEFAULT_SOLVER,
    omega: str = DEFAULT_OMEGA,
    omega_frame: str = "body",
    bias: str | ArrayLike | None = None,
    initial: str | ArrayLike | None = None,
    renormalize: str | int = "every",
    gimbal_margin_deg: float = 1.0,
) -> Trajectory:
    """Integrate ``stream.omega_b`` to orientation.

    Args:
        stream: ``t_ns`` strictly increasing, ``omega_b`` finite rad/s ``(N, 3)``.
        method: ``quat``, ``matrix`` or ``euler``.
        solver: ``exp`` (not with ``euler``), ``rk4`` or ``forward`` (``zoh`` only).
        omega: ω between samples: ``zoh``, ``linear`` or ``cubic``.
        omega_frame: ``body`` (ω_b, the default) or ``world`` (the array holds ω_i).
        bias: ``(3,)`` rad/s (or ``"X,Y,Z"`` text) subtracted from every rate, or
            ``None``/``"none"``; estimated biases (``static``, ``fit``) need
            :func:`imuprop.compare`, which sees the whole stream.
        initial: ``(4,)`` wxyz initial orientation q_ib(t_0), ``"ROLL,PITCH,YAW"`` in
            degrees or ``"identity"``; ``None`` is identity.
        renormalize: ``every``, ``never`` or N (every N-th step) for the quaternion
            norm / matrix orthonormality; no effect on ``euler``.
        gimbal_margin_deg: |cos pitch| < sin(margin) is reported as gimbal lock.

    Returns:
        The trajectory at every sample of the stream, numerical-drift arrays,
        Euler state (``euler`` method) and ``gimbal_lock`` events.

    Raises:
        ConfigError: an unknown name or an invalid combination.
        TimingError: timestamps not strictly increasing, or non-finite rates.
    """
    m, s, o, frame = _parse_run(method, solver, omega, omega_frame)
    every = parse_renormalize(renormalize)
    _check_margin(gimbal_margin_deg)
    q0 = _initial_quat(initial)
    b = _bias(bias)

    t_ns = np.ascontiguousarray(stream.t_ns, dtype=np.int64)
    w = np.ascontiguousarray(stream.omega_b, dtype=np.float64)
    n = t_ns.size
    if n < 2:
        check_stream(t_ns, w, stream.source)

    from imuprop import kernels as kn

    model = {OmegaModel.ZOH: kn.ZOH, OmegaModel.LINEAR: kn.LINEAR, OmegaModel.CUBIC: kn.CUBIC}[o]
    fr = kn.BODY if frame == "body" else kn.WORLD
    sv = {Solver.EXP: kn.EXP, Solver.RK4: kn.RK4, Solver.FORWARD: kn.FORWARD}[s]
    bias_arr = np.zeros(3) if b is None else np.ascontiguousarray(b)
    screen = _screen(gimbal_margin_deg)
    runs_buf = np.empty((_MAX_RUNS, 2), dtype=np.int64)
    norm_error: FloatArray | None = None
    orth_error: FloatArray | None = None
    det_error: FloatArray | None = None
    euler: FloatArray | None = None
    floored: NDArray[np.uint8] | None = None
    # The kernels check the stream, subtract the bias and screen for gimbal lock in their one pass.
    quat = np.empty((n, 4))
    if m is Method.QUAT:
        norm_error = np.empty(n)
        if s is Solver.EXP:
            args: tuple[Any, ...] = (t_ns, w, bias_arr, q0, model, fr, every, screen)
            rate, bad, n_runs = _run_kernel(kn.quat_exp_run, n, args, (quat, norm_error), runs_buf)
        else:
            args = (t_ns, w, bias_arr, q0, model, fr, every, sv, screen)
            rate, bad, n_runs = _run_kernel(kn.quat_ode_run, n, args, (quat, norm_error), runs_buf)
    elif m is Method.MATRIX:
        orth_error = np.empty(n)
        det_error = np.empty(n)
        args = (t_ns, w, bias_arr, q0, model, fr, every, sv, screen)
        rate, bad, n_runs = _run_kernel(kn.matrix_integrate_run, n, args, (quat, orth_error, det_error), runs_buf)
    else:
        euler = np.empty((n, 3))
        floored = np.empty(n, dtype=np.uint8)
        e0 = np.ascontiguousarray(so3.quat_to_euler_zyx(q0))
        args = (t_ns, w, bias_arr, e0, model, fr, sv, screen)
        rate, bad, n_runs = _run_kernel(kn.euler_integrate_run, n, args, (euler, quat, floored), runs_buf)
    if bad >= 0:
        check_stream(t_ns, w, stream.source)  # names the first offending sample, as before integration
        raise TimingError(f"{stream.source}: expected increasing timestamps and finite rates, not so at sample {bad}")

    screened = _screened_samples(n_runs, runs_buf, quat, gimbal_margin_deg)
    events = (
        _flag_euler_output(quat, t_ns, gimbal_margin_deg, m, screened)
        if euler is None or floored is None
        else _euler_events(euler, t_ns, gimbal_margin_deg, floored, screened)
    )

    return Trajectory(
        t_ns=stream.t_ns,
        quat_wxyz=quat,
        method=m.value,
        solver=s.value,
        omega_model=o.value,
        omega_frame=frame,
        renormalize=str(renormalize),
        norm_error=norm_error,
        orthogonality_error=orth_error,
        det_error=det_error,
        euler_rpy_rad=euler,
        events=tuple(events),
        samples_per_s=rate,
    )


__all__ = [
    "DEFAULT_METHOD",
    "DEFAULT_OMEGA",
    "DEFAULT_SOLVER",
    "VALID_COMBINATIONS",
    "Method",
    "OmegaModel",
    "Solver",
    "check_stream",
    "default_solver",
    "departure_after_events",
    "gimbal_intervals",
    "integrate",
    "parse_renormalize",
]
