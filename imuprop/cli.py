"""The ``imuprop`` command line: a thin click layer over the library.

Exit codes: 0 success; 1 an :class:`~imuprop.errors.ImuPropError` (one line on
stderr, no traceback); 2 bad usage (click's own).
"""

from __future__ import annotations

import errno
import json
import os
import re
import sys
from collections.abc import Callable, Iterator, Mapping
from contextlib import contextmanager, suppress
from dataclasses import fields
from enum import StrEnum
from pathlib import Path
from typing import Any, NoReturn, TypeVar

import click

from imuprop.errors import ImuPropError, lack_of_memory_as
from imuprop.options import (
    DEFAULT_GIMBAL_MARGIN_DEG,
    DEFAULT_INCREMENT,
    DEFAULT_MAX_TIME_OFFSET_S,
    DEFAULT_METHOD,
    DEFAULT_OMEGA,
    DEFAULT_RENORMALIZE,
    DEFAULT_SOLVER,
    AlignMode,
    FitModel,
    Method,
    OmegaFrame,
    OmegaModel,
    Solver,
    TimeSource,
    TimingPolicy,
    default_omega,
    default_solver,
)
from imuprop.outputs import atomic_write_text, check_outputs
from imuprop.progress import Stopwatch

F = TypeVar("F", bound=Callable[..., Any])

# ``name='value'`` or ``name=value`` where the library names one of its parameters in a message.
_PARAM_VALUE = re.compile(r"\b([a-z][a-z0-9_]*)=(?:'([^']*)'|([^\s,;)]+))")


def flag_message(exc: ImuPropError, flags: Mapping[str, str]) -> str:
    """The error's message with the library's parameter names spelled as the command line's flags.

    The leading parameter (or comma-separated parameters before the first
    colon) and every ``name='value'`` mention whose name ``flags`` knows are
    rewritten: ``on_gap 'error': …`` becomes ``--on-gap error: …``.
    """
    text = str(exc)
    if exc.param is not None:
        head, sep, rest = text.partition(":")
        names = [n.strip() for n in head.split(",")]
        if sep and len(names) > 1 and all(n in flags for n in names):
            text = ", ".join(flags[n] for n in names) + sep + rest
        elif exc.param in flags:
            lead = re.match(rf"{re.escape(exc.param)}(?: '([^']*)')?", text)
            if lead is not None:
                value = f" {lead.group(1)}" if lead.group(1) is not None else ""
                text = flags[exc.param] + value + text[lead.end() :]

    return spell_flags(text, flags)


def spell_flags(text: str, flags: Mapping[str, str]) -> str:
    """Every ``name='value'`` mention in ``text`` whose name ``flags`` knows, spelled ``--flag value``."""

    def spell(m: re.Match[str]) -> str:
        flag = flags.get(m.group(1))
        return m.group(0) if flag is None else f"{flag} {m.group(2) if m.group(2) is not None else m.group(3)}"

    return _PARAM_VALUE.sub(spell, text)


def _flags(aliases: Mapping[str, str] | None = None) -> dict[str, str]:
    """The running command's flag for each library parameter of the same name, plus ``aliases``."""
    command = click.get_current_context().command
    flags = {p.name: max(p.opts, key=len) for p in command.params if isinstance(p, click.Option) and p.name}
    return {**flags, **(aliases or {})}


def _cli_error(exc: ImuPropError, aliases: Mapping[str, str] | None = None) -> click.ClickException:
    """``exc`` as click's one-line error, its parameters spelled as the running command's flags.

    ``aliases`` names library parameters whose flag differs from their name at
    that call (``columns`` is ``--reference-cols``).
    """
    return click.ClickException(flag_message(exc, _flags(aliases)))


class ImuPropCommand(click.Command):
    """A command that turns :class:`ImuPropError` into a one-line exit 1 naming its own flags."""

    def invoke(self, ctx: click.Context) -> Any:
        """Run the command; an ImuPropError, or the system refusing a path, becomes click's one-line error."""

        def no_memory(lack: MemoryError) -> click.ClickException:  # past the readers (which name their file)
            needed = " ".join(str(lack).split()) or "an allocation of unknown size failed"
            logs = ctx.params.get("logs") or (ctx.params.get("log") or "imuprop",)
            log = logs[0] if len(logs) == 1 else "imuprop"
            return click.ClickException(f"{log}: ran out of memory processing it: {needed}")

        try:
            with lack_of_memory_as(no_memory):
                return super().invoke(ctx)
        except ImuPropError as exc:
            raise _cli_error(exc) from None
        except OSError as exc:  # a path the system refuses where it is first probed (a name too long, a loop)
            if exc.filename is None:
                raise
            raise click.ClickException(f"{exc.filename}: cannot use this path: {exc.strerror or exc}") from None


class ImuPropGroup(click.Group):
    """The ``imuprop`` group: every command is an :class:`ImuPropCommand`."""

    command_class = ImuPropCommand

    def format_commands(self, ctx: click.Context, formatter: click.HelpFormatter) -> None:
        """The commands with their whole first sentence, wrapped rather than cut off."""
        rows = []
        for name in self.list_commands(ctx):
            cmd = self.get_command(ctx, name)
            if cmd is not None and not cmd.hidden:
                rows.append((name, cmd.get_short_help_str(limit=1_000)))
        if rows:
            with formatter.section("Commands"):
                formatter.write_dl(rows)


class SimulateCommand(ImuPropCommand):
    """``simulate``: its help ends with every motion and its parameters (read only when help is shown)."""

    def format_epilog(self, ctx: click.Context, formatter: click.HelpFormatter) -> None:
        """The motions, each with its own parameters and their defaults, then the parameters they share."""
        from imuprop.simulate.motions import COMMON_DEFAULTS, DEFAULT_RAMP_S, MOTIONS

        def spelled(params: Mapping[str, Any]) -> str:
            return "  ".join(f"{k}={_param_text(v)}" for k, v in params.items())

        with formatter.section("Motions (--param KEY=VALUE, defaults shown)"):
            formatter.write_dl(
                [(name, f"{spec.description.rstrip('.')}. {spelled(spec.defaults)}") for name, spec in MOTIONS.items()]
            )
        common = {**COMMON_DEFAULTS, "ramp_s": DEFAULT_RAMP_S}
        with formatter.section("Parameters of every motion"):
            formatter.write_text(spelled(common))


# The reference's reading options, whose flags carry a prefix their library parameters do not.
_REFERENCE_FLAGS = {
    "columns": "--reference-cols",
    "time_col": "--reference-time-col",
    "time_unit": "--reference-time-unit",
}


@contextmanager
def _named(**aliases: str) -> Iterator[None]:
    """Errors raised inside name these library parameters by these flags (``columns`` is ``--reference-cols``)."""
    try:
        yield
    except ImuPropError as exc:
        raise _cli_error(exc, aliases) from None


def _stream_failure(exc: OSError, err: bool) -> click.ClickException:
    """A failed write to stdout or stderr as one line; a closed pipe stops further writes to it."""
    name = "stderr" if err else "stdout"
    if exc.errno == errno.EPIPE:
        why = "the reading end of the pipe was closed (broken pipe)"
        setattr(sys, name, open(os.devnull, "w", encoding="utf-8"))  # noqa: SIM115 - kept for the process's life
    elif exc.errno == errno.ENOSPC:
        why = "no space left on the device"
    else:
        why = exc.strerror or str(exc)
    return click.ClickException(f"{name}: cannot write the output: {why}; it is incomplete")


def _out(text: str, *, nl: bool = True, err: bool = False) -> None:
    """``click.echo``, a full disk or a closed pipe being a one-line error rather than a traceback."""
    try:
        click.echo(text, nl=nl, err=err)
    except OSError as exc:
        raise _stream_failure(exc, err) from None


def _choice(enum: type[StrEnum]) -> click.Choice[str]:
    return click.Choice([e.value for e in enum])


def _stack(*decorators: Callable[[F], F]) -> Callable[[F], F]:
    def apply(f: F) -> F:
        for d in reversed(decorators):
            f = d(f)
        return f

    return apply


def _triple(_ctx: click.Context, _param: click.Parameter, value: str | None) -> tuple[str, str, str] | None:
    if value is None:
        return None
    parts = tuple(p.strip() for p in value.split(","))
    if len(parts) != 3 or not all(parts):
        raise click.BadParameter(f"expected three comma-separated columns X,Y,Z, found {value!r}")
    return parts


def _set_quiet(ctx: click.Context, _param: click.Parameter, value: bool) -> None:
    if value:
        ctx.meta["imuprop.quiet"] = True


quiet_option = click.option(
    "-q",
    "--quiet",
    is_flag=True,
    expose_value=False,
    is_eager=True,
    callback=_set_quiet,
    help="No progress bars or compile notices (they only ever show on a terminal).",
)


def _progress() -> bool:
    """Whether progress bars and notices may show (they still need stderr to be a terminal)."""
    return not click.get_current_context().meta.get("imuprop.quiet", False)


read_options = _stack(
    quiet_option,
    click.option(
        "--topic",
        help="IMU topic or channel (chosen automatically when there is only one); "
        "ULog: NAME[:INSTANCE] (sensor_combined first).",
    ),
    click.option(
        "--time-source",
        type=_choice(TimeSource),
        default=None,
        help="Bags, MCAP: message header stamps [default], or the record time. "
        "ULog: timestamp_sample, or timestamp [default].",
    ),
    click.option("--time-col", help="CSV: the time column, by name or 0-based index."),
    click.option("--gyro-cols", callback=_triple, help="CSV: the gyro columns X,Y,Z, by name or index."),
    click.option(
        "--gyro-unit",
        type=click.Choice(["rad/s", "deg/s", "rad", "deg"]),
        help="Gyro unit. CSV: when the header does not say (rad or deg for rotation increments). Bags, MCAP "
        "(rad/s by ROS convention): deg/s converts.",
    ),
    click.option(
        "--time-unit", type=click.Choice(["s", "ms", "us", "ns"]), help="CSV: time unit when the header does not say."
    ),
    click.option("--delimiter", help="CSV delimiter (default: detect , ; tab or whitespace)."),
    click.option(
        "--skip-rows",
        type=click.IntRange(min=0),
        default=None,
        help="CSV: lines before the header to ignore (e.g. the first line of a two-line header).",
    ),
    click.option(
        "--input",
        type=click.Choice(["rate", "delta-angle"]),
        help="CSV: the gyro columns hold rates or rotation increments (default: by their names, "
        "dtheta_x… / delta_angle_x… are increments).",
    ),
)


# Policy fields whose flag is not their name.
_POLICY_FLAGS = {"full_scale_rad_s": "--full-scale"}


def _policy_option(name: str) -> Callable[[F], F]:
    """The click option of one :class:`TimingPolicy` field: its choices, default and help come from the field."""
    f = next(f for f in fields(TimingPolicy) if f.name == name)
    default = f.default
    flag = _POLICY_FLAGS.get(name, "--" + name.replace("_", "-"))
    if not isinstance(default, StrEnum):
        shown = "" if default is None else f" [default: {default}]"
        return click.option(flag, name, type=float, default=None, help=f"{f.metadata['help']}{shown}")
    return click.option(
        flag, name, type=_choice(type(default)), default=None, help=f"{f.metadata['help']} [default: {default.value}]"
    )


timing_options = _stack(*(_policy_option(f.name) for f in fields(TimingPolicy)))

integration_options = _stack(
    click.option("--method", type=_choice(Method), default=None, help=f"Kinematics ODE. [default: {DEFAULT_METHOD}]"),
    click.option(
        "--solver",
        type=_choice(Solver),
        default=None,
        help=f"Step of one interval. [default: {DEFAULT_SOLVER}; {default_solver(Method.EULER)} for euler]",
    ),
    click.option(
        "--omega",
        type=_choice(OmegaModel),
        default=None,
        help=f"ω between samples: zoh, linear, cubic for rates; delta or coning for rotation increments. "
        f"[default: {DEFAULT_OMEGA} ({default_omega(Solver.FORWARD)} for forward); {DEFAULT_INCREMENT} for increments]",
    ),
    click.option("--omega-frame", type=_choice(OmegaFrame), default=OmegaFrame.BODY.value, show_default=True),
    click.option("--bias", default="none", show_default=True, help="none, static, fit or X,Y,Z in rad/s."),
    click.option(
        "--initial",
        default="auto",
        show_default=True,
        help="auto (the reference's first sample, else identity), identity, reference or ROLL,PITCH,YAW in degrees.",
    ),
    click.option(
        "--renormalize", default=DEFAULT_RENORMALIZE, show_default=True, help="every, never or every N samples."
    ),
    click.option(
        "--fit",
        type=_choice(FitModel),
        default=FitModel.BIAS.value,
        show_default=True,
        help="With --bias fit: the calibration model: bias, bias+scale (per-axis scale factors) or full "
        "(bias and a 3×3 scale-and-misalignment matrix). Each model is also fitted on the first 70 % of the "
        "overlap and scored on the rest.",
    ),
    click.option(
        "--bias-drift",
        "bias_drift_s",
        type=float,
        default=None,
        help="With --bias fit: the bias is piecewise-linear in time, with knots this many seconds apart.",
    ),
    click.option(
        "--noise",
        "noise_path",
        type=click.Path(path_type=str),
        help="Noise model (the JSON of 'imuprop noise'): the drift is set against the error it predicts.",
    ),
    click.option("--arw", type=float, default=None, help="Angle random walk N, rad/√s (instead of --noise)."),
    click.option("--bias-instability", type=float, default=None, help="Bias instability B, rad/s."),
    click.option("--rate-random-walk", type=float, default=None, help="Rate random walk K, rad/s/√s."),
    click.option(
        "--gimbal-margin",
        "gimbal_margin_deg",
        type=float,
        default=DEFAULT_GIMBAL_MARGIN_DEG,
        show_default=True,
        help="Euler singularity margin, degrees.",
    ),
)

reference_options = _stack(
    click.option("--reference", "reference", help="Reference orientation: a topic in the log or a file."),
    click.option("--reference-cols", help="Reference CSV quaternion columns W,X,Y,Z."),
    click.option("--reference-time-col", help="Reference CSV time column."),
    click.option(
        "--reference-time-unit",
        type=click.Choice(["s", "ms", "us", "ns"]),
        help="Reference CSV time unit when its header does not say (integer stamps ≥ 1e17 are read as ns).",
    ),
    click.option(
        "--time-offset",
        default="0",
        show_default=True,
        help="Seconds added to the reference's stamps (decimal, read to the ns): a reference stamped 0.25 s "
        "after the gyro for the same instant needs -0.25; auto estimates it (cross-correlation of the rates, "
        "then a joint fit with the bias).",
    ),
    click.option(
        "--max-time-offset",
        type=click.FloatRange(min=0.0, min_open=True),
        default=DEFAULT_MAX_TIME_OFFSET_S,
        show_default=True,
        help="--time-offset auto searches ± this many seconds.",
    ),
    click.option(
        "--frame-rotation",
        default=None,
        help="The reference's body frame relative to the IMU frame: auto (estimated from the rates, refined by "
        "the orientation fit) or ROLL,PITCH,YAW in degrees (ZYX).",
    ),
    click.option(
        "--align",
        type=click.Choice([AlignMode.INITIAL.value, AlignMode.NONE.value]),
        default=None,
        help="initial [default with a reference]: start at the first sample the reference covers, from its "
        "orientation there; none: integrate the whole log from --initial.",
    ),
)


def _read(log: str, kw: dict[str, Any]) -> Any:
    import imuprop

    return imuprop.read(
        log,
        topic=kw.get("topic"),
        time_source=kw.get("time_source"),
        time_col=kw.get("time_col"),
        gyro_cols=kw.get("gyro_cols"),
        gyro_unit=kw.get("gyro_unit"),
        time_unit=kw.get("time_unit"),
        delimiter=kw.get("delimiter"),
        skip_rows=kw.get("skip_rows"),
        progress=_progress() and sys.stderr.isatty(),
        input=kw.get("input"),
    )


def _policy(kw: dict[str, Any]) -> TimingPolicy:
    return TimingPolicy.from_options({f.name: kw.get(f.name) for f in fields(TimingPolicy)})


def _param_text(value: Any) -> str:
    """A motion parameter's default as ``--param`` takes it: ``1,0,0`` for a vector."""
    if isinstance(value, (tuple, list)):
        return ",".join(_param_text(v) for v in value)
    return f"{value:g}" if isinstance(value, float) else str(value)


def _param_value(text: str) -> Any:
    """``3`` → 3, ``0.5`` → 0.5, ``1,0,0`` → [1, 0, 0], anything else stays text."""
    parts = [p.strip() for p in text.split(",")]
    numbers: list[int | float] = []
    for p in parts:
        try:
            numbers.append(int(p))  # exact: a nanosecond stamp must not pass through float
        except ValueError:
            try:
                numbers.append(float(p))
            except ValueError:
                return text.strip()
    return numbers if len(numbers) > 1 else numbers[0]


def _log_options(kw: dict[str, Any]) -> Any:
    from imuprop.logrun import LogOptions

    if kw.get("noise_path") and any(kw.get(k) is not None for k in ("arw", "bias_instability", "rate_random_walk")):
        raise click.UsageError("--noise FILE.json or --arw/--bias-instability/--rate-random-walk, not both")
    return LogOptions.from_options(kw)


def _run_log(
    log: str, kw: dict[str, Any], runs: list[Any], watch: Stopwatch | None = None, *, keep_samples: bool = True
) -> Any:
    from imuprop import propagate
    from imuprop.logrun import run_log

    propagate.own_process()
    return run_log(
        log,
        _log_options(kw),
        runs,
        progress=_progress(),
        stopwatch=watch,
        compile_ahead=True,
        keep_samples=keep_samples,
    )


def _plan(
    logs: tuple[str, ...], reference: str | None, suffixes: Mapping[str, tuple[str, ...]], **given: list[str]
) -> list[dict[str, list[str]]]:
    """Every log's outputs from the templates given, all checked at once before any work (``-`` is stdout)."""
    from imuprop import writers
    from imuprop.naming import plan

    flags = _flags()
    planned = plan(given, logs)
    wanted = []
    for per_log in planned:
        for param, paths in per_log.items():
            for out in paths:
                if out == "-":
                    continue
                allowed = suffixes.get(param) or (tuple(writers.WRITERS) if Path(out).suffix else ("",))
                wanted.append((out, allowed, flags[param]))
    check_outputs(wanted, inputs=(*logs, reference))
    return planned


def _heading(logs: tuple[str, ...], log: str, err: bool) -> None:
    if len(logs) > 1:
        _out(f"== {log}", err=err)


def _run_spec(kw: dict[str, Any]) -> Any:
    from imuprop.options import RunSpec

    return RunSpec.with_defaults(kw.get("method"), kw.get("solver"), kw.get("omega"))


def _print_version(ctx: click.Context, _param: click.Parameter, value: bool) -> None:
    """``--version``: the package's own (:mod:`imuprop._version`), which the installed metadata is made from."""
    if not value or ctx.resilient_parsing:
        return
    from imuprop import __version__

    click.echo(f"imuprop, version {__version__}")
    ctx.exit()


@click.group(
    cls=ImuPropGroup,
    context_settings={"help_option_names": ["-h", "--help"], "max_content_width": 100, "show_default": True},
)
@click.option(
    "--version",
    is_flag=True,
    expose_value=False,
    is_eager=True,
    callback=_print_version,
    help="Show the version and exit.",
)
@quiet_option
def cli() -> None:
    """Turn recorded gyroscope streams into orientation, and say how far it drifts."""


_LOGS = click.argument("logs", metavar="LOG...", nargs=-1, required=True, type=click.Path(path_type=str))

_TEMPLATES = "With several LOGs, a template naming each log's own: {stem}, {name} or {parent} of the log."
reference_out_option = click.option(
    "--reference-out",
    "reference_out",
    type=click.Path(path_type=str),
    help="Also write the reference as associated with the runs (.tum or .csv): the runs' stamps where drift is "
    f"measured, for evo_ape tum REF.tum RUN.tum. {_TEMPLATES}",
)


@cli.command()
@_LOGS
@click.option(
    "-o",
    "--output",
    "outputs",
    multiple=True,
    help=f"Output file (repeatable); its suffix picks the format. {_TEMPLATES}",
)
@click.option(
    "--report",
    "report_path",
    type=click.Path(allow_dash=True, path_type=str),
    help=f"Also write the JSON report (- for stdout). {_TEMPLATES}",
)
@reference_out_option
@click.option(
    "--with-input",
    is_flag=True,
    help="Copy the input log's own messages into the .mcap or ROS 2 bag output, beside the results.",
)
@read_options
@timing_options
@integration_options
@reference_options
def integrate(
    logs: tuple[str, ...],
    *,
    outputs: tuple[str, ...],
    report_path: str | None,
    reference_out: str | None,
    with_input: bool,
    **kw: Any,
) -> None:
    """Integrate one run of each LOG and write it (.csv .tum .parquet .json .rrd .mcap .png .pdf .svg, a bag folder)."""
    from imuprop import writers
    from imuprop.textreport import format_integrate
    from imuprop.writers.associated import SUFFIXES

    if not outputs and not report_path and not reference_out:
        raise click.UsageError("expected at least one -o OUT, --report FILE.json or --reference-out FILE.tum")
    if with_input:
        writers.check_with_input(outputs, logs)
    planned = _plan(
        logs,
        kw.get("reference"),
        {"report_path": (".json",), "reference_out": SUFFIXES},
        outputs=list(outputs),
        report_path=[report_path] if report_path else [],
        reference_out=[reference_out] if reference_out else [],
    )
    spec = [_run_spec(kw)]
    for log, outs in zip(logs, planned, strict=True):
        watch = Stopwatch()
        result = _run_log(log, kw, spec, watch)
        for out in outs["reference_out"]:  # first: a run without a reference fails before any other file
            _write_reference_out(out, result, watch)
        for out in outs["outputs"]:
            copy = with_input and Path(out).suffix.lower() in writers.WITH_INPUT
            with watch.stage(f"write {out}"):
                written = writers.write(out, result, with_input=copy, progress=_progress())
            for path in written:
                _out(f"wrote {path}", err=True)
        for out in outs["report_path"]:
            _write_report(out, result, watch)
        _heading(logs, log, err=report_path == "-")
        flags = _flags({**_REFERENCE_FLAGS, "runs": "--runs"})  # the warnings may point at compare's --runs
        _out(spell_flags(format_integrate(result), flags), err=report_path == "-")


def _write_reference_out(reference_out: str | None, result: Any, watch: Stopwatch) -> None:
    """Write the associated reference first: a run without one fails before any other file is written."""
    from imuprop import writers

    if reference_out:
        with watch.stage(f"write {reference_out}"):
            written = writers.write_reference(reference_out, result)
        _out(f"wrote {written}", err=True)


def _write_report(report_path: str, result: Any, watch: Stopwatch) -> None:
    """Write the JSON report, its ``timings_s`` up to this point (every writer before it has run)."""
    from imuprop import writers
    from imuprop.pipeline import with_timings
    from imuprop.writers.report import dumps

    result = with_timings(result, watch)
    if report_path == "-":
        _out(dumps(result.report), nl=False)
    else:
        writers.write(report_path, result)
        _out(f"wrote {report_path}", err=True)


#: Every option of ``compare`` but its outputs; ``batch`` takes the same.
compare_options = _stack(
    click.option(
        "--runs",
        default="default",
        show_default=True,
        help="METHOD[/SOLVER[/OMEGA]],… to run; default: every method with its default solver and ω model; "
        "all: every valid combination.",
    ),
    read_options,
    timing_options,
    integration_options,
    reference_options,
)


def _compare_runs(runs: str, kw: Mapping[str, Any]) -> list[Any]:
    """The runs of ``--runs``; ``--method``, ``--solver`` and ``--omega`` are refused."""
    from imuprop.options import parse_runs

    if any(kw.get(k) for k in ("method", "solver", "omega")):
        raise click.UsageError(
            "compare takes --runs METHOD/SOLVER/OMEGA,…; --method, --solver and --omega are for integrate"
        )
    return list(parse_runs(runs))


@cli.command()
@_LOGS
@click.option(
    "--report",
    "report_path",
    type=click.Path(allow_dash=True, path_type=str),
    help=f"Write the JSON report (- for stdout, the table then goes to stderr). {_TEMPLATES}",
)
@click.option("--rrd", "rrd_path", type=click.Path(path_type=str), help=f"Write a Rerun recording. {_TEMPLATES}")
@click.option(
    "--plot",
    "plot_path",
    type=click.Path(path_type=str),
    help=f"Write a figure (.png .pdf .svg): drift with tilt/heading and events, Euler angles, ω. {_TEMPLATES}",
)
@reference_out_option
@compare_options
def compare(
    logs: tuple[str, ...],
    *,
    runs: str,
    report_path: str | None,
    rrd_path: str | None,
    plot_path: str | None,
    reference_out: str | None,
    **kw: Any,
) -> None:
    """Run several integrations of each LOG side by side and print how far each drifts."""
    from imuprop import writers
    from imuprop.textreport import format_compare
    from imuprop.writers.associated import SUFFIXES

    specs = _compare_runs(runs, kw)
    figures = (".png", ".pdf", ".svg")
    given = {"report_path": report_path, "rrd_path": rrd_path, "plot_path": plot_path, "reference_out": reference_out}
    planned = _plan(
        logs,
        kw.get("reference"),
        {"report_path": (".json",), "rrd_path": (".rrd",), "plot_path": figures, "reference_out": SUFFIXES},
        **{k: [v] if v else [] for k, v in given.items()},
    )
    for log, outs in zip(logs, planned, strict=True):
        watch = Stopwatch()
        # Only a recording and a figure draw the runs' samples: without one, compare keeps their figures alone.
        result = _run_log(log, kw, specs, watch, keep_samples=bool(outs["rrd_path"] or outs["plot_path"]))
        for out in outs["reference_out"]:
            _write_reference_out(out, result, watch)
        _heading(logs, log, err=report_path == "-")
        _out(spell_flags(format_compare(result.report), _flags(_REFERENCE_FLAGS)), err=report_path == "-")
        for out in (*outs["rrd_path"], *outs["plot_path"]):
            with watch.stage(f"write {out}"):
                written = writers.write(out, result, progress=_progress())
            for path in written:
                _out(f"wrote {path}", err=True)
        for out in outs["report_path"]:
            _write_report(out, result, watch)


@cli.command()
@click.argument("inputs", metavar="LOG|DIR|GLOB...", nargs=-1, required=True)
@click.option(
    "--table",
    required=True,
    type=click.Path(path_type=str),
    help="The results table (.parquet): one row per log and run; a failed log's row holds its error.",
)
@click.option(
    "--out-dir",
    type=click.Path(file_okay=False, path_type=str),
    help="Also write each log's JSON report into DIR (created when missing).",
)
@click.option(
    "--out-name",
    help="Name of each log's files in --out-dir: a template of {stem}, {name} or {parent} of the log"
    " [default: {stem}].",
)
@click.option("--with-rrd", "rrd", is_flag=True, help="Also write each log's Rerun recording into --out-dir.")
@click.option(
    "--workers",
    type=click.IntRange(min=1),
    default=None,
    help="Worker processes of the embedded local Dask cluster [default: one per core].",
)
@click.option(
    "--scheduler", help="Run on an existing Dask cluster at ADDRESS (tcp://HOST:PORT); its workers see the same paths."
)
@click.option("--resume", is_flag=True, help="Skip the logs the table (or an interrupted batch) already holds.")
@compare_options
def batch(
    inputs: tuple[str, ...],
    *,
    table: str,
    out_dir: str | None,
    out_name: str | None,
    rrd: bool,
    workers: int | None,
    scheduler: str | None,
    resume: bool,
    runs: str,
    **kw: Any,
) -> None:
    """Run compare over many logs on Dask and gather the results into one Parquet table."""
    from imuprop import batch as batches
    from imuprop import writers

    specs = _compare_runs(runs, kw)
    logs = batches.find_logs(inputs)
    table_path = writers.check_output(table, inputs=logs, suffixes=(".parquet",), option="--table")
    if out_dir:
        Path(out_dir).mkdir(parents=True, exist_ok=True)
    outputs = batches.plan_outputs(logs, Path(out_dir) if out_dir else None, name=out_name, rrd=rrd)
    flags = _flags()
    summary = batches.run_batch(
        logs,
        table_path,
        options=_log_options(kw),
        runs=specs,
        outputs=outputs,
        workers=workers,
        scheduler=scheduler,
        resume=resume,
        progress=_progress() and sys.stderr.isatty(),
        describe=lambda message, param: flag_message(ImuPropError(message, param=param), flags),
    )
    for path, message in summary.failed:
        _out(f"failed: {message if message.startswith(path) else f'{path}: {message}'}", err=True)
    skipped = f", {summary.skipped} already in the table" if summary.skipped else ""
    _out(
        f"{summary.logs} logs: {summary.succeeded} done, {len(summary.failed)} failed{skipped}; "
        f"{summary.rows} rows in {table_path} ({summary.wall_s:.1f} s)"
    )
    if summary.failed and not summary.succeeded and not summary.skipped:
        raise click.ClickException(f"every one of {len(summary.failed)} logs failed; see {table_path}")


@cli.command()
@click.argument("log", type=click.Path(path_type=str))
@click.option(
    "--runs",
    default=None,
    help="METHOD[/SOLVER[/OMEGA]],… as for compare; default: compare's runs, or the one run that "
    "--method/--solver/--omega name.",
)
@click.option("--save", "save_path", type=click.Path(path_type=str), help="Write the recording to FILE.rrd.")
@click.option(
    "--spawn/--no-spawn",
    default=None,
    help="Open a Rerun viewer; default: when there is a display and neither --save nor --screenshot is given.",
)
@click.option(
    "--screenshot",
    "screenshot_path",
    type=click.Path(path_type=str),
    help="Render the recording with Rerun's viewer, headless, to FILE.png.",
)
@click.option(
    "--at", "at_s", type=float, default=None, help="Screenshot time, seconds since the first sample [default: the end]."
)
@click.option(
    "--max-transforms",
    type=click.IntRange(min=1),
    default=100_000,
    show_default=True,
    help="Orientation rows (3D, Euler plots) are decimated above this many samples; rates, drift and events never.",
)
@read_options
@timing_options
@integration_options
@reference_options
def view(log: str, runs: str | None, **kw: Any) -> None:
    """Show LOG in Rerun: every run beside the reference in 3D, drift, Euler angles, ω and events."""
    # The Rerun SDK's warnings would follow imuprop's one-line errors (a RUST_LOG the user
    # set wins); its logger reads this when the SDK is first imported, just below.
    os.environ.setdefault("RUST_LOG", "error")
    from imuprop import rerun as rerun_view
    from imuprop.options import parse_runs

    save_path, screenshot_path, spawn = kw.pop("save_path"), kw.pop("screenshot_path"), kw.pop("spawn")
    at_s, max_transforms = kw.pop("at_s"), kw.pop("max_transforms")
    if at_s is not None and not screenshot_path:
        raise click.UsageError("--at needs --screenshot FILE.png")
    save_to = Path(save_path) if save_path else None
    screenshot = Path(screenshot_path) if screenshot_path else None
    with _named(save_to="--save", screenshot="--screenshot"):
        rerun_view.check_view_outputs(save_to, screenshot, spawn_viewer=spawn, inputs=(log, kw.get("reference")))
    if runs is None and any(kw.get(k) for k in ("method", "solver", "omega")):
        specs = [_run_spec(kw)]
    else:
        specs = list(parse_runs(runs or "default"))
    result = _run_log(log, kw, specs)
    with _named(save_to="--save", screenshot="--screenshot"):
        outcome = rerun_view.view(
            result, save_to=save_to, spawn_viewer=spawn, screenshot=screenshot, at_s=at_s, max_transforms=max_transforms
        )
    for line in outcome.messages:
        _out(line, err=True)


@cli.command()
@_LOGS
@click.option(
    "--json",
    "json_path",
    type=click.Path(allow_dash=True, path_type=str),
    help=f"Write the JSON (the stream block per IMU topic) to FILE, or - for stdout. {_TEMPLATES}",
)
@click.option(
    "--gap-factor", type=float, default=None, help="A gap is dt above this × the median dt [default: 5], as integrate."
)
@_policy_option("full_scale_rad_s")
@read_options
def info(
    logs: tuple[str, ...], json_path: str | None, gap_factor: float | None, full_scale_rad_s: float | None, **kw: Any
) -> None:
    """What is in each LOG: topics, types and counts; for each IMU stream its rate, gaps and |ω| range."""
    from imuprop.info import build_info, render
    from imuprop.writers.report import json_safe

    planned = _plan(logs, None, {"json_path": (".json",)}, json_path=[json_path] if json_path else [])
    options = {k: v for k, v in kw.items() if v is not None and k not in ("topic", "time_source")}
    for log, outs in zip(logs, planned, strict=True):
        found = build_info(
            log,
            topic=kw.get("topic"),
            time_source=kw["time_source"],
            gap_factor=gap_factor,
            full_scale_rad_s=full_scale_rad_s,
            progress=_progress() and sys.stderr.isatty(),
            **options,
        )
        if not outs["json_path"]:
            _heading(logs, log, err=False)
            _out(render(found), nl=False)
            continue
        text = json.dumps(json_safe(found), indent=2, allow_nan=False) + "\n"
        (out,) = outs["json_path"]
        if out == "-":
            _out(text, nl=False)
            continue
        atomic_write_text(out, text)


@cli.command()
@click.argument("log", type=click.Path(path_type=str))
@click.option(
    "--interval",
    default="all",
    show_default=True,
    help="all, still (the longest still interval) or T0,T1 in seconds from the first sample.",
)
@click.option("--json", "json_path", type=click.Path(path_type=str), help="Write the figures.")
@click.option("--csv", "csv_path", type=click.Path(path_type=str), help="Write the Allan curve.")
@click.option("--png", "png_path", type=click.Path(path_type=str), help="Plot it log-log with the fitted slopes.")
@read_options
@timing_options
def noise(
    log: str, interval: str, json_path: str | None, csv_path: str | None, png_path: str | None, **kw: Any
) -> None:
    """Noise of a still LOG: Allan deviation per axis, angle random walk, bias instability, rate random walk."""
    from imuprop import noise as noise_stage
    from imuprop.quality import prepare

    wanted = [(json_path, (".json",), "--json"), (csv_path, (".csv",), "--csv"), (png_path, (".png",), "--png")]
    check_outputs([(out, suffixes, option) for out, suffixes, option in wanted if out], inputs=(log,))
    stream = prepare(_read(log, kw), _policy(kw)).stream
    result = noise_stage.characterise(noise_stage.select_interval(stream, interval))
    for line in noise_stage.summary_lines(result):
        _out(spell_flags(line, _flags()))
    for out, write in (
        (json_path, noise_stage.write_json),
        (csv_path, noise_stage.write_csv),
        (png_path, noise_stage.write_png),
    ):
        if out:
            _out(f"wrote {write(out, result)}", err=True)


@cli.command(cls=SimulateCommand)
@click.argument("motion")
@click.option(
    "-o", "--output", required=True, type=click.Path(path_type=str), help=".csv, .bag, .mcap or a ROS 2 bag folder."
)
@click.option("--rate", "rate_hz", type=float, default=200.0, show_default=True, help="Sample rate, Hz.")
@click.option("--duration", "duration_s", type=float, default=10.0, show_default=True, help="Length, seconds.")
@click.option("--param", "params", multiple=True, help="Motion parameter KEY=VALUE (repeatable); lists as a,b,c.")
@click.option(
    "--storage",
    type=click.Choice(["sqlite3", "mcap"]),
    default=None,
    help="Storage of a ROS 2 bag folder (an OUT without suffix; default sqlite3).",
)
@click.option(
    "--delta-angle",
    is_flag=True,
    help="CSV: write rotation increments dtheta_x… (the exact ∫ω dt over each interval) instead of rates.",
)
def simulate(
    motion: str,
    output: str,
    *,
    rate_hz: float,
    duration_s: float,
    params: tuple[str, ...],
    storage: str | None,
    delta_angle: bool,
) -> None:
    """Write a synthetic log of MOTION with its true orientation beside it."""
    from imuprop import simulate as sim
    from imuprop.simulate.logs import write_log

    if motion not in sim.MOTIONS:
        raise click.BadParameter(
            f"unknown motion {motion!r}; expected one of {', '.join(sim.MOTIONS)}", param_hint="MOTION"
        )
    values: dict[str, Any] = {}
    for item in params:
        key, sep, text = item.partition("=")
        if not sep:
            raise click.BadParameter(f"expected KEY=VALUE, found {item!r}", param_hint="--param")
        key = key.strip().replace("-", "_")
        if key in ("rate_hz", "duration_s"):  # motion()'s own arguments
            raise click.BadParameter(f"{key!r} is not a parameter: use --rate and --duration", param_hint="--param")
        values[key] = _param_value(text)
    m = sim.motion(motion, rate_hz=rate_hz, duration_s=duration_s, **values)
    if storage is not None and Path(output).suffix:
        raise click.BadParameter(
            f"applies to a ROS 2 bag folder (OUT without suffix), not {output!r}", param_hint="--storage"
        )
    if delta_angle and Path(output).suffix.lower() != ".csv":
        raise click.BadParameter(
            f"writes CSV logs only (Imu messages hold rates), not {output!r}", param_hint="--delta-angle"
        )
    path = write_log(output, sim.to_stream(m, source=output, increments=delta_angle), storage=storage or "sqlite3")
    _out(f"wrote {path}: {motion}, {len(m)} samples at {rate_hz:g} Hz, {duration_s:g} s")


def _terminate(signum: int, _frame: Any) -> None:
    # A SIGTERM unwinds like an interrupt, so an output half written is removed and the old one stays.
    raise SystemExit(128 + signum)


def _leave(exc: SystemExit) -> NoReturn:
    """Exit with ``exc``'s status, without the interpreter's teardown when nothing is left to finish.

    Once numba and Arrow are loaded, the interpreter's teardown (freeing every
    object, joining native thread pools) takes 0.3–0.45 s of wall time, a
    quarter of ``imuprop integrate`` on a small log. Every output is
    written and closed before a command returns, so once the exit handlers
    have run (Rerun's, Dask's, the logging module's) and the streams are
    flushed, the process ends there. With a thread other than a daemon still
    running, or a status that is not a number, the interpreter's own exit
    does the rest.
    """
    import atexit
    import threading

    status = exc.code
    running = [t for t in threading.enumerate() if t is not threading.current_thread() and not t.daemon]
    if running or not (status is None or isinstance(status, int)):
        raise exc
    atexit._run_exitfuncs()
    for stream in (sys.stdout, sys.stderr):
        with suppress(OSError, ValueError):  # a closed pipe: what it could take was said before
            stream.flush()
    os._exit(status or 0)


def main() -> None:
    """Console-script entry point."""
    import signal

    signal.signal(signal.SIGTERM, _terminate)
    try:
        try:
            cli(prog_name="imuprop")
        finally:
            try:
                sys.stdout.flush()
            except OSError as exc:  # what was still buffered when the command ended
                sys.stdout = open(os.devnull, "w", encoding="utf-8")  # noqa: SIM115
                click.echo(f"Error: {_stream_failure(exc, err=False).message}", err=True)
                raise SystemExit(1) from None
    except SystemExit as exc:  # click's standalone mode always ends in one
        _leave(exc)


if __name__ == "__main__":  # pragma: no cover
    main()
