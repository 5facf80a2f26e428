"""Property-based fuzzing of the readers and the command line's options: any input gives a stream (a run) or one
error line, never anything else.

Bounded in the normal suite (a few dozen derandomised examples per property);
``IMUPROP_FUZZ=1`` runs each property for ``IMUPROP_FUZZ_EXAMPLES`` (default
5000) random examples, a longer run that ``.ci/run`` does not make. The
minimised failures found are replayed from ``tests/fuzz_corpus.py``.
"""

from __future__ import annotations

import os
import re
import tempfile
from decimal import ROUND_HALF_UP, Context, Decimal, InvalidOperation
from functools import cache
from pathlib import Path

import numpy as np
import pytest
from fuzz_corpus import CORPUS, Entry
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st
from rosbags.typesys import Stores, get_typestore

import imuprop
from imuprop.errors import ImuPropError, InputError
from imuprop.model import GyroStream
from imuprop.readers.imu_codec import decode_imu
from imuprop.readers.stamps import MAX_EXPONENT_DIGITS, MAX_NUMBER_CHARS, TIME_SCALE_DIGITS, parse_time_ns
from imuprop.simulate.bag import encode_imu

LONG_RUN = os.environ.get("IMUPROP_FUZZ") == "1"
EXAMPLES = int(os.environ.get("IMUPROP_FUZZ_EXAMPLES", "5000")) if LONG_RUN else 30
fuzz = settings(
    max_examples=EXAMPLES,
    deadline=None,
    derandomize=not LONG_RUN,  # the normal suite sees the same examples every run
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)
INT64 = (-(2**63), 2**63 - 1)
ORACLE = Context(prec=20_000, rounding=ROUND_HALF_UP, Emax=10**7, Emin=-(10**7))


def read_or_refuse(path: Path) -> GyroStream | None:
    """The stream read, or ``None`` after checking that the refusal is one ImuPropError line."""
    message = None
    try:
        return imuprop.read(path)
    except ImuPropError as exc:
        message = str(exc)
    assert message
    assert "\n" not in message
    return None


def in_tmp(name: str, data: bytes) -> Path:
    folder = Path(tempfile.mkdtemp(prefix="imuprop-fuzz-"))
    path = folder / name
    path.write_bytes(data)
    return path


# --- the stamp parser -----------------------------------------------------------------------------

decimal_text = st.builds(
    lambda sign, whole, point, frac, exp: f"{sign}{whole}{point}{frac}{exp}",
    st.sampled_from(["", "-", "+"]),
    st.text("0123456789", max_size=22),
    st.sampled_from(["", "."]),
    st.text("0123456789", max_size=14),
    st.one_of(
        st.just(""),
        st.builds(lambda e, s, d: f"{e}{s}{d}", st.sampled_from("eE"), st.sampled_from(["", "+", "-"]),
                  st.integers(0, 10**MAX_EXPONENT_DIGITS - 1).map(str)),
    ),
)  # fmt: skip


def oracle_ns(text: str, unit: str) -> int | None:
    """What the text means in int64 ns, by Decimal at full precision; ``None`` outside int64."""
    value = Decimal(text).scaleb(TIME_SCALE_DIGITS[unit], context=ORACLE)
    ns = int(value.quantize(Decimal(1), context=ORACLE))
    return ns if INT64[0] <= ns <= INT64[1] else None


@fuzz
@given(texts=st.lists(decimal_text, min_size=1, max_size=6), unit=st.sampled_from(sorted(TIME_SCALE_DIGITS)))
def test_well_formed_stamps_parse_to_the_exact_value_or_are_refused(texts: list[str], unit: str) -> None:
    well_formed = [t for t in texts if any(c.isdigit() for c in t.partition("e")[0].partition("E")[0])]
    if not well_formed:
        return
    expected = [oracle_ns(t, unit) for t in well_formed]
    if None in expected:
        with pytest.raises(InputError, match="outside the int64 ns range"):
            parse_time_ns(np.array(well_formed), unit, Path("f.csv"), "t")
        return
    assert parse_time_ns(np.array(well_formed), unit, Path("f.csv"), "t").tolist() == expected


@fuzz
@given(text=st.text(max_size=MAX_NUMBER_CHARS + 8), unit=st.sampled_from(sorted(TIME_SCALE_DIGITS)))
def test_any_text_is_a_stamp_only_when_it_is_a_decimal(text: str, unit: str) -> None:
    try:
        got = parse_time_ns(np.array([text]), unit, Path("f.csv"), "t").tolist()[0]
    except InputError:
        return
    # Accepted: it must be a plain ASCII decimal that Decimal reads to the same value.
    stripped = text.strip()
    assert stripped.isascii()
    assert "_" not in stripped
    assert stripped.lower().count("e") <= 1
    try:
        assert got == oracle_ns(stripped, unit)
    except InvalidOperation:
        pytest.fail(f"{text!r} was accepted as {got} but is not a decimal")


# --- the CSV reader -------------------------------------------------------------------------------

cell = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.integers(-(2**64), 2**64).map(str),
    st.text("0123456789+-.eE", max_size=12),
    st.text(max_size=8),
    st.sampled_from(["", "nan", "1e999999", "+-1", '"1,2"', "#", "\x00", "\ufeff1"]),
)
table = st.builds(
    lambda head, rows, sep, end: (head + "\n" + "\n".join(sep.join(r) for r in rows)).encode("utf-8", "replace") + end,
    st.sampled_from(["t_s,gx_rad_s,gy_rad_s,gz_rad_s", "t_ns;wx;wy;wz", "#timestamp [ns],w_RS_S_x [rad s^-1],"
                     "w_RS_S_y [rad s^-1],w_RS_S_z [rad s^-1]", "time gx gy gz", "a,b,c,d"]),
    st.lists(st.lists(cell, min_size=0, max_size=6), max_size=12),
    st.sampled_from([",", ";", " ", "\t"]),
    st.one_of(st.just(b""), st.just(b"\n"), st.binary(max_size=64)),
)  # fmt: skip


@fuzz
@given(data=table)
@example(data=b"t_s,gx_rad_s,gy_rad_s,gz_rad_s\n\r0\n\x80")  # a lone CR inside a line of a refused table
def test_any_table_is_read_or_refused_in_one_line(data: bytes) -> None:
    stream = read_or_refuse(in_tmp("fuzz.csv", data))
    if stream is not None:
        assert stream.t_ns.dtype == np.int64
        assert stream.omega_b.shape == (stream.t_ns.size, 3)


# --- the Imu codec --------------------------------------------------------------------------------


@cache
def _deserialize_cdr() -> object:
    return get_typestore(Stores.ROS2_HUMBLE).deserialize_cdr


@fuzz
@given(
    frames=st.lists(st.text(max_size=6), min_size=1, max_size=5),
    cuts=st.lists(st.tuples(st.integers(0, 400), st.integers(0, 255)), max_size=6),
    trim=st.integers(0, 8),
)
def test_damaged_imu_payloads_are_decoded_or_reported_never_lost(
    frames: list[str], cuts: list[tuple[int, int]], trim: int
) -> None:
    stamps = np.arange(len(frames), dtype=np.int64) * 1000
    tail = np.zeros((len(frames), 37))
    payloads = [bytearray(p) for p in encode_imu(stamps, tail, frames, "cdr")]
    for k, (at, value) in enumerate(cuts):  # overwrite bytes of some payloads
        p = payloads[k % len(payloads)]
        p[at % len(p)] = value
    if trim:
        payloads[-1] = payloads[-1][:-trim]
    buf = b"".join(payloads)
    lengths = np.array([len(p) for p in payloads], np.int64)
    starts = np.concatenate([[0], np.cumsum(lengths)[:-1]]).astype(np.int64)
    store_deserialize = _deserialize_cdr()

    def deserialize(raw: bytes) -> object:
        return store_deserialize(raw, "sensor_msgs/msg/Imu")  # type: ignore[operator]

    out = decode_imu(buf, starts, lengths, "cdr", deserialize)
    assert sorted([*out.index.tolist(), *out.failed.tolist()]) == list(range(len(payloads)))
    assert len(out.failed_reasons) == out.failed.size


# --- each container's chunk walk ------------------------------------------------------------------


@cache
def _clean(suffix: str) -> bytes:
    entry = next(e for e in CORPUS if e.name.endswith(f"zero-tail{suffix}"))
    return entry.build()[: -(1 << 20)]  # the crashed recording, without its zeros: every chunk walked


mutation = st.tuples(st.sampled_from(["flip", "zeros", "cut", "garbage"]), st.floats(0, 1), st.integers(1, 5000))


@fuzz
@given(suffix=st.sampled_from([".mcap", ".bag"]), mutations=st.lists(mutation, min_size=1, max_size=4))
@example(suffix=".mcap", mutations=[("garbage", 0.9200446619896934, 1), ("cut", 0.9375, 1)])  # a log time past 2⁶³
def test_a_damaged_container_is_read_or_refused_in_one_line(
    suffix: str, mutations: list[tuple[str, float, int]]
) -> None:
    # the magic and the first record header stay (30 bytes): otherwise it is simply not this format
    stream = read_or_refuse(in_tmp(f"fuzz{suffix}", _mutated(bytearray(_clean(suffix)), 30, mutations)))
    if stream is not None:
        assert stream.t_ns.size <= 200 + 2  # never more than was recorded (a flipped length may split one)


def _mutated(data: bytearray, head: int, mutations: list[tuple[str, float, int]]) -> bytes:
    """``data`` with each mutation applied past its first ``head`` bytes (kept: otherwise it is not the format)."""
    for kind, where, size in mutations:
        at = head + int(where * max(len(data) - head - 1, 1))
        if kind == "flip":
            data[at] ^= 0xFF
        elif kind == "zeros":
            data[at : at + size] = bytes(len(data[at : at + size]))
        elif kind == "cut":
            del data[max(at, head) :]
            break
        else:
            data[at:at] = bytes((at * 7 + i * 13) % 256 for i in range(size))
    return bytes(data)


@cache
def _clean_ulog() -> bytes:
    from ulog_bytes import VEHICLE_ATTITUDE, sensor_gyro_log

    b = sensor_gyro_log(200, dropouts={50: 12})
    b.format("vehicle_attitude", VEHICLE_ATTITUDE)
    b.subscribe("vehicle_attitude", 0, 1, VEHICLE_ATTITUDE)
    for i in range(0, 200, 10):
        b.sample(1, 1000 + 4000 * i, 1.0, 0.0, 0.0, 0.0)
    return b.bytes()


@fuzz
@given(mutations=st.lists(mutation, min_size=1, max_size=4))
def test_a_damaged_ulog_is_read_or_refused_in_one_line(mutations: list[tuple[str, float, int]]) -> None:
    stream = read_or_refuse(in_tmp("fuzz.ulg", _mutated(bytearray(_clean_ulog()), 16, mutations)))
    if stream is not None:
        assert stream.t_ns.size <= 200 + 2  # never more than was recorded (a flipped length may split one)


# --- the command line's options ------------------------------------------------------------------

# Values that have been tracebacks or silent wrong answers somewhere, or are near a parser's edge (\udcff:
# a byte that is not UTF-8 in argv, as Python decodes it).
OPTION_TEXTS = [
    "", " ", "nan", "inf", "-inf", "1e400", "1e300", "-1", "0", "-0", "5e-324", "1", "0.5", "1e9",
    "9223372036854775807", "9223372036854775808", "1,2", "1,2,3", "a,b,c", "nan,nan,nan", "inf,0,0",
    "1e308,1e308,1e308", "0,0,0,0", "1,0,0,0", "1,nan,0,0", "1,,2", ",", "1 2 3", "0x10", "1_000", "１", "é",
    "\x01", "\udcff", "a" * 300, "-", "all", "still", "0,1", "1,0", "quat", "quat,quat", "matrix/rk4/cubic", "static",
    "fit", "auto", "bias+scale", "0,0,90", "t_ns", "gx,gy,gz", "qw,qx,qy,qz", "x=1", "rate_hz=1", "seed=-1",
    "bias_rad_s=1e300,0,0", "t0_ns=9223372036854775807", "jitter=2", "frame=up",
]  # fmt: skip
OUTPUT_SUFFIXES = ["csv", "tum", "json", "parquet", "mcap", "png", "xyz", ""]
# Options left out: those that pick kernels (each combination compiles once, seconds on an empty cache),
# those that reach a cluster, a display or the renderer, and -q (added to every run).
UNFUZZED = {"--method", "--solver", "--omega", "--scheduler", "--workers", "-q", "--spawn", "--screenshot", "--at"}
PATH_OPTIONS = {"-o", "--report", "--json", "--csv", "--png", "--plot", "--rrd", "--reference-out", "--save"}


# What explains a drift, asked for together: a combination the options drawn one by one seldom make.
SCENARIOS = [
    [], [], ["--bias", "fit"], ["--bias", "fit", "--fit", "bias+scale"], ["--bias", "fit", "--fit", "full"],
    ["--bias", "fit", "--bias-drift", "1"], ["--time-offset", "auto"], ["--frame-rotation", "auto", "--bias", "fit"],
    ["--bias", "static"], ["--on-gap", "split"], ["--reference", "LOG"],
]  # fmt: skip


@cache
def _option_logs() -> dict[str, Path]:
    """The small logs the commands run on: a CSV of rates and one of delta angles, a bag, an MCAP file, a ULog."""
    from imuprop import simulate
    from imuprop.simulate.logs import write_log

    folder = Path(tempfile.mkdtemp(prefix="imuprop-fuzz-"))
    m = simulate.motion("euler-sine", rate_hz=100.0, duration_s=2.0, still_s=0.5)
    logs = {"csv": folder / "log.csv", "increments": folder / "increments.csv"}
    logs |= {"bag": folder / "log.bag", "mcap": folder / "log.mcap", "ulog": folder / "log.ulg"}
    for kind in ("csv", "increments", "bag", "mcap"):
        path = logs[kind]
        write_log(str(path), simulate.to_stream(m, source=str(path), increments=kind == "increments"))
    logs["ulog"].write_bytes(_clean_ulog())
    return logs


@st.composite
def command_line(draw: st.DrawFn) -> list[str]:
    """A command on a small log (or simulate's), with one to three of its options given odd values."""
    import click

    from imuprop.cli import cli

    name = draw(st.sampled_from(["compare", "integrate", "info", "noise", "simulate", "view"]))
    cmd = cli.get_command(click.Context(cli), name)
    assert cmd is not None
    folder = Path(tempfile.mkdtemp(prefix="imuprop-fuzz-"))
    args = [name, draw(st.sampled_from(["constant", "still", "coning"])), "-o", str(folder / "sim.csv")]
    if name != "simulate":
        log = str(draw(st.sampled_from(sorted(_option_logs().values()))))
        outputs = {"integrate": ["-o", str(folder / "out.csv")], "view": ["--save", str(folder / "out.rrd")]}
        args = [name, log, *outputs.get(name, [])]
        if name in ("compare", "integrate", "view"):
            args += [log if a == "LOG" else a for a in draw(st.sampled_from(SCENARIOS))]
    options = [p for p in cmd.params if isinstance(p, click.Option) and p.opts[0] not in UNFUZZED]
    for p in draw(st.lists(st.sampled_from(options), min_size=1, max_size=3, unique_by=lambda p: p.opts[0])):
        if p.is_flag:
            args.append(p.opts[0])
            continue
        if p.opts[0] in PATH_OPTIONS:
            value = str(folder / f"out.{draw(st.sampled_from(OUTPUT_SUFFIXES))}").rstrip(".")
        elif isinstance(p.type, click.Choice) and draw(st.booleans()):
            value = draw(st.sampled_from(list(p.type.choices)))
        else:
            value = draw(
                st.one_of(
                    st.sampled_from(OPTION_TEXTS),
                    st.floats().map(repr),
                    st.integers(-(2**70), 2**70).map(str),
                    st.text(st.characters(exclude_characters="\x00"), max_size=12),  # argv cannot hold NUL
                )
            )
        args += [p.opts[0], value]
    return [*args, *([] if name == "simulate" else ["-q"])]


@fuzz
@given(args=command_line())
@example(args=["compare", "LOG", "--time-offset", "auto", "--max-time-offset", "1e300", "-q"])  # an OverflowError
@example(args=["simulate", "still", "-o", "OUT.csv", "--param", "rate_hz=1"])  # a TypeError
@example(args=["info", "a" * 300 + ".csv", "-q"])  # ENAMETOOLONG from Path.exists()
@example(args=["compare", "INCREMENTS", "--time-offset", "auto", "-q"])  # a ValueError of the refusal's own
@example(args=["compare", "LOG", "--bias", "fit", "--bias-drift", "5e-324", "-q"])  # a ZeroDivisionError
def test_any_option_value_is_a_run_or_one_line_error(args: list[str]) -> None:
    from click.testing import CliRunner

    from imuprop.cli import cli

    folder = Path(tempfile.mkdtemp(prefix="imuprop-fuzz-"))
    logs = {"LOG": _option_logs()["csv"], "INCREMENTS": _option_logs()["increments"]}
    args = [str(logs[a]) if a in logs else str(folder / "out.csv") if a == "OUT.csv" else a for a in args]
    result = CliRunner().invoke(cli, args)
    if result.exception is not None and not isinstance(result.exception, SystemExit):
        raise result.exception
    assert result.exit_code in (0, 1, 2), result.stderr
    if result.exit_code == 1:
        lines = result.stderr.strip().splitlines()
        assert len(lines) == 1, result.stderr
        assert lines[0].startswith("Error: ")


# --- the library's entry points -------------------------------------------------------------------

# What a caller may pass for an option: right and wrong types, edge numbers, texts of other options.
LIBRARY_VALUES = [
    None, True, 0, 1, -1, 2**70, 1.5, float("nan"), float("inf"), 1e300, 5e-324, "", "x", "auto", "none", "fit",
    "static", "euler", "rk4", "zoh", "world", "never", "identity", "reference", "1,2,3", "1,0,0,0", [1, 2],
    [1, 0, 0, 0], (1.0, 2.0, 3.0), [[1, 0, 0, 0]], np.array([np.nan, 0.0, 0.0]), np.zeros((2, 2)),
    {"on_gap": "split"}, {"x": 1}, "bias+scale", "/nonexistent", "quat,matrix", ["quat", "matrix/rk4"], b"bytes",
]  # fmt: skip
LIBRARY_OPTIONS = {
    "integrate": ["method", "solver", "omega", "omega_frame", "bias", "initial", "renormalize", "gimbal_margin_deg"],
    "compare": ["runs", "reference", "bias", "initial", "align", "omega_frame", "renormalize", "gimbal_margin_deg",
                "time_offset_ns", "policy", "max_time_offset_ns", "frame_rotation", "fit", "bias_drift_s", "noise"],
}  # fmt: skip


@cache
def _library_streams() -> tuple[GyroStream, GyroStream]:
    from imuprop import simulate

    m = simulate.motion("euler-sine", rate_hz=100.0, duration_s=2.0)
    return simulate.to_stream(m), simulate.to_stream(m, increments=True)


@fuzz
@given(
    data=st.data(),
    name=st.sampled_from(sorted(LIBRARY_OPTIONS)),
    increments=st.booleans(),
)
@example(data=None, name="compare", increments=False)  # the pinned calls below
def test_any_option_value_of_the_library_is_a_result_or_one_imuprop_error(
    data: st.DataObject | None, name: str, increments: bool
) -> None:
    stream = _library_streams()[int(increments)]
    pinned: list[tuple[str, dict[str, object]]]
    if data is None:
        pinned = [  # each once a TypeError, ValueError, AttributeError or OverflowError
            ("compare", {"max_time_offset_ns": "none"}), ("compare", {"max_time_offset_ns": float("inf")}),
            ("compare", {"bias_drift_s": [1, 2]}), ("compare", {"noise": 1.5}), ("compare", {"policy": "x"}),
            ("compare", {"runs": ["quat", 5]}), ("integrate", {"initial": {"x": 1}}),
            ("integrate", {"gimbal_margin_deg": "5"}), ("compare", {"frame_rotation": b"bytes"}),
        ]  # fmt: skip
    else:
        keys = data.draw(st.lists(st.sampled_from(LIBRARY_OPTIONS[name]), min_size=1, max_size=3, unique=True))
        pinned = [(name, {k: data.draw(st.sampled_from(LIBRARY_VALUES)) for k in keys})]
    for call, kwargs in pinned:
        options: dict[str, object] = {"runs": "quat", **kwargs} if call == "compare" else kwargs
        message = None
        try:
            getattr(imuprop, call)(stream, **options)
        except ImuPropError as exc:
            message = str(exc)
        assert message is None or (message and "\n" not in message)


READ_OPTIONS = ["topic", "time_source", "time_col", "gyro_cols", "gyro_unit", "time_unit", "delimiter", "skip_rows",
                "input", "progress"]  # fmt: skip


@fuzz
@given(
    log=st.sampled_from(["csv", "bag", "mcap", "ulog"]),
    options=st.dictionaries(st.sampled_from(READ_OPTIONS), st.sampled_from(LIBRARY_VALUES), min_size=1, max_size=3),
)
@example(log="csv", options={"skip_rows": "3"})  # each of these once a TypeError or AttributeError
@example(log="csv", options={"time_unit": 1})
@example(log="csv", options={"gyro_cols": 5})
@example(log="mcap", options={"topic": np.zeros((2, 2))})
@example(log="ulog", options={"topic": True})
def test_any_reading_option_is_a_stream_or_one_imuprop_error(log: str, options: dict[str, object]) -> None:
    message = None
    try:
        imuprop.read(_option_logs()[log], **options)  # type: ignore[arg-type]
    except ImuPropError as exc:
        message = str(exc)
    assert message is None or (message and "\n" not in message)


def test_a_column_may_be_given_by_its_index_and_the_gyro_columns_as_text() -> None:
    path = _option_logs()["csv"]
    by_name = imuprop.read(path)
    for cols in ((1, 2, 3), "wx_rad_s,wy_rad_s,wz_rad_s"):
        stream = imuprop.read(path, time_col=0, gyro_cols=cols)  # type: ignore[arg-type]
        np.testing.assert_array_equal(stream.t_ns, by_name.t_ns)
        np.testing.assert_array_equal(stream.omega_b, by_name.omega_b)


# --- the corpus -----------------------------------------------------------------------------------


@pytest.mark.parametrize("entry", CORPUS, ids=[e.name for e in CORPUS])
def test_corpus_entry(entry: Entry, tmp_path: Path) -> None:
    path = tmp_path / entry.name
    path.write_bytes(entry.build())
    if entry.error is not None:
        with pytest.raises(ImuPropError, match=re.escape(entry.error)) as info:
            imuprop.read(path)
        assert "\n" not in str(info.value)
        return
    stream = imuprop.read(path)
    if entry.event is not None:
        assert entry.event in {e.kind for e in stream.events}
