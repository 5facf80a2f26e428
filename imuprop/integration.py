"""Orientation propagation: the public entry point :func:`integrate`.

Three formulations of the same kinematics (conventions in ``docs/design.md``, maths in ``docs/kinematics.md``):

* ``quat``: q̇ = ½ q ⊗ (0, ω_b) = ½ (0, ω_i) ⊗ q;
* ``matrix``: Ṙ = R·S(ω_b) = S(ω_i)·R;
* ``euler``: ZYX (roll, pitch, yaw) rates ė = E_b(e)·ω_b = E_i(e)·ω_i.

Each is stepped by a solver (``exp``, ``rk4``, ``forward``) under an assumption on
how ω varies between samples (``zoh``, ``linear``, ``cubic``). The sequential
loops live in :mod:`imuprop.kernels` (numba), driven block by block by
:mod:`imuprop.propagate`; they are imported on the first integration only, so
importing :mod:`imuprop` stays fast.
"""

from __future__ import annotations

import subprocess
import sys
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from imuprop import gimbal, propagate, so3
from imuprop.errors import ConfigError, TimingError
from imuprop.model import Event, GyroStream, Trajectory
from imuprop.options import (
    DEFAULT_GIMBAL_MARGIN_DEG,
    DEFAULT_INCREMENT,
    DEFAULT_METHOD,
    DEFAULT_OMEGA,
    DEFAULT_RENORMALIZE,
    DEFAULT_SOLVER,
    INCREMENT_MODELS,
    BiasMode,
    Method,
    OmegaFrame,
    OmegaModel,
    Solver,
    check_gimbal_margin,
    choice,
    combination_error,
    parse_bias,
    parse_initial,
    parse_renormalize,
)

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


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


def _bias(bias: str | ArrayLike | None) -> FloatArray | None:
    if bias is None:
        return None
    choice_ = parse_bias(bias)
    if isinstance(choice_, BiasMode):
        if choice_ is BiasMode.NONE:
            return None
        raise ConfigError(
            f"bias {choice_.value!r}: estimating a bias needs the whole stream and a reference or still intervals; "
            f"use imuprop.compare(..., bias={choice_.value!r}) or give X,Y,Z in rad/s",
            param="bias",
        )
    return choice_


def _check_input_kind(stream: GyroStream, o: OmegaModel) -> None:
    """Refuse a rate model on a stream of increments and an increment model on a stream of rates."""
    if stream.dtheta_b is not None and o not in INCREMENT_MODELS:
        raise ConfigError(
            f"omega '{o}': {stream.source} holds rotation increments (delta angles), not rates; "
            "expected omega='coning' or omega='delta'",
            param="omega",
        )
    if stream.dtheta_b is None and o in INCREMENT_MODELS:
        raise ConfigError(
            f"omega '{o}' combines rotation increments, but {stream.source} holds rates; "
            "expected omega='zoh', omega='linear' or omega='cubic'",
            param="omega",
        )


def _parse_run(method: str, solver: str, omega: str, omega_frame: str) -> tuple[Method, Solver, OmegaModel, str]:
    """The run's method, solver, ω model and frame, or the ConfigError saying what is wrong."""
    m = choice(Method, method, "method")
    s = choice(Solver, solver, "solver")
    o = choice(OmegaModel, omega, "omega")
    frame = choice(OmegaFrame, omega_frame, "omega_frame")
    why = combination_error(m, s, o)
    if why is not None:  # each reason is the solver's with this method and ω model
        raise ConfigError(why if why.startswith("solver") else f"solver {s.value!r}: {why}", param="solver")
    return m, s, o, frame.value


def _run_method(
    m: Method,
    s: Solver,
    o: OmegaModel,
    frame: str,
    *,
    t_ns: IntArray,
    w: FloatArray,
    bias_arr: FloatArray,
    q0: FloatArray,
    every: int,
    margin_deg: float,
    progress: bool,
) -> propagate.Output:
    """Run the combination's kernels over the whole stream (:mod:`imuprop.propagate`).

    The kernels check the stream, subtract the bias and screen for gimbal lock as they go.
    """
    p = propagate.plan(m, s, o)
    e0 = np.ascontiguousarray(so3.quat_to_euler_zyx(q0)) if m is Method.EULER else np.zeros(3)
    screen = gimbal.screen_threshold(margin_deg)
    x = propagate.Inputs(t_ns, w, bias_arr, q0, e0, 0 if frame == OmegaFrame.BODY else 1, every, screen)
    out = propagate.allocate(p, t_ns.size, gimbal.MAX_SCREENED_RUNS)
    return propagate.run(p, x, out, label=f"{m.value}/{s.value}/{o.value}", progress=progress)


def _gimbal_events(out: propagate.Output, t_ns: IntArray, margin_deg: float, m: Method) -> list[Event]:
    """The run's ``gimbal_lock`` events, from the samples the kernel's screen passed."""
    screened = gimbal.screened_samples(out.n_runs, out.runs, out.quat, margin_deg)
    if out.euler is None or out.floored is None:
        return gimbal.flag_euler_output(out.quat, t_ns, margin_deg, m, screened)
    return gimbal.euler_events(out.euler, t_ns, margin_deg, out.floored, screened)


def integrate(
    stream: GyroStream,
    *,
    method: str = DEFAULT_METHOD,
    solver: str = DEFAULT_SOLVER,
    omega: str | None = None,
    omega_frame: str = OmegaFrame.BODY,
    bias: str | ArrayLike | None = None,
    initial: str | ArrayLike | None = None,
    renormalize: str | int = DEFAULT_RENORMALIZE,
    gimbal_margin_deg: float = DEFAULT_GIMBAL_MARGIN_DEG,
    progress: bool = False,
) -> Trajectory:
    """Integrate ``stream.omega_b`` (or its rotation increments ``dtheta_b``) to orientation.

    Args:
        stream: ``t_ns`` strictly increasing, ``omega_b`` finite rad/s ``(N, 3)``.
        method: ``quat``, ``matrix`` or ``euler``.
        solver: ``exp`` (not with ``euler``), ``rk4`` or ``forward`` (``zoh`` only).
        omega: ``zoh``, ``linear`` or ``cubic`` (``None``: cubic) for rates; ``delta`` or ``coning``
            (``None``: coning) for rotation increments, ``stream.dtheta_b`` (:mod:`imuprop.kernels.omega`).
        omega_frame: ``body`` (ω_b, the default) or ``world`` (the array holds ω_i).
        bias: ``(3,)`` rad/s (or ``"X,Y,Z"`` text) subtracted from every rate, or
            ``None``/``"none"``; estimated biases (``static``, ``fit``) need
            :func:`imuprop.compare`, which sees the whole stream.
        initial: ``(4,)`` wxyz initial orientation q_ib(t_0), ``"ROLL,PITCH,YAW"`` in
            degrees or ``"identity"``; ``None`` is identity.
        renormalize: ``every``, ``never`` or N (every N-th step) for the quaternion
            norm / matrix orthonormality; no effect on ``euler``.
        gimbal_margin_deg: |cos pitch| < sin(margin) is reported as gimbal lock.
        progress: on a terminal, a line before compiling and a bar when the run lasts.

    Returns:
        The trajectory at every sample of the stream, numerical-drift arrays,
        Euler state (``euler`` method) and ``gimbal_lock`` events.

    Raises:
        ConfigError: an unknown name or an invalid combination.
        TimingError: timestamps not strictly increasing, or non-finite rates.
    """
    if omega is None:
        omega = DEFAULT_INCREMENT if stream.dtheta_b is not None else DEFAULT_OMEGA
    m, s, o, frame = _parse_run(method, solver, omega, omega_frame)
    every = parse_renormalize(renormalize)
    check_gimbal_margin(gimbal_margin_deg)
    q0 = np.array([1.0, 0.0, 0.0, 0.0]) if initial is None else parse_initial(initial)
    b = _bias(bias)
    t_ns = np.ascontiguousarray(stream.t_ns, dtype=np.int64)
    w = np.ascontiguousarray(stream.omega_b, dtype=np.float64)
    if t_ns.size < 2:
        check_stream(t_ns, w, stream.source)
    bias_arr = np.zeros(3) if b is None else np.ascontiguousarray(b)
    _check_input_kind(stream, o)
    if stream.dtheta_b is not None:  # the increments are what the ω kernels of delta and coning read
        w = np.ascontiguousarray(stream.dtheta_b, dtype=np.float64)
    out = _run_method(m, s, o, frame, t_ns=t_ns, w=w, bias_arr=bias_arr, q0=q0, every=every,
                      margin_deg=gimbal_margin_deg, progress=progress)  # fmt: skip
    if out.bad >= 0:
        check_stream(t_ns, w, stream.source)  # names the first offending sample, as before integration
        msg = f"{stream.source}: expected increasing timestamps and finite rates, not so at sample {out.bad}"
        raise TimingError(msg)
    return Trajectory(
        t_ns=stream.t_ns,
        quat_wxyz=out.quat,
        method=m.value,
        solver=s.value,
        omega_model=o.value,
        omega_frame=frame,
        renormalize=str(renormalize),
        norm_error=out.norm_error,
        orthogonality_error=out.orth_error,
        det_error=out.det_error,
        euler_rpy_rad=out.euler,
        events=tuple(_gimbal_events(out, t_ns, gimbal_margin_deg, m)),
        samples_per_s=out.rate,
    )


#: The step of the synthetic streams :func:`compile_runs` integrates (200 Hz).
_COMPILE_STEP_NS = 5_000_000
# The second process is imuprop's own (numba's probes skipped, its messages uncoloured).
_COMPILE_CHILD = (
    "import sys; from imuprop import propagate; propagate.own_process(); "
    "from imuprop.integration import compile_runs; compile_runs(sys.argv[1:])"
)


#: What starting the second process costs (python, numba and its registries), in kernels compiled.
_SECOND_PROCESS_KERNELS = 1


def compile_shares(
    labels: Sequence[str], n_intervals: int, renormalize: str | int, here_anyway: Sequence[str] = ()
) -> tuple[list[str], list[str]]:
    """The runs of ``labels`` (``method/solver/omega``) that need compiling, in two shares: (here, elsewhere).

    Runs that share a kernel to compile stay in one share, so no kernel is
    compiled twice; the groups go to the lighter share in turn, counting the
    kernels each compiles, with the second share's start counted as
    :data:`_SECOND_PROCESS_KERNELS`. ``here_anyway`` are runs this process
    integrates in any case before the others (a bias fit's): their kernels
    count on this side, and a run sharing one stays here; they are not in the
    shares unless they are in ``labels``. Both shares are empty when nothing
    needs compiling; the second is empty when the runs cannot be split and
    have no join worth its start (:func:`_joins_elsewhere`). A run of
    ``n_intervals`` long enough to be split needs its join, and comes back as
    ``method/solver/omega/split``, or without it and its join in the second
    share as ``method/solver/omega/join``.
    """
    from imuprop.kernels import is_cached

    every = parse_renormalize(renormalize)
    pinned = set(here_anyway)
    groups: list[tuple[list[str], set[int], bool]] = []  # runs, the ids of the kernels they compile, pinned here
    for label in dict.fromkeys([*here_anyway, *labels]):
        as_run, used = _run_kernels(label, n_intervals, every)
        todo = {id(k) for k in used if not is_cached(k)}
        if not todo:
            continue
        run = [as_run] if label in labels else []
        here = label in pinned
        for shared in [g for g in groups if g[1] & todo]:  # merge every group it shares a kernel with
            groups.remove(shared)
            run, todo, here = shared[0] + run, shared[1] | todo, shared[2] or here
        groups.append((run, todo, here))
    mine: list[str] = []
    elsewhere: list[str] = []
    loads = [0, _SECOND_PROCESS_KERNELS]
    for runs, kernels, here in sorted(groups, key=lambda g: (not g[2], -len(g[1]))):
        side = 0 if here or loads[0] <= loads[1] else 1
        (mine if side == 0 else elsewhere).extend(runs)
        loads[side] += len(kernels)
    if not elsewhere and not pinned:
        return _joins_elsewhere(mine, n_intervals, every)
    return mine, elsewhere


def _joins_elsewhere(mine: list[str], n_intervals: int, every: int) -> tuple[list[str], list[str]]:
    """``mine``, with its split runs' joins sent to the second process where there is more to compile here.

    A join is a kernel of its own (one or two) that compiles from no rows
    (:func:`imuprop.propagate.load_joins`): the second process compiles it
    (``method/solver/omega/join``) while this one compiles the runs, which it
    then integrates on a short stream, without their joins. Where the runs'
    other kernels are fewer than the joins and the second process's start, as
    counted for the shares, everything stays here.
    """
    from imuprop.kernels import is_cached

    others: set[int] = set()
    joins: dict[int, str] = {}
    for label in mine:
        m, s, o, *_ = label.split("/")
        p = propagate.plan(Method(m), Solver(s), OmegaModel(o))
        others |= {id(k) for k in p.kernels if not is_cached(k)}
        for k in p.joins(n_intervals, every):
            if not is_cached(k):
                joins.setdefault(id(k), f"{m}/{s}/{o}/join")
    if not joins or len(others) <= _SECOND_PROCESS_KERNELS + len(joins):
        return mine, []
    return [label.removesuffix("/split") for label in mine], list(dict.fromkeys(joins.values()))


def run_labels(labels: Sequence[str], n_intervals: int, renormalize: str | int) -> list[str]:
    """Each ``method/solver/omega`` of ``labels`` once, as :func:`compile_runs` takes it, for ``n_intervals``.

    ``/split`` is added to a run long enough to be cut in segments: it needs the join (or joins).
    """
    every = parse_renormalize(renormalize)
    return [_run_kernels(label, n_intervals, every)[0] for label in dict.fromkeys(labels)]


def _run_kernels(label: str, n_intervals: int, every: int) -> tuple[str, tuple[Any, ...]]:
    """A run ``method/solver/omega`` of ``n_intervals``: its label for :func:`compile_runs`, and the kernels it uses."""
    m, s, o = label.split("/")
    p = propagate.plan(Method(m), Solver(s), OmegaModel(o))
    joins = p.joins(n_intervals, every)  # a run long enough to split has one
    return label + ("/split" if joins else ""), p.kernels + joins


def compile_runs(labels: Sequence[str], *, progress: bool = False) -> None:
    """Compile (or load) the kernels of each ``method/solver/omega[/split]`` run, integrating a short stream.

    The stream is made as the pipeline makes its own (a :class:`GyroStream`,
    whose arrays are read-only), so the kernels get the argument types of a
    log's run; ``split`` makes it long enough for two segments, and the join (re-normalised every step,
    as a matrix run must be to split: :func:`imuprop.propagate.segments`). ``join`` compiles the
    join alone (:func:`imuprop.propagate.load_joins`).
    """
    for label in labels:
        m, s, o, *split = label.split("/")
        if split == ["join"]:  # the join alone (compile_shares)
            p = propagate.plan(Method(m), Solver(s), OmegaModel(o))
            propagate.load_joins(p, frame=0, every=1, screen=2.0)  # body rates; the types are what count
            continue
        n = 2 * propagate.SEGMENT_BLOCKS * propagate.BLOCK + 1 if split else 8
        t_ns = np.arange(n, dtype=np.int64) * _COMPILE_STEP_NS
        samples = np.full((n, 3), 1e-3)
        increments = OmegaModel(o) in INCREMENT_MODELS
        stream = GyroStream(t_ns, samples, "compile", "sim", dtheta_b=samples if increments else None)
        integrate(stream, method=m, solver=s, omega=o, bias=np.zeros(3), initial=np.array([1.0, 0, 0, 0]),
                  progress=progress)  # fmt: skip


def start_compile(labels: Sequence[str]) -> subprocess.Popen[bytes] | None:
    """A second process running :func:`compile_runs` over ``labels``; ``None`` where it cannot start.

    It fills numba's cache (the ``NUMBA_CACHE_DIR`` of this process, if set)
    and says nothing; if it fails, the runs compile here as usual.
    """
    try:
        return subprocess.Popen(
            [sys.executable, "-c", _COMPILE_CHILD, *labels],
            stdin=subprocess.DEVNULL,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
    except OSError:
        return None


__all__ = ["check_stream", "compile_runs", "compile_shares", "integrate", "run_labels", "start_compile"]
