"""One log through the whole pipeline, from the options ``integrate``, ``compare`` and ``batch`` share.

:class:`LogOptions` holds every option of reading, timing repair, integration
and the reference, by the names the command line gives them; :func:`run_log`
reads the log, loads its reference and runs :func:`imuprop.pipeline.run`. It
is what each command does per log, and what a batch worker does per log.
"""

from __future__ import annotations

import re
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Any

from imuprop.errors import ConfigError, ImuPropError
from imuprop.options import (
    DEFAULT_GIMBAL_MARGIN_DEG,
    DEFAULT_MAX_TIME_OFFSET_S,
    DEFAULT_RENORMALIZE,
    FitModel,
    OmegaFrame,
    RunSpec,
    TimingPolicy,
    max_time_offset_ns,
    parse_time_offset_ns,
)
from imuprop.pipeline import PipelineResult, run
from imuprop.progress import Stopwatch
from imuprop.readers import ReadOptions, read
from imuprop.reference import check_reference_options, load_reference

# The reference reader's parameters, as this module names them.
_REFERENCE_PARAMS = {"columns": "reference_cols", "time_col": "reference_time_col", "time_unit": "reference_time_unit"}
_MENTION = re.compile(r"\b([a-z][a-z0-9_]*)=")


@dataclass(frozen=True)
class LogOptions:
    """Every option of one log's pipeline (see :class:`imuprop.readers.ReadOptions` and :func:`imuprop.pipeline.run`).

    ``read`` holds how the log is read (its ``progress`` is set per call);
    ``policy`` holds the :class:`~imuprop.options.TimingPolicy` fields given
    (by name, as text or numbers); ``time_offset`` is seconds as decimal text
    or ``auto`` (searched within ± ``max_time_offset`` s); ``reference_cols``,
    ``reference_time_col`` and ``reference_time_unit`` describe a reference
    table; the noise model is a file (``noise_path``) or its ``arw``,
    ``bias_instability`` and ``rate_random_walk``.
    """

    read: ReadOptions = field(default_factory=ReadOptions)
    policy: tuple[tuple[str, Any], ...] = ()
    omega_frame: str = OmegaFrame.BODY.value
    bias: str = "none"
    initial: str = "auto"
    renormalize: str = DEFAULT_RENORMALIZE
    gimbal_margin_deg: float = DEFAULT_GIMBAL_MARGIN_DEG
    reference: str | None = None
    reference_cols: str | None = None
    reference_time_col: str | None = None
    reference_time_unit: str | None = None
    time_offset: str = "0"
    max_time_offset: float = DEFAULT_MAX_TIME_OFFSET_S
    frame_rotation: str | None = None
    align: str | None = None
    fit: str = FitModel.BIAS.value
    bias_drift_s: float | None = None
    noise_path: str | None = None
    arw: float | None = None
    bias_instability: float | None = None
    rate_random_walk: float | None = None

    @classmethod
    def from_options(cls, options: Mapping[str, Any]) -> LogOptions:
        """The options found in ``options`` (a command's keyword arguments); others are ignored.

        ``None`` keeps a field's default; the timing policy's fields are
        gathered into ``policy``.
        """

        def given(names: set[str]) -> dict[str, Any]:
            return {k: v for k, v in options.items() if k in names and v is not None}

        reading = ReadOptions(**given({f.name for f in fields(ReadOptions)} - {"progress"}))
        policy = tuple((f.name, options[f.name]) for f in fields(TimingPolicy) if options.get(f.name) is not None)
        return cls(**given({f.name for f in fields(cls)} - {"read", "policy"}), read=reading, policy=policy)

    def timing_policy(self) -> TimingPolicy:
        """The timing policy these options name."""
        return TimingPolicy.from_options(dict(self.policy))

    def time_offset_ns(self) -> int | str:
        """The reference's time offset, ns, or ``auto``."""
        text = str(self.time_offset or "0")
        return "auto" if text.strip().lower() == "auto" else parse_time_offset_ns(text)

    def noise(self) -> Any:
        """The noise model these options name: a file, a model of the figures given, or ``None``.

        Raises:
            ConfigError: both a file and figures.
        """
        given = {k: getattr(self, k) for k in ("arw", "bias_instability", "rate_random_walk")}
        given = {k: v for k, v in given.items() if v is not None}
        if self.noise_path and given:
            raise ConfigError(
                "noise_path: expected noise_path=FILE.json or arw=N bias_instability=B rate_random_walk=K, not both",
                param="noise_path",
            )
        if self.noise_path or not given:
            return self.noise_path
        from imuprop.envelope import noise_model

        return noise_model(**given)


def _renamed(exc: ImuPropError, names: Mapping[str, str]) -> ImuPropError:
    """``exc`` with the parameters it names (leading, or ``name='value'``) renamed by ``names``."""
    text, param = str(exc), exc.param
    if param is not None and param in names:
        head, sep, rest = text.partition(":")
        leading = [n.strip() for n in head.split(",")]
        if sep and all(n in names for n in leading):
            text = ", ".join(names[n] for n in leading) + sep + rest
        else:
            text = names[param] + text[len(param) :]
        param = names[param]
    text = _MENTION.sub(lambda m: names.get(m.group(1), m.group(1)) + "=", text)
    return type(exc)(text, param=param)


def load_log_reference(log: str | Path, stream: Any, options: LogOptions) -> Any:
    """The reference ``options`` name for ``log`` (``None`` for the log's own), read before any work.

    Errors about the reference table name ``reference_cols``,
    ``reference_time_col`` and ``reference_time_unit``.
    """
    try:
        if not options.reference:
            check_reference_options(
                None, options.reference_cols, options.reference_time_col, options.reference_time_unit
            )
            return None
        return load_reference(
            options.reference,
            log=log,
            stream=stream,
            columns=options.reference_cols,
            time_col=options.reference_time_col,
            time_unit=options.reference_time_unit,
            topic_options={"time_source": options.read.time_source},
        )
    except ImuPropError as exc:
        raise _renamed(exc, _REFERENCE_PARAMS) from None


def run_log(
    log: str | Path,
    options: LogOptions,
    runs: Sequence[RunSpec],
    *,
    progress: bool = False,
    stopwatch: Stopwatch | None = None,
    compile_ahead: bool = False,
    keep_samples: bool = True,
) -> PipelineResult:
    """Read ``log``, load its reference and run every run of ``runs`` over it.

    Args:
        log: a log file or ROS 2 bag folder.
        options: how to read it, repair it, integrate it and what to measure against.
        runs: the runs to integrate.
        progress: progress bars for the long stages and a line before compiling, on a terminal only.
        stopwatch: times reading, the reference and every stage into the report's ``timings_s``.
        compile_ahead: as for :func:`imuprop.pipeline.run`.
        keep_samples: as for :func:`imuprop.pipeline.run`.

    Raises:
        ImuPropError: anything wrong with the log, the reference or the options.
    """
    noise = options.noise()  # before any work: both a file and figures is refused
    watch = stopwatch if stopwatch is not None else Stopwatch()
    with watch.stage("read"):
        stream = _read(log, options, progress)
    with watch.stage("reference"):
        reference = load_log_reference(log, stream, options)
    return run(
        stream,
        runs=list(runs),
        reference=reference,
        bias=options.bias,
        initial=options.initial,
        omega_frame=options.omega_frame,
        renormalize=options.renormalize,
        gimbal_margin_deg=options.gimbal_margin_deg,
        time_offset_ns=options.time_offset_ns(),
        align=options.align or "auto",
        policy=options.timing_policy(),
        max_time_offset_ns=max_time_offset_ns(options.max_time_offset),
        frame_rotation=options.frame_rotation,
        fit=options.fit,
        bias_drift_s=options.bias_drift_s,
        noise=noise,
        progress=progress,
        stopwatch=watch,
        compile_ahead=compile_ahead,
        keep_samples=keep_samples,
    )


def _read(log: str | Path, options: LogOptions, progress: bool) -> Any:
    """The log's stream, read with the options that concern reading."""
    return read(Path(log), **{**asdict(options.read), "progress": progress})


__all__ = ["LogOptions", "load_log_reference", "run_log"]
