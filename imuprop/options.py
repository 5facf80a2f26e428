"""Every choice imuprop offers, defined once: enums, their defaults and their parsers.

The library's functions and the command line (``click.Choice`` built from
these enums) share them, so a default or a spelling cannot drift apart. Text
is parsed here, case-insensitively; an unknown value is a
:class:`~imuprop.errors.ConfigError` naming the parameter (``method``,
``on_gap``) and the values it accepts. numpy is imported only by the parsers
that need it, so the command line can build its options without it.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, fields
from decimal import ROUND_HALF_UP, Context, Decimal, InvalidOperation
from enum import StrEnum
from typing import TYPE_CHECKING, Any, TypeVar

from imuprop.errors import ConfigError

if TYPE_CHECKING:
    import numpy as np
    from numpy.typing import ArrayLike, NDArray

    FloatArray = NDArray[np.float64]

E = TypeVar("E", bound=StrEnum)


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
    """How ω is assumed to vary between samples, or how a stream's rotation increments are combined.

    ``zoh``, ``linear`` and ``cubic`` are for rate streams. ``delta`` and
    ``coning`` are for streams of rotation increments (delta angles, integrated
    by the sensor): ``delta`` takes each increment's exponential as it is,
    ``coning`` adds the two-sample coning correction (``docs/kinematics.md``).
    """

    ZOH = "zoh"
    LINEAR = "linear"
    CUBIC = "cubic"
    DELTA = "delta"
    CONING = "coning"


INCREMENT_MODELS = frozenset({OmegaModel.DELTA, OmegaModel.CONING})
"""The ω models of streams of rotation increments; the others are for rates."""


class OmegaFrame(StrEnum):
    """The frame the logged rates are resolved in."""

    BODY = "body"
    WORLD = "world"


class BiasMode(StrEnum):
    """How the gyro bias is found (a given ``X,Y,Z`` vector is the fourth way, ``given``)."""

    NONE = "none"
    STATIC = "static"
    FIT = "fit"


class AlignMode(StrEnum):
    """Where the runs start: at the reference (``initial``), from ``initial`` (``none``), or chosen (``auto``)."""

    AUTO = "auto"
    INITIAL = "initial"
    NONE = "none"


class TimeSource(StrEnum):
    """Which clock of a bag or MCAP log stamps the samples."""

    HEADER = "header"
    LOG = "log"


class OnBackwards(StrEnum):
    """Repair of timestamps that step back (see :class:`TimingPolicy`)."""

    AUTO = "auto"
    SORT = "sort"
    DROP = "drop"
    ERROR = "error"


class OnDuplicate(StrEnum):
    """Repair of samples sharing a timestamp."""

    DROP = "drop"
    AVERAGE = "average"
    ERROR = "error"


class OnNonfinite(StrEnum):
    """Repair of rows with NaN or inf rates."""

    DROP = "drop"
    ERROR = "error"


class OnGap(StrEnum):
    """What integration does across a gap."""

    BRIDGE = "bridge"
    SPLIT = "split"
    ERROR = "error"


class FitModel(StrEnum):
    """Calibration model fitted with ``bias='fit'``: ω = M⁻¹·(ω_m − b)."""

    BIAS = "bias"
    BIAS_SCALE = "bias+scale"
    FULL = "full"


DEFAULT_METHOD = Method.QUAT
DEFAULT_SOLVER = Solver.EXP
DEFAULT_OMEGA = OmegaModel.CUBIC
DEFAULT_INCREMENT = OmegaModel.CONING
DEFAULT_GIMBAL_MARGIN_DEG = 1.0
DEFAULT_RENORMALIZE = "every"


def choice(enum: type[E], value: object, param: str) -> E:
    """``value`` as a member of ``enum`` (text is stripped and lower-cased).

    Raises:
        ConfigError: not one of the enum's values; the message starts with ``param``.
    """
    if isinstance(value, enum):
        return value
    try:
        return enum(str(value).strip().lower())
    except ValueError:
        allowed = ", ".join(e.value for e in enum)
        raise ConfigError(f"{param} {value}: expected one of {allowed}", param=param) from None


def default_solver(method: str) -> Solver:
    """The default solver of a method: ``exp`` where it exists, ``rk4`` for ``euler``."""
    return Solver.RK4 if choice(Method, method, "method") is Method.EULER else DEFAULT_SOLVER


def default_omega(solver: str) -> OmegaModel:
    """The ω model a solver gets when none is named.

    :data:`DEFAULT_OMEGA` (cubic), except ``zoh`` for ``forward``: forward Euler
    reads ω only at each interval's start, where every ω model agrees, so the
    integrator accepts only ``zoh`` with it.
    """
    return OmegaModel.ZOH if choice(Solver, solver, "solver") is Solver.FORWARD else DEFAULT_OMEGA


def combination_error(method: Method, solver: Solver, omega: OmegaModel) -> str | None:
    """Why (method, solver, ω model) cannot be integrated, or ``None`` when it can."""
    if omega in INCREMENT_MODELS and (method is Method.EULER or solver is not Solver.EXP):
        return (
            f"rotation increments (omega '{omega}') are integrated by each increment's exponential: expected "
            "solver='exp' with method='quat' or method='matrix' (the Euler-rate ODE and the Runge-Kutta and "
            "forward steps need rates, not increments)"
        )
    if method is Method.EULER and solver is Solver.EXP:
        return "solver 'exp' is undefined for method='euler' (Euler angles have no exponential map); use rk4 or forward"
    if solver is Solver.FORWARD and omega is not OmegaModel.ZOH:
        # Forward Euler evaluates ω only at t_k: every ω model would give the same run.
        return (
            f"solver 'forward' evaluates ω only at each interval's start, so omega '{omega}' would change nothing; "
            "use omega='zoh'"
        )
    return None


VALID_COMBINATIONS: tuple[tuple[str, str, str], ...] = tuple(
    (m.value, s.value, o.value)
    for m in Method
    for s in Solver
    for o in OmegaModel
    if o not in INCREMENT_MODELS and combination_error(m, s, o) is None
)
"""Every (method, solver, ω model) that the integrator accepts for a rate stream."""

INCREMENT_COMBINATIONS: tuple[tuple[str, str, str], ...] = tuple(
    (m.value, Solver.EXP.value, o.value) for m in (Method.QUAT, Method.MATRIX) for o in sorted(INCREMENT_MODELS)
)
"""Every (method, solver, ω model) that the integrator accepts for a stream of rotation increments."""


@dataclass(frozen=True)
class RunSpec:
    """One (method, solver, ω model) combination to run.

    ``omega_given`` is false when the ω model was left out and took the
    solver's default for rates: a stream of rotation increments then takes
    its own default instead (:func:`for_increments`). It does not count in
    comparisons.
    """

    method: str
    solver: str
    omega: str
    omega_given: bool = field(default=True, compare=False, repr=False)

    @property
    def label(self) -> str:
        """``method/solver/omega``."""
        return f"{self.method}/{self.solver}/{self.omega}"

    @classmethod
    def parse(cls, text: str) -> RunSpec:
        """Parse ``method/solver/omega`` (e.g. ``quat/exp/cubic``).

        ``method`` or ``method/solver`` alone take the defaults for what is
        left out (:meth:`with_defaults`): ``quat/forward`` is ``quat/forward/zoh``.
        """
        parts = [p.strip().lower() for p in text.strip().split("/")]
        if not 1 <= len(parts) <= 3 or not all(parts):
            raise ConfigError(f"runs {text!r}: expected METHOD/SOLVER/OMEGA such as quat/exp/cubic", param="runs")
        kinds: tuple[tuple[str, type[StrEnum]], ...] = (("method", Method), ("solver", Solver), ("omega", OmegaModel))
        for (what, enum), part in zip(kinds[: len(parts)], parts, strict=True):
            allowed = [e.value for e in enum]
            if part not in allowed:
                raise ConfigError(
                    f"runs {text!r}: unknown {what} {part!r}; expected one of {', '.join(allowed)}", param="runs"
                )
        return cls.with_defaults(*parts)

    @classmethod
    def with_defaults(cls, method: str | None = None, solver: str | None = None, omega: str | None = None) -> RunSpec:
        """The run that ``method``, ``solver`` and ``omega`` name, defaults for those not given.

        The method defaults to :data:`DEFAULT_METHOD`, the solver to the
        method's (:func:`default_solver`), the ω model to :func:`default_omega`
        of the solver.
        """
        m = method or DEFAULT_METHOD.value
        s = solver or default_solver(m).value
        return cls(m, s, omega or default_omega(s).value, omega_given=bool(omega))


DEFAULT_RUN = RunSpec.with_defaults()
"""What ``imuprop integrate`` runs unless told otherwise."""

DEFAULT_RUNS: tuple[RunSpec, ...] = tuple(RunSpec.with_defaults(m.value) for m in Method)
"""What ``imuprop compare`` runs unless ``runs`` says otherwise: every method, its default solver and ω model."""


def parse_runs(text: str) -> tuple[RunSpec, ...]:
    """Read a runs list: comma-separated specs (see :meth:`RunSpec.parse`), ``default`` or ``all``.

    ``all`` is every valid (method, solver, ω model) combination.
    """
    out: list[RunSpec] = []
    for item in (p.strip() for p in text.split(",")):
        if item == "default":
            out.extend(DEFAULT_RUNS)
        elif item == "all":
            out.extend(RunSpec(*c) for c in VALID_COMBINATIONS)
        elif item:
            out.append(RunSpec.parse(item))
    if not out:
        raise ConfigError(f"runs {text!r}: expected METHOD[/SOLVER[/OMEGA]],... or default or all", param="runs")
    return tuple(dict.fromkeys(out))


def run_specs(runs: RunSpec | str | Sequence[RunSpec | str]) -> tuple[RunSpec, ...]:
    """Runs given as specs, ``method[/solver[/omega]]`` strings, or runs-list text (:func:`parse_runs`)."""
    if isinstance(runs, RunSpec):
        return (runs,)
    if isinstance(runs, str):
        return parse_runs(runs)
    items = list(runs) if isinstance(runs, Sequence) else None
    if items is None or not all(isinstance(r, RunSpec | str) for r in items):
        raise ConfigError(f"runs {runs!r}: expected run specs or METHOD[/SOLVER[/OMEGA]] text", param="runs")
    specs = tuple(RunSpec.parse(r) if isinstance(r, str) else r for r in items)
    if not specs:
        raise ConfigError("runs: expected at least one run", param="runs")
    return specs


def for_increments(specs: Sequence[RunSpec]) -> tuple[RunSpec, ...]:
    """The runs ``specs`` name, for a stream of rotation increments.

    Rates cannot be interpolated where the log holds increments, so a run
    whose ω model was left out (``quat``, ``matrix/exp``; see
    :attr:`RunSpec.omega_given`) takes :data:`DEFAULT_INCREMENT`, the default
    runs are the quaternion and matrix methods with it, and ``all`` is
    :data:`INCREMENT_COMBINATIONS`.

    Raises:
        ConfigError: a run that needs rates (the Euler method, ``rk4``,
            ``forward``, or an ω model of rates named, such as ``quat/exp/cubic``).
    """
    if tuple(specs) == DEFAULT_RUNS and not any(s.omega_given for s in specs):
        return tuple(RunSpec(m.value, Solver.EXP.value, DEFAULT_INCREMENT.value) for m in (Method.QUAT, Method.MATRIX))
    if {(s.method, s.solver, s.omega) for s in specs} == set(VALID_COMBINATIONS):
        return tuple(RunSpec(*c) for c in INCREMENT_COMBINATIONS)
    out = []
    for given in specs:
        spec = given
        if spec.omega not in INCREMENT_MODELS and not spec.omega_given:
            spec = RunSpec(spec.method, spec.solver, DEFAULT_INCREMENT.value)
        if spec.omega not in INCREMENT_MODELS:
            why: str | None = (
                f"the stream holds rotation increments (delta angles), not rates: omega '{spec.omega}' of run "
                f"{spec.label} has no rates to model; expected omega='coning' or omega='delta'"
            )
        else:
            m, s = choice(Method, spec.method, "method"), choice(Solver, spec.solver, "solver")
            why = combination_error(m, s, OmegaModel(spec.omega))
        if why is not None:
            named = given.label if spec.omega == given.omega else f"{given.method}/{given.solver}"
            raise ConfigError(f"runs {named}: {why}", param="runs")
        out.append(spec)
    return tuple(dict.fromkeys(out))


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
        raise ConfigError(f"renormalize {value!r}: expected every, never or a positive integer N", param="renormalize")
    # Beyond any log's length N means never; capping keeps it an int64 for the kernels.
    return min(every, 2**62)


def check_gimbal_margin(margin_deg: float) -> float:
    """``margin_deg`` as a float when it is a number in (0, 90) degrees, else ConfigError."""
    return check_number(margin_deg, "gimbal_margin_deg", "degrees in (0, 90)", within=(0.0, 90.0))


IMPLAUSIBLE_RATE_RAD_S = 1.0e4
"""No gyro measures 10⁴ rad/s (573 000 deg/s): the largest MEMS full scales are 4000 deg/s = 70 rad/s.

The bound stays far above them even for deg/s numbers read as rad/s (which the
units check reports), so only corrupted values cross it.
"""


def float_vector(value: object, param: str, expected: str) -> FloatArray:
    """``value`` as a flat float64 array, or the ConfigError ``{param}: expected {expected}, found …``.

    For what a library caller may pass where numbers are meant (a dict, bytes, an object).
    """
    import numpy as np

    try:
        out: FloatArray = np.asarray(value, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError):
        raise ConfigError(f"{param}: expected {expected}, found {value!r}", param=param) from None
    return out


def check_number(
    value: object, param: str, expected: str, within: tuple[float, float] = (-math.inf, math.inf)
) -> float:
    """``value`` as a float when it is a real number (not a bool) inside the open interval ``within``.

    Raises:
        ConfigError: ``{param} {value!r}: expected {expected}`` (NaN is outside every interval).
    """
    import numbers

    number = float(value) if isinstance(value, numbers.Real) and not isinstance(value, bool) else math.nan
    if within[0] < number < within[1]:
        return number
    raise ConfigError(f"{param} {value!r}: expected {expected}", param=param)


def parse_bias(value: str | ArrayLike) -> BiasMode | FloatArray:
    """Read a bias choice: ``none``, ``static``, ``fit``, ``"X,Y,Z"`` or a ``(3,)`` vector, in rad/s.

    Returns:
        The mode, or the given bias as a ``(3,)`` float64 array.

    Raises:
        ConfigError: anything else (a wrong count, non-finite or non-numeric
            values, or a value beyond ±10⁴ rad/s, which no gyro measures).
    """
    import numpy as np

    if isinstance(value, str):
        name = value.strip().lower()
        if name in tuple(BiasMode):
            return BiasMode(name)
        try:
            vec = np.array([float(p) for p in name.split(",")], dtype=np.float64)
        except ValueError:
            vec = np.zeros(0)
        if vec.shape != (3,) or not np.all(np.isfinite(vec)):
            raise ConfigError(f"bias {value}: expected none, static, fit or X,Y,Z in rad/s", param="bias")
        return _rate_in_range(vec, f" {value}")
    vec = float_vector(value, "bias", "none, static, fit or 3 values in rad/s")
    if vec.shape != (3,) or not np.all(np.isfinite(vec)):
        raise ConfigError(f"bias: expected 3 finite values in rad/s, found {vec.tolist()}", param="bias")
    return _rate_in_range(vec, "")


def _rate_in_range(vec: FloatArray, given: str) -> FloatArray:
    """The bias ``vec`` when every entry is within the rates a gyro can measure (±10⁴ rad/s), else ConfigError.

    ``given`` follows the parameter's name in the message (the text the bias was given as).
    """
    import numpy as np

    if np.any(np.abs(vec) > IMPLAUSIBLE_RATE_RAD_S):
        raise ConfigError(
            f"bias{given}: expected each value within ±{IMPLAUSIBLE_RATE_RAD_S:g} rad/s, found {vec.tolist()}",
            param="bias",
        )
    return vec


MAX_INITIAL_DEG = 360_000.0
"""Largest |angle| ``initial`` accepts, in degrees (a thousand turns)."""


def parse_initial(initial: str | ArrayLike) -> FloatArray:
    """The orientation at the first sample when no reference aligns the runs, wxyz ``(4,)``.

    ``initial`` is text (``identity``, ``auto`` — identity here —,
    ``"ROLL,PITCH,YAW"`` in degrees, ZYX) or a wxyz quaternion (normalised).

    Raises:
        ConfigError: ``reference`` (there is none to start from), or anything else.
    """
    import numpy as np

    from imuprop import so3

    if isinstance(initial, str):
        name = initial.strip().lower()
        if name in ("identity", "auto"):
            return np.array([1.0, 0.0, 0.0, 0.0])
        if name == "reference":
            raise ConfigError(
                "initial 'reference': expected a reference overlapping the log, found none", param="initial"
            )
        try:
            rpy = np.asarray(so3.parse_rpy_deg(initial), dtype=np.float64)
        except ValueError as exc:
            raise ConfigError(f"initial: {exc} (or identity|reference)", param="initial") from None
        # Beyond a thousand turns an angle has lost its degrees to rounding (1e300° is no angle at all).
        rpy_deg = np.degrees(rpy)
        if not np.all(np.isfinite(rpy)) or np.any(np.abs(rpy_deg) > MAX_INITIAL_DEG):
            raise ConfigError(
                f"initial {initial}: expected angles within ±{MAX_INITIAL_DEG:g}° (roll, pitch, yaw), "
                f"found {', '.join(f'{v:g}' for v in rpy_deg)}",
                param="initial",
            )
        return so3.euler_zyx_to_quat(rpy)
    q = float_vector(initial, "initial", "a finite non-zero (w, x, y, z) quaternion, ROLL,PITCH,YAW or identity")
    if q.shape != (4,) or not np.all(np.isfinite(q)) or np.linalg.norm(q) == 0.0:
        raise ConfigError(
            f"initial: expected a finite non-zero (w, x, y, z) quaternion, found {q.tolist()}", param="initial"
        )
    out: FloatArray = np.ascontiguousarray(q / np.linalg.norm(q))
    return out


# The int64 range, without numpy.
_INT64_MIN, _INT64_MAX = -(2**63), 2**63 - 1
#: A decimal number as text: one sign at most, ASCII digits, an exponent of at most four digits.
_DECIMAL = re.compile(r"[+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d{1,4})?", re.ASCII)


def parse_time_offset_ns(text: str) -> int:
    """Read a time offset given in decimal seconds, exactly to int64 nanoseconds.

    The text is parsed as a decimal (never through float seconds, which would
    lose nanoseconds beyond ~10⁷ s); digits beyond a nanosecond round half away
    from zero. Exponent notation (``1.5e-3``) is accepted.

    Raises:
        ConfigError: not a finite number, or outside the int64 nanosecond range
            (the message names ``time_offset``).
    """
    stripped = str(text).strip()
    try:
        value = Decimal(stripped) if len(stripped) <= 64 and _DECIMAL.fullmatch(stripped) else Decimal("NaN")
    except InvalidOperation:
        value = Decimal("NaN")
    if not value.is_finite():
        raise ConfigError(f"time_offset {text}: expected a finite number of seconds such as -0.25", param="time_offset")
    # More than 10¹¹ s (a few thousand years) can only overflow; checked before scaling the exponent.
    ns = 0 if value.is_zero() else None
    if ns is None and value.adjusted() <= 11:
        ctx = Context(prec=len(value.as_tuple().digits) + 12, rounding=ROUND_HALF_UP)
        ns = int(value.scaleb(9, context=ctx).to_integral_value(context=ctx))
    if ns is None or not _INT64_MIN <= ns <= _INT64_MAX:
        raise ConfigError(
            f"time_offset {text}: expected seconds within ±{_INT64_MAX / 1e9:.4g} (the int64 nanosecond range)",
            param="time_offset",
        )
    return ns


DEFAULT_MAX_TIME_OFFSET_S = 0.5
"""``time_offset='auto'`` searches ±this many seconds."""


def max_time_offset_ns(seconds: float) -> int:
    """The ``auto`` time offset's search bound, ``seconds`` s, as int64 ns.

    Raises:
        ConfigError: not a positive finite number within the int64 nanosecond range
            (the message names ``max_time_offset``).
    """
    ns = round(seconds * 1e9) if 0 < seconds <= _INT64_MAX / 1e9 else 0  # NaN too
    if not 0 < ns <= _INT64_MAX:
        raise ConfigError(
            f"max_time_offset {seconds:g}: expected seconds from 1e-09 to {_INT64_MAX / 1e9:.4g}"
            " (a nanosecond at least, within the int64 nanosecond range)",
            param="max_time_offset",
        )
    return ns


def parse_frame_rotation(value: str | ArrayLike | None) -> str | FloatArray | None:
    """``None``, ``auto``, or q_bs ``(4,)`` from ``"ROLL,PITCH,YAW"`` degrees (ZYX) or a wxyz quaternion.

    Raises:
        ConfigError: anything else (the message names ``frame_rotation``).
    """
    import numpy as np

    from imuprop import so3

    if value is None:
        return None
    if isinstance(value, str):
        text = value.strip().lower()
        if text in ("", "none"):
            return None
        if text == "auto":
            return "auto"
        try:
            return so3.euler_zyx_to_quat(so3.parse_rpy_deg(text))
        except ValueError:
            raise ConfigError(
                f"frame_rotation {value}: expected auto or ROLL,PITCH,YAW in degrees", param="frame_rotation"
            ) from None
    q = float_vector(value, "frame_rotation", "auto, ROLL,PITCH,YAW degrees or a wxyz quaternion")
    if q.shape == (3,) and np.all(np.isfinite(q)):
        return so3.euler_zyx_to_quat(np.radians(q))
    if q.shape != (4,) or not np.all(np.isfinite(q)) or not np.linalg.norm(q) > 0:
        raise ConfigError(
            f"frame_rotation: expected auto, ROLL,PITCH,YAW degrees or a wxyz quaternion, found {value!r}",
            param="frame_rotation",
        )
    return so3.quat_normalize(q)


def check_time_offset_ns(time_offset_ns: object) -> int:
    """``time_offset_ns`` as an int when it is an integer in the int64 range, else ConfigError."""
    import numpy as np

    if isinstance(time_offset_ns, bool) or not isinstance(time_offset_ns, (int, np.integer)):
        raise ConfigError(
            f"time_offset_ns: expected an integer number of nanoseconds, found {time_offset_ns!r} "
            "(parse_time_offset_ns reads seconds from text)",
            param="time_offset_ns",
        )
    off = int(time_offset_ns)
    if not _INT64_MIN <= off <= _INT64_MAX:
        raise ConfigError(f"time_offset_ns: expected a value in the int64 range, found {off}", param="time_offset_ns")
    return off


@dataclass(frozen=True)
class TimingPolicy:
    """How anomalies of the timestamps and rates are repaired.

    The field names are the command line's option names (``on_gap`` is
    ``--on-gap``), and each field's ``metadata["help"]`` its help text, so the
    policy is spelled out once.

    Attributes:
        gap_factor: an interval longer than this × the median interval is a gap.
        on_backwards: ``auto``, ``sort``, ``drop`` or ``error``. ``sort`` orders
            the samples by timestamp (stable). ``drop`` removes every sample
            earlier than one already seen. ``auto`` sorts only when the samples
            were recorded in order and only their stamps step back: the stream
            has a record clock (``alt_t_ns`` of a stream read with header
            stamps) that never decreases, and every backward step is shorter
            than ``gap_factor`` × the median interval (a longer step is a clock
            jump that sorting would interleave). Otherwise ``auto`` is ``error``.
        on_duplicate: ``drop`` (keep the first of each group of equal stamps),
            ``average`` (one sample with the mean rates) or ``error``.
        on_nonfinite: ``drop`` the rows or ``error``.
        on_gap: ``bridge`` (integrate across with the ω model; the interval is
            flagged; a gap over an hour is a clock jump and an error), ``split``
            (integrate each segment between gaps separately, re-initialised from
            the reference where there is one) or ``error``.
        full_scale_rad_s: the gyro's full scale, rad/s, when known: every
            sample at it is saturated. ``None``: the converter's last code
            when the values show one, else only a largest value held over
            consecutive samples (:func:`imuprop.quality.saturation_runs`).
    """

    gap_factor: float = field(default=5.0, metadata={"help": "A gap is dt above this × the median dt."})
    on_backwards: OnBackwards | str = field(
        default=OnBackwards.AUTO,
        metadata={
            "help": "Timestamps stepping back. auto: sort when the record time shows the samples arrived in order "
            "and no step back exceeds the gap threshold, else error."
        },
    )
    on_duplicate: OnDuplicate | str = field(
        default=OnDuplicate.DROP,
        metadata={"help": "Samples sharing a timestamp: keep the first (drop), average them, or error."},
    )
    on_nonfinite: OnNonfinite | str = field(default=OnNonfinite.DROP, metadata={"help": "Rows with NaN or inf rates."})
    on_gap: OnGap | str = field(
        default=OnGap.BRIDGE,
        metadata={
            "help": "bridge: integrate across with the ω model; split: restart each segment from the reference "
            "where there is one."
        },
    )

    full_scale_rad_s: float | None = field(
        default=None,
        metadata={
            "help": "The gyro's full scale, rad/s: samples at it are saturated. Default: the converter's last code "
            "when the values show one, else a largest value held over consecutive samples."
        },
    )

    def __post_init__(self) -> None:
        if not (isinstance(self.gap_factor, (int, float)) and math.isfinite(self.gap_factor) and self.gap_factor > 1):
            raise ConfigError(f"gap_factor {self.gap_factor}: expected a number > 1", param="gap_factor")
        fs = self.full_scale_rad_s
        if fs is not None and not (isinstance(fs, (int, float)) and math.isfinite(fs) and fs > 0):
            raise ConfigError(f"full_scale_rad_s {fs}: expected a number > 0 (rad/s)", param="full_scale_rad_s")
        for f in fields(self):
            if f.name in _POLICY_ENUMS:
                # Text becomes members here (the fields accept either), so the policy compares by identity later.
                object.__setattr__(self, f.name, choice(_POLICY_ENUMS[f.name], getattr(self, f.name), f.name))

    @classmethod
    def of(cls, policy: TimingPolicy | Mapping[str, Any] | None) -> TimingPolicy:
        """``policy`` itself, or the policy of its fields by name (:meth:`from_options`); else ConfigError."""
        if isinstance(policy, TimingPolicy):
            return policy
        if not (policy is None or isinstance(policy, Mapping)):
            raise ConfigError(f"policy {policy!r}: expected a TimingPolicy or its fields by name", param="policy")
        return cls.from_options(dict(policy or {}))

    @classmethod
    def from_options(cls, options: dict[str, Any] | None) -> TimingPolicy:
        """A policy from its fields by name; ``None`` values take the defaults; unknown names are refused."""
        given = {k: v for k, v in (options or {}).items() if v is not None}
        names = {f.name for f in fields(cls)}
        unknown = sorted(set(given) - names)
        if unknown:
            raise ConfigError(
                f"policy: unknown field(s) {', '.join(unknown)}; expected {', '.join(sorted(names))}", param="policy"
            )
        return cls(**given)


_POLICY_ENUMS: dict[str, type[StrEnum]] = {
    "on_backwards": OnBackwards,
    "on_duplicate": OnDuplicate,
    "on_nonfinite": OnNonfinite,
    "on_gap": OnGap,
}


__all__ = [
    "DEFAULT_GIMBAL_MARGIN_DEG",
    "DEFAULT_INCREMENT",
    "DEFAULT_METHOD",
    "DEFAULT_OMEGA",
    "DEFAULT_RENORMALIZE",
    "DEFAULT_RUN",
    "DEFAULT_RUNS",
    "DEFAULT_SOLVER",
    "IMPLAUSIBLE_RATE_RAD_S",
    "INCREMENT_COMBINATIONS",
    "INCREMENT_MODELS",
    "MAX_INITIAL_DEG",
    "VALID_COMBINATIONS",
    "AlignMode",
    "BiasMode",
    "Method",
    "OmegaFrame",
    "OmegaModel",
    "OnBackwards",
    "OnDuplicate",
    "OnGap",
    "OnNonfinite",
    "RunSpec",
    "Solver",
    "TimeSource",
    "TimingPolicy",
    "check_gimbal_margin",
    "check_time_offset_ns",
    "choice",
    "combination_error",
    "default_omega",
    "default_solver",
    "for_increments",
    "parse_bias",
    "parse_initial",
    "parse_renormalize",
    "parse_runs",
    "parse_time_offset_ns",
    "run_specs",
]
