"""What each event kind carries in ``Event.data``: one ``TypedDict`` per kind.

``Event.data`` stays a JSON-safe mapping at the report boundary (readers add
kinds of their own, such as ``units`` or ``rate``). Code that reads an event's
figures back does so through :func:`payload`, which checks the kind and returns
the typed view, so a misspelt key is a type error rather than a ``KeyError`` on
some user's log. Code that builds an event of these kinds builds its data with
the kind's constructor (``GapData(index=…, …)``). The keys are the report's
(``docs/design.md``, "Events").
"""

from collections.abc import Mapping
from typing import Any, Literal, NotRequired, Protocol, TypedDict, overload


class Common(TypedDict, total=False):
    """Keys any kind may carry: how many samples or messages, and what a repair did.

    Attributes:
        count: samples (or messages, steps, intervals) the event stands for.
        action: what a repair or the integrator did (``dropped``, ``sorted``,
            ``averaged``, ``bridged``, ``split``, ``kept``, or a sentence).
        samples_touched: samples the repair changed or removed.
    """

    count: int
    action: str
    samples_touched: int


class GapData(Common):
    """``gap``: no sample for longer than ``gap_factor`` median intervals.

    ``index`` is the raw index of the sample after the gap; ``dt_ns`` the
    interval (int64 ns), ``median_dt_ns`` the stream's median, ``factor`` their
    ratio and ``missing`` the samples a regular clock would have had.
    ``opened_by_repair`` marks a gap that dropping rows opened.
    """

    index: int
    dt_ns: int
    median_dt_ns: int
    factor: float
    missing: int
    opened_by_repair: NotRequired[bool]


class DuplicateData(Common):
    """``duplicate``: ``count + 1`` samples share one stamp; ``index`` is the first repeat."""

    index: int
    first_index: int
    values_equal: bool


class BackwardsData(Common):
    """``backwards``: sample ``index`` is earlier than ``previous_index``.

    ``step_ns`` is the first (negative) interval, ``back_ns`` how far the run of
    steps goes back below the last sample before it (int64 ns, positive).
    """

    index: int
    previous_index: int
    step_ns: int
    back_ns: int


class NonfiniteData(Common):
    """``nonfinite``: ``count`` rows from raw index ``index`` hold NaN or ±inf rates."""

    index: int


class ImplausibleData(Common):
    """``implausible``: finite rates beyond any gyro's range (rad/s)."""

    index: int
    max_abs_rad_s: float
    limit_rad_s: float


class SaturationData(Common):
    """``saturation``: axis ``axis`` (``x``/``y``/``z``) pinned at ``value_rad_s``, full scale ``level_rad_s``.

    ``full_scale_from`` says how the full scale is known: ``given``, ``codes``
    (the converter's last code) or ``held`` (the largest value, held over
    consecutive samples); see :func:`imuprop.quality.saturation_runs`.
    """

    index: int
    axis: str
    level_rad_s: float
    full_scale_from: str
    value_rad_s: float


class GimbalData(Common, total=False):
    """``gimbal_lock``: pitch within ``margin_deg`` of ±90° over samples ``index0..index1`` of a run.

    ``floored_steps`` counts Euler steps whose 1/cos(pitch) was floored; the
    departure figures (degrees, geodesic) are added by the comparison against
    the run named ``against``.
    """

    min_abs_cos_pitch: float
    t_min_ns: int
    samples: int
    index0: int
    index1: int
    margin_deg: float
    method: str
    floored_steps: int
    before_deg: float
    after_deg: float
    jump_deg: float
    max_after_deg: float
    end_deg: float
    against: str


class DamageData(Common, total=False):
    """``truncated`` / ``corrupt`` / ``listing`` / ``dropout``: damage in the file, on the record (log) clock.

    ``log_t0_ns``/``log_t1_ns`` are the record times affected (``None`` when
    not known); ``byte`` and ``resumed_at`` the byte offsets where the damage
    starts and reading resumed; ``line`` the text line of a cut CSV row;
    ``listed`` and ``read`` the messages a container's listing states and
    those found; ``duration_ms`` how long a logger that says so (PX4 ULog) lost data for.
    """

    log_t0_ns: int | None
    log_t1_ns: int | None
    byte: int
    resumed_at: int
    line: int
    topic: str
    recovered: int
    listed: int
    read: int
    duration_ms: int
    zero_bytes: int
    file_size: int


class SkippedData(Common, total=False):
    """``skipped``: records on connections or channels that nothing in the file defines.

    ``ids`` maps each such id (as text) to its records (``None`` when the file
    does not say); ``count`` is their sum when every id's is known.
    """

    log_t0_ns: int | None
    log_t1_ns: int | None
    ids: dict[str, int | None]


class _Carries(Protocol):
    @property
    def kind(self) -> str: ...
    @property
    def data(self) -> Mapping[str, Any]: ...


@overload
def payload(event: _Carries, kind: Literal["gap"]) -> GapData: ...
@overload
def payload(event: _Carries, kind: Literal["duplicate"]) -> DuplicateData: ...
@overload
def payload(event: _Carries, kind: Literal["backwards"]) -> BackwardsData: ...
@overload
def payload(event: _Carries, kind: Literal["nonfinite"]) -> NonfiniteData: ...
@overload
def payload(event: _Carries, kind: Literal["implausible"]) -> ImplausibleData: ...
@overload
def payload(event: _Carries, kind: Literal["saturation"]) -> SaturationData: ...
@overload
def payload(event: _Carries, kind: Literal["gimbal_lock"]) -> GimbalData: ...
@overload
def payload(event: _Carries, kind: Literal["truncated", "corrupt", "listing", "dropout"]) -> DamageData: ...
@overload
def payload(event: _Carries, kind: Literal["skipped"]) -> SkippedData: ...
@overload
def payload(event: _Carries, kind: None = None) -> Common: ...
def payload(event: _Carries, kind: str | None = None) -> Mapping[str, Any]:
    """``event.data`` as the ``TypedDict`` of ``kind``, or the keys every kind may carry.

    Args:
        event: an :class:`imuprop.model.Event`.
        kind: the kind the caller expects; ``None`` for :class:`Common` only.

    Raises:
        ValueError: the event is of another kind (a programming error, not bad input);
            the damage kinds (:data:`DAMAGE_KINDS`) share one view.
    """
    same = (kind,) if kind not in DAMAGE_KINDS else DAMAGE_KINDS
    if kind is not None and event.kind not in same:
        raise ValueError(f"expected a {kind} event, found {event.kind}")
    return event.data


DAMAGE_KINDS = ("truncated", "corrupt", "listing", "dropout")
"""Kinds whose data is :class:`DamageData` (record-time intervals of a damaged file)."""

__all__ = [
    "DAMAGE_KINDS",
    "BackwardsData",
    "Common",
    "DamageData",
    "DuplicateData",
    "GapData",
    "GimbalData",
    "ImplausibleData",
    "NonfiniteData",
    "SaturationData",
    "SkippedData",
    "payload",
]
