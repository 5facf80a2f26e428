"""Stamps are exact and strict: int64 edges, signs, exponents and overlong cells."""

from __future__ import annotations

from decimal import ROUND_HALF_UP, Decimal
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from imuprop.cli import cli
from imuprop.errors import ConfigError, InputError
from imuprop.model import GyroStream, Trajectory, as_time_ns
from imuprop.options import parse_time_offset_ns
from imuprop.readers.stamps import MAX_NUMBER_CHARS, parse_time_ns
from imuprop.simulate import motion

MAX, MIN = 2**63 - 1, -(2**63)


def parse(cells: list[str], unit: str = "ns") -> list[int]:
    return parse_time_ns(np.array(cells), unit, Path("x.csv"), "t").tolist()  # type: ignore[no-any-return]


def exact(text: str, unit: str) -> int:
    digits = {"s": 9, "ms": 6, "us": 3, "ns": 0}[unit]
    return int(Decimal(text).scaleb(digits).quantize(Decimal(1), rounding=ROUND_HALF_UP))


@pytest.mark.parametrize(
    ("text", "unit"),
    [
        ("9223372036854775807", "ns"),
        ("-9223372036854775808", "ns"),
        ("9223372036.854775807", "s"),
        ("-9223372036.854775808", "s"),
        ("9223372036.8547758064", "s"),  # rounds down onto the limit
        ("0.0000000005", "s"),
        ("-0.0000000005", "s"),
        ("5e-10", "s"),
        ("-5e-10", "s"),
        ("+1.5", "ms"),
        ("1.5E+3", "us"),
        ("9.223372036854775807e18", "ns"),
        ("0e9999", "s"),
        ("1e-9999", "s"),
        (".5", "s"),
        ("7.", "s"),
    ],
)
def test_edge_stamps_parse_exactly(text: str, unit: str) -> None:
    assert parse([text], unit) == [exact(text, unit)]
    assert parse([text, "0"], unit)[0] == exact(text, unit)  # the same alone and among other rows


@pytest.mark.parametrize(
    ("text", "unit"),
    [
        ("9223372036854775808", "ns"),
        ("-9223372036854775809", "ns"),
        ("9223372036854775807.5", "ns"),  # the limit plus a fraction that rounds up: wrapped before
        ("9223372036.8547758075", "s"),
        ("-9223372036.8547758085", "s"),
        ("18446744073709551616", "ns"),
        ("99999999999999999999999", "ns"),
        ("9.3e18", "ns"),
        ("1e9999", "s"),
    ],
)
def test_stamps_outside_int64_are_errors(text: str, unit: str) -> None:
    with pytest.raises(InputError, match=r"data row 2 is outside the int64 ns range"):
        parse(["0", text], unit)


@pytest.mark.parametrize(
    "text",
    ["+-15000", "-+1", "--1", "++1", "1e+-5", "1e", "e5", "1e5.5", "1e99999", "1e999999", "1_000", "١٢", "0x10",
     "1 2", "nan", "inf", "-", ".", "", "1.2.3", "1e5e5", "²"],
)  # fmt: skip
def test_malformed_stamps_are_refused(text: str) -> None:
    with pytest.raises(InputError, match=r"expected a number, found .* in data row 2"):
        parse(["1", text])


def test_an_overlong_cell_is_refused_by_its_length() -> None:
    cell = "1" * (MAX_NUMBER_CHARS + 1)
    with pytest.raises(InputError, match=rf"at most {MAX_NUMBER_CHARS} characters, found {MAX_NUMBER_CHARS + 1}"):
        parse(["1", cell])
    with pytest.raises(InputError, match="data row 1"):
        parse(["0." + "0" * 10**6 + "1"], "s")


def test_the_command_line_refuses_a_stamp_that_wrapped(tmp_path: Path) -> None:
    log = tmp_path / "edge.csv"
    log.write_text("t_ns,gx_rad_s,gy_rad_s,gz_rad_s\n9223372036854775806,0,0,0\n9223372036854775807.5,0,0,0\n")
    res = CliRunner().invoke(cli, ["integrate", str(log), "--report", str(tmp_path / "r.json")])
    assert res.exit_code == 1
    assert res.stderr.strip().endswith("'9223372036854775807.5' in data row 2 is outside the int64 ns range")
    for cell in ("1e999999", "+-15000"):
        log.write_text(f"t_s,gx_rad_s,gy_rad_s,gz_rad_s\n0,0,0,0\n{cell},0,0,0\n")
        res = CliRunner().invoke(cli, ["info", str(log)])
        assert res.exit_code == 1
        assert len(res.stderr.strip().splitlines()) == 1
        assert "Traceback" not in res.stderr


@pytest.mark.parametrize(
    "text", ["+-1", "1_0", "1e99999", "1e999999", "9223372037", "-9223372037", "1" * 65, "١", "0x1", "nan"]
)
def test_time_offsets_are_strict(text: str) -> None:
    with pytest.raises(ConfigError, match=r"^time_offset"):
        parse_time_offset_ns(text)


@pytest.mark.parametrize(
    ("text", "ns"), [("-0.25", -250_000_000), ("9223372036.854775807", MAX), ("1.5e-3", 1_500_000)]
)
def test_time_offsets_parse_exactly(text: str, ns: int) -> None:
    assert parse_time_offset_ns(text) == ns


def test_stamps_whose_differences_overflow_are_refused() -> None:
    with pytest.raises(InputError, match="spanning less than 2"):
        as_time_ns(np.array([MIN, MAX]))
    with pytest.raises(InputError, match="within int64"):
        as_time_ns(np.array([0, 2**63], dtype=np.uint64))
    assert as_time_ns(np.array([MAX - 5, MAX])).tolist() == [MAX - 5, MAX]


def test_checked_stamps_are_not_checked_again_and_other_arrays_are() -> None:
    """A trajectory's stamps are its stream's array, returned as it is; an array of the same values is checked."""
    stamps = np.array([MIN + 5, 0], dtype=np.int64)
    checked = as_time_ns(stamps)
    assert as_time_ns(checked) is checked
    assert not checked.flags.writeable
    stream = GyroStream(checked, np.zeros((2, 3)), "log.csv", "csv")
    assert stream.t_ns is checked
    assert Trajectory(stream.t_ns, np.tile([1.0, 0.0, 0.0, 0.0], (2, 1)), "quat", "exp", "zoh").t_ns is checked
    assert as_time_ns(stamps) is not checked
    stamps[1] = MAX  # the caller's own array, written to: a new check refuses it
    with pytest.raises(InputError, match="spanning less than 2"):
        as_time_ns(stamps)


def test_an_offset_that_moves_the_reference_out_of_int64_is_an_error(tmp_path: Path) -> None:
    log = tmp_path / "log.csv"
    log.write_text("t_ns,gx_rad_s,gy_rad_s,gz_rad_s,qw,qx,qy,qz\n" + "".join(
        f"{9223372036854775000 + k * 100},0,0,0,1,0,0,0\n" for k in range(5)))  # fmt: skip
    res = CliRunner().invoke(
        cli, ["compare", str(log), "--reference", str(log), "--time-offset", "0.000001", "--runs", "quat"]
    )
    assert res.exit_code == 1
    assert "outside the int64 nanosecond range" in res.stderr


def test_simulated_stamps_that_would_overflow_are_refused() -> None:
    with pytest.raises(ConfigError, match="does not fit int64"):
        motion("constant", rate_hz=1e-6, duration_s=5e9, t0_ns=2**62)


def test_rows_past_the_first_block_are_named_by_their_own_number() -> None:
    cells = ["1"] * 100_000
    cells[70_001] = "+-1"
    with pytest.raises(InputError, match=r"in data row 70002$"):
        parse(cells)
    assert parse(["5"] * 100_000) == [5] * 100_000
