"""CSV tables read block by block: memory bounded by the outputs, floats as Python parses them, rows named."""

from __future__ import annotations

import gzip
import json
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pyarrow as pa
import pytest
from conftest import Terminal
from hypothesis import example, given, settings
from hypothesis import strategies as st

import imuprop
from imuprop import ordered
from imuprop.errors import InputError
from imuprop.readers import tabular
from imuprop.readers.stamps import parse_time_ns
from imuprop.readers.tabular import parse_arrow_float
from imuprop.simulate import motion, to_stream
from imuprop.simulate.logs import write_log

ROOT = Path(__file__).resolve().parents[1]

_MEASURE = """
import json, sys, tracemalloc
import pyarrow as pa
import imuprop
from imuprop.readers import tabular
tabular.BLOCK_BYTES = 1 << 18  # small beside the file, so that a bound of a few blocks says something
tracemalloc.start()
stream = imuprop.read(sys.argv[1])
peak = tracemalloc.get_traced_memory()[1]
out = stream.t_ns.nbytes + stream.omega_b.nbytes + stream.accel.nbytes
print(json.dumps({"peak": peak, "arrow": pa.default_memory_pool().max_memory(), "out": out,
                  "block": tabular.BLOCK_BYTES, "rows": int(stream.t_ns.size)}))
"""


def _write_table(path: Path, rows: int, seconds: bool, extra_digit: bool = False) -> None:
    """Stamps in integer ns or decimal seconds (with a tenth decimal, rounded off, when ``extra_digit``)."""
    rng = np.random.default_rng(1)
    t = 1_700_000_000_000_000_000 + np.arange(rows, dtype=np.int64) * 2_500_000
    values = rng.normal(size=(rows, 6)).tolist()
    unit = "s" if seconds else "ns"
    tail = "1" if extra_digit else ""
    with path.open("w") as fh:
        fh.write(f"time [{unit}],gx [rad/s],gy [rad/s],gz [rad/s],ax [m/s^2],ay [m/s^2],az [m/s^2]\n")
        for ti, row in zip(t.tolist(), values, strict=True):
            stamp = f"{ti // 10**9}.{ti % 10**9:09d}{tail}" if seconds else str(ti)
            fh.write(stamp + "," + ",".join(map(repr, row)) + "\n")


@pytest.mark.parametrize(
    ("seconds", "extra_digit"),
    [(True, True), (True, False), (False, False)],
    ids=["text-path", "decimal-seconds", "integer-ns"],
)
def test_reading_a_csv_peaks_at_its_outputs_and_a_few_blocks(tmp_path: Path, seconds: bool, extra_digit: bool) -> None:
    # Arrow's typed path (integer ns, decimal seconds) and the text path (a digit beyond the ns).
    path = tmp_path / "log.csv"
    _write_table(path, 100_000, seconds, extra_digit)
    proc = subprocess.run(
        [sys.executable, "-c", _MEASURE, str(path)],
        capture_output=True,
        text=True,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
        check=True,
        timeout=300,
    )
    got = json.loads(proc.stdout)
    assert got["rows"] == 100_000
    # Python and numpy allocations, and Arrow's (which tracemalloc does not see): twice the outputs
    # (the stream checks its stamps) and 16 blocks at most. The file is about 14 MB and the outputs
    # 5.6 MB; the file's text as numpy strings (4 bytes a character) would be 4 times the file.
    bound = 2 * got["out"] + 16 * got["block"]
    assert got["peak"] + got["arrow"] < bound, got
    assert bound < 1.2 * path.stat().st_size


@pytest.mark.parametrize("seconds", [True, False], ids=["decimal-seconds", "integer-ns"])
def test_a_table_read_in_blocks_is_the_table(tmp_path: Path, monkeypatch: pytest.MonkeyPatch, seconds: bool) -> None:
    path = tmp_path / "log.csv"
    _write_table(path, 3000, seconds=seconds)
    whole = imuprop.read(path)
    monkeypatch.setattr(tabular, "BLOCK_BYTES", 1000)  # about eight rows a block, parsed on two threads
    blocks = imuprop.read(path)
    np.testing.assert_array_equal(blocks.t_ns, whole.t_ns)
    np.testing.assert_array_equal(blocks.omega_b, whole.omega_b)
    expected = 1_700_000_000_000_000_000 + np.arange(3000, dtype=np.int64) * 2_500_000
    np.testing.assert_array_equal(blocks.t_ns, expected)
    monkeypatch.setattr(tabular, "load_typed_columns", lambda *args, **kwargs: None)
    text = imuprop.read(path)  # the strict text path, block by block
    np.testing.assert_array_equal(text.t_ns, expected)
    np.testing.assert_array_equal(text.omega_b, blocks.omega_b)
    np.testing.assert_array_equal(text.accel, blocks.accel)


def test_one_arrow_thread_parses_in_the_readers_thread(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import concurrent.futures

    path = tmp_path / "log.csv"
    _write_table(path, 3000, seconds=False)
    monkeypatch.setattr(tabular, "BLOCK_BYTES", 1000)
    threaded = imuprop.read(path)

    def no_pool(*args: object, **kwargs: object) -> None:
        raise AssertionError("a thread pool was started")

    monkeypatch.setenv("OMP_NUM_THREADS", "1")  # as in a Dask worker
    monkeypatch.setattr(concurrent.futures, "ThreadPoolExecutor", no_pool)
    inline = imuprop.read(path)
    np.testing.assert_array_equal(inline.t_ns, threaded.t_ns)
    np.testing.assert_array_equal(inline.omega_b, threaded.omega_b)


def test_arrows_quaternions_are_the_text_paths(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    # Normalised as each block is copied in (typed) or at the end (text): the same reference to the bit.
    path = tmp_path / "log.csv"
    write_log(path, to_stream(motion("coning", rate_hz=200.0, duration_s=20.0), source=str(path)))
    monkeypatch.setattr(tabular, "BLOCK_BYTES", 1 << 14)
    typed = imuprop.read(path)
    monkeypatch.setattr(tabular, "load_typed_columns", lambda *args, **kwargs: None)
    text = imuprop.read(path)
    assert typed.reference is not None
    assert text.reference is not None
    np.testing.assert_array_equal(typed.reference.t_ns, text.reference.t_ns)
    np.testing.assert_array_equal(typed.reference.quat_wxyz, text.reference.quat_wxyz)
    np.testing.assert_allclose(np.linalg.norm(typed.reference.quat_wxyz, axis=1), 1.0, rtol=0, atol=1e-15)


@pytest.mark.parametrize(
    ("sep", "lead", "tail"),
    [(" ", "", ""), ("  ", "", ""), (" \t", "", ""), ("\t", "", ""), ("   ", "  ", " \t")],
    ids=["space", "two", "tab-after-space", "tab", "aligned"],
)
def test_a_whitespace_table_reads_as_its_text_path_reads_it(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, sep: str, lead: str, tail: str
) -> None:
    # Single spaces are Arrow's typed columns as they are; runs of blanks, tabs and blanks at a line's ends
    # are made single spaces first. Either way the text path's numbers, to the bit.
    path = tmp_path / "log.txt"
    rows = [lead + sep.join([f"{k}.{k:09d}", repr(0.1 * k), "0.2", "-0.3"]) + tail for k in range(3000)]
    path.write_text("t_s gx_rad_s gy_rad_s gz_rad_s\n" + "\n".join(rows) + "\n")
    header = tabular.read_header(path)
    assert header.delimiter is None
    got = tabular.load_typed_columns(header, [header.columns[k] for k in range(4)], "s", [3])
    assert got is not None
    fast = imuprop.read(path, time_unit="s")
    monkeypatch.setattr(tabular, "load_typed_columns", lambda *args, **kwargs: None)
    text = imuprop.read(path, time_unit="s")
    np.testing.assert_array_equal(text.t_ns, np.arange(3000) * 1_000_000_001)
    np.testing.assert_array_equal(fast.t_ns, text.t_ns)
    np.testing.assert_array_equal(fast.omega_b, text.omega_b)


def _never_as_text(monkeypatch: pytest.MonkeyPatch) -> None:
    """Make reading a table by either text path fail the test."""
    for path in ("load_parsed_columns", "load_table_columns"):
        monkeypatch.setattr(tabular, path, lambda *args, **kwargs: pytest.fail("read as text"))


@pytest.mark.parametrize("newline", ["\n", "\r\n", "\r"], ids=["lf", "crlf", "cr"])
def test_an_aligned_table_after_single_spaced_blocks_is_still_arrows(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, newline: str
) -> None:
    # The first blocks single-spaced, then printf-aligned columns, lines of blanks and a blank-edged line:
    # the block Arrow refuses is made single-spaced, and every one after it; the text path is never taken.
    rng = np.random.default_rng(7)
    values = rng.normal(size=(4000, 3))
    lines = ["# an IMU log", "# t_ns wx_rad_s wy_rad_s wz_rad_s"]
    for k, (x, y, z) in enumerate(values.tolist()):
        t = 1_000_000 * k
        lines.append(f"{t} {x!r} {y!r} {z!r}" if k < 1500 else f"{t:>12d} {x:>24.17g}\t{y: .17g}  {z:.17g}  ")
        if k % 700 == 699:
            lines.append(" \t ")
    path = tmp_path / "aligned.txt"
    path.write_bytes(newline.join(lines).encode() + newline.encode())
    monkeypatch.setattr(tabular, "BLOCK_BYTES", 1 << 14)
    calls: list[int] = []
    single_spaced = tabular._single_spaced

    def counted(chunk: memoryview) -> memoryview | None:
        calls.append(len(chunk))
        return single_spaced(chunk)

    monkeypatch.setattr(tabular, "_single_spaced", counted)
    _never_as_text(monkeypatch)
    stream = imuprop.read(path)
    np.testing.assert_array_equal(stream.t_ns, np.arange(4000) * 1_000_000)
    np.testing.assert_array_equal(stream.omega_b[:1500], values[:1500])
    np.testing.assert_array_equal(stream.omega_b[1500:], [[float(f"{v:.17g}") for v in row] for row in values[1500:]])
    assert 0 < len(calls) < path.stat().st_size // (1 << 14)  # the single-spaced blocks were parsed as they are


def _spaced(text: str) -> str | None:
    """:func:`tabular._single_spaced` of ``text``, as text."""
    out = tabular._single_spaced(memoryview(text.encode()))
    return None if out is None else bytes(out).decode()


def _split_as_text(text: str) -> list[str]:
    """Each line of ``text`` as the whitespace text path reads it: cells joined by single spaces, "" for a comment."""
    lines = re.split(r"\r\n|\r|\n", text)
    return ["" if line.lstrip().startswith("#") else " ".join(line.split()) for line in lines]


@settings(max_examples=300, deadline=None)
@given(st.text(alphabet=" \t\n\r0123456789.-e#x", max_size=300))
@example("\r\t\n")
@example("# c\r\n  #\t1 2\n1  #\n")
@example("9939-e#3594\n#619 0\r5x##x1926#\r#6\n\t")
def test_a_block_made_single_spaced_splits_as_str_split_does(text: str) -> None:
    # Or, where its lines would not stay lines (a CR and an LF with only blanks or a comment between), None.
    out = _spaced(text)
    if re.search(r"\r(?:[ \t]+|[ \t]*#[^\r\n]*)\n", text):
        assert out is None
    else:
        assert out is not None
        assert re.split(r"\r\n|\r|\n", out) == _split_as_text(text)


@pytest.mark.parametrize("other", ["\x0b", "\x0c", "\x1c", "\x1d", "\x1e", "\x85", "\u2028", "\u2029"])
def test_a_comment_python_splits_into_lines_is_left_to_the_text_path(other: str) -> None:
    # str.splitlines ends a line there, so what follows would be a row: the block cannot be single-spaced.
    assert _spaced(f"1 2\n# a comment{other}3 4\n5  6\n") is None
    assert _spaced("1 2\n  # a comment from Zürich\n5  6\n") == "1 2\n\n5 6\n"


def test_blocks_refused_at_once_on_two_threads_are_each_made_single_spaced(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # Every block aligned: the first two fail together, and each is tried again single-spaced, whichever
    # thread says first that the table is aligned.
    rng = np.random.default_rng(11)
    values = rng.normal(size=(20000, 3))
    path = tmp_path / "aligned.txt"
    rows = (f"{k:>10d} {x:>24.17g} {y:>24.17g} {z:>24.17g}" for k, (x, y, z) in enumerate(values.tolist()))
    path.write_text("t_ns wx_rad_s wy_rad_s wz_rad_s\n" + "\n".join(rows) + "\n")
    monkeypatch.setattr(tabular, "BLOCK_BYTES", 1 << 18)
    monkeypatch.setattr(tabular, "PARSE_THREADS", 2)
    monkeypatch.setattr(ordered, "threads", lambda: 2)
    _never_as_text(monkeypatch)
    for _ in range(20):
        stream = imuprop.read(path)
        np.testing.assert_array_equal(stream.t_ns, np.arange(20000))
    np.testing.assert_array_equal(stream.omega_b, [[float(f"{v:.17g}") for v in row] for row in values])


def _python_split(monkeypatch: pytest.MonkeyPatch) -> None:
    """Make a whitespace table's text path the one that splits each line with ``str.split``."""

    def refuse(*args: object, **kwargs: object) -> tabular.Parsed:
        raise tabular._OtherWhitespaceError

    monkeypatch.setattr(tabular, "load_parsed_columns", refuse)


def _aligned_rows(values: np.ndarray, nan_every: int = 0) -> list[str]:
    """printf-aligned rows of ``values`` ``(N, 3)`` after integer-ns stamps, a NaN cell every ``nan_every`` rows."""
    rows = []
    for k, row in enumerate(values.tolist()):
        cells = ["nan" if nan_every and k % nan_every == 3 and j == 1 else f"{v:.17g}" for j, v in enumerate(row)]
        rows.append(f"{k * 2_500_000:>14d} " + " ".join(f"{c:>24s}" for c in cells) + "  ")
    return rows


def test_an_aligned_table_with_nan_cells_reads_by_blocks_as_python_splits_it(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # A stamp with an exponent sends the table to its text path; there its blocks are single-spaced for
    # Arrow's string columns, with the numbers (NaN cells too) of the path that splits every line in Python.
    values = np.random.default_rng(5).normal(size=(6000, 3))
    path = tmp_path / "aligned.txt"
    rows = _aligned_rows(values, 500)
    rows[5000] = rows[5000].replace(f"{5000 * 2_500_000:>14d}", f"{'1.25e10':>14s}")
    path.write_text("# t_ns wx_rad_s wy_rad_s wz_rad_s\n" + "\n".join(rows) + "\n# end\n")
    monkeypatch.setattr(tabular, "BLOCK_BYTES", 1 << 15)
    assert tabular.load_typed_columns(tabular.read_header(path), tabular.read_header(path).columns, "ns", [3]) is None
    monkeypatch.setattr(tabular, "load_table_columns", lambda *args, **kwargs: pytest.fail("split by Python"))
    blocks = imuprop.read(path)
    monkeypatch.undo()
    _python_split(monkeypatch)
    python = imuprop.read(path)
    np.testing.assert_array_equal(blocks.t_ns, np.arange(6000) * 2_500_000)
    np.testing.assert_array_equal(blocks.t_ns, python.t_ns)
    np.testing.assert_array_equal(blocks.omega_b, python.omega_b)  # NaN where NaN
    assert np.isnan(blocks.omega_b[3::500, 1]).all()
    assert np.isfinite(np.delete(blocks.omega_b, np.s_[3::500], axis=0)).all()


@pytest.mark.parametrize("fault", ["short-row", "cut-last", "not-a-number"])
def test_an_aligned_tables_faults_are_named_as_python_splitting_names_them(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, fault: str
) -> None:
    values = np.random.default_rng(6).normal(size=(3000, 3))
    rows = _aligned_rows(values, 700)
    if fault == "short-row":
        rows[2000] = rows[2000][:60]
    elif fault == "cut-last":
        rows[-1] = rows[-1][:50]
    else:
        rows[2500] = rows[2500].replace("e", "E+", 1).replace(".", "..", 1)
    path = tmp_path / "aligned.txt"
    path.write_text("t_ns wx_rad_s wy_rad_s wz_rad_s\n" + "\n".join(rows) + "\n")
    monkeypatch.setattr(tabular, "BLOCK_BYTES", 1 << 15)

    def outcome() -> str:
        try:
            stream = imuprop.read(path)
        except InputError as exc:
            return str(exc)
        return repr([e.detail for e in stream.events]) + repr(stream.omega_b[-3:].tolist())

    blocks = outcome()
    _python_split(monkeypatch)
    python = outcome()
    assert blocks == python
    if fault == "short-row":
        assert "line 2002: expected 4 fields as in the header, found 3" in blocks
    elif fault == "cut-last":
        assert "the last line (3001) was cut short" in blocks
    else:
        assert "in data row 2501" in blocks


@pytest.mark.parametrize("other", ["\x1f", "\u00a0", "\u3000"])
def test_a_whitespace_table_with_whitespace_arrow_does_not_split_at_is_split_by_python(
    tmp_path: Path, other: str
) -> None:
    # str.split splits at these and Arrow does not: the table is read by the path that splits in Python.
    rows = [f"{k}{other}0.5 nan {k}.25" for k in range(40)]
    path = tmp_path / "odd.txt"
    path.write_text("t_ns wx_rad_s wy_rad_s wz_rad_s\n" + "\n".join(rows) + "\n", encoding="utf-8")
    stream = imuprop.read(path)
    np.testing.assert_array_equal(stream.t_ns, np.arange(40))
    np.testing.assert_array_equal(stream.omega_b[:, 2], np.arange(40) + 0.25)


def test_a_whitespace_table_with_comment_lines_is_arrows(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    # Comment lines among the rows (a pause, a header repeated as a comment) no longer send the table to text.
    rng = np.random.default_rng(3)
    values = rng.normal(size=(3000, 3))
    lines = ["# t_ns wx_rad_s wy_rad_s wz_rad_s"]
    for k, row in enumerate(values.tolist()):
        lines.append(f"{k * 1000} " + " ".join(map(repr, row)))
        if k % 1000 == 999:
            lines.append("  # t_ns wx_rad_s wy_rad_s wz_rad_s (logger restarted)")
    path = tmp_path / "log.txt"
    path.write_text("\n".join(lines) + "\n")
    monkeypatch.setattr(tabular, "BLOCK_BYTES", 1 << 14)
    _never_as_text(monkeypatch)
    stream = imuprop.read(path)
    np.testing.assert_array_equal(stream.t_ns, np.arange(3000) * 1000)
    np.testing.assert_array_equal(stream.omega_b, values)


_RATES_HEADER = "t_ns,wx_rad_s,wy_rad_s,wz_rad_s"


def _commented_csv(
    path: Path, rows: int, comments: dict[int, str], newline: str = "\n", header: str = _RATES_HEADER
) -> np.ndarray:
    """A CSV of ``rows`` rows (integer ns, three rates) with ``comments[k]`` written before row k; the rates."""
    values = np.random.default_rng(5).normal(size=(rows, 3))
    lines = ["# recorded by a logger", header]
    for k, row in enumerate(values.tolist()):
        if k in comments:
            lines.append(comments[k])
        lines.append(f"{k * 1000}," + ",".join(map(repr, row)))
    path.write_text(newline.join(lines) + newline)
    return values


@pytest.mark.parametrize("newline", ["\n", "\r\n", "\r"], ids=["lf", "crlf", "cr"])
def test_a_csv_with_comment_rows_among_its_rows_is_arrows(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, newline: str
) -> None:
    # A logger's restart, a note, a header repeated as a comment: rows the text path skips, skipped by Arrow too.
    comments = {5: "# restart", 700: "   #\tnote, with a comma", 1400: "#t_ns,wx,wy", 2100: "#", 2999: "# last,,,,,"}
    path = tmp_path / "log.csv"
    values = _commented_csv(path, 3000, comments, newline)
    monkeypatch.setattr(tabular, "BLOCK_BYTES", 1 << 13)
    with monkeypatch.context() as m:
        _never_as_text(m)
        stream = imuprop.read(path)
    np.testing.assert_array_equal(stream.t_ns, np.arange(3000) * 1000)
    np.testing.assert_array_equal(stream.omega_b, values)
    monkeypatch.setattr(tabular, "load_typed_columns", lambda *args, **kwargs: None)
    text = imuprop.read(path)
    np.testing.assert_array_equal(text.t_ns, stream.t_ns)
    np.testing.assert_array_equal(text.omega_b, stream.omega_b)


@pytest.mark.parametrize(
    "comment",
    ["#1,2,3,4", "\x0c# form feed first", "# caf\u00e9", '# "quoted"'],
    ids=["table-width", "other-whitespace", "non-ascii", "quote"],
)
def test_a_comment_row_arrow_might_read_otherwise_is_left_to_the_text_path(tmp_path: Path, comment: str) -> None:
    # Not made empty: the block goes to the text path, which reads or refuses it as it always did.
    path = tmp_path / "log.csv"
    _commented_csv(path, 50, {20: comment})
    assert tabular._uncommented(memoryview(path.read_bytes()), ",", 4, 2) is None
    if comment == "#1,2,3,4":  # of the table's width: a data row, and not a number
        with pytest.raises(InputError, match=r"column 't_ns'.*'#1'"):
            imuprop.read(path)
    else:
        stream = imuprop.read(path)
        assert stream.t_ns.size == 50


def test_a_quoted_header_leaves_the_comment_rows_under_it_to_arrow(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    path = tmp_path / "log.csv"
    values = _commented_csv(path, 300, {100: "# restart"}, header='"t_ns","wx_rad_s","wy_rad_s","wz_rad_s"')
    _never_as_text(monkeypatch)
    stream = imuprop.read(path)
    np.testing.assert_array_equal(stream.omega_b, values)


def test_only_the_comment_rows_of_a_block_are_made_empty() -> None:
    text = "t,a,b\n# head,1\n1,2,3\n  # c\r\n4,5,6\r#,,,\r7,8,9\n#x,y,z\n# end"
    bare = tabular._uncommented(memoryview(text.encode()), ",", 3, 2)
    assert bare is not None
    # "# head,1" is before the data (line 2) and "#x,y,z" has the table's width: both left; the others emptied,
    # their line ends kept.
    assert bytes(bare).decode() == "t,a,b\n# head,1\n1,2,3\n\r\n4,5,6\r\r7,8,9\n#x,y,z\n"


def test_a_block_of_many_comment_rows_is_read_as_text(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    # Past MAX_COMMENT_ROWS comment rows a block is the text path's, which skips them as quickly; the same arrays.
    path = tmp_path / "log.csv"
    values = _commented_csv(path, 400, {k: f"# note {k}" for k in range(0, 400, 2)})
    monkeypatch.setattr(tabular, "MAX_COMMENT_ROWS", 150)
    assert tabular._uncommented(memoryview(path.read_bytes()), ",", 4, 2) is None
    monkeypatch.setattr(tabular, "MAX_COMMENT_ROWS", 250)
    assert tabular._uncommented(memoryview(path.read_bytes()), ",", 4, 2) is not None
    monkeypatch.setattr(tabular, "MAX_COMMENT_ROWS", 150)
    stream = imuprop.read(path)
    np.testing.assert_array_equal(stream.omega_b, values)


def _lines_of(text: str) -> list[str]:
    r"""The lines of ``text`` as Arrow and the text path see them: ended by \n, \r or \r\n."""
    return re.split(r"\r\n|\r|\n", text)


@settings(max_examples=300, deadline=None)
@given(st.text(alphabet=',# \t\n\r0123456789x"', max_size=300), st.integers(0, 3))
@example("1,2,3\r# a\n#,,\r\n", 0)
@example("#\r\n", 1)
def test_a_blocks_comment_rows_and_only_they_are_made_empty(text: str, first: int) -> None:
    width = 3
    lines = _lines_of(text)

    def comment(k: int, line: str) -> bool:
        return k >= first and line.lstrip(" \t").startswith("#") and line.count(",") + 1 != width

    bare = tabular._uncommented(memoryview(text.encode()), ",", width, first)
    if bare is None:  # none to empty, or a quote among the rows, which might join lines
        assert not any(comment(k, line) for k, line in enumerate(lines)) or '"' in "".join(lines[first:])
        return
    # Arrow skips empty lines: the rows it reads are the lines left, in order. A comment emptied between a
    # CR and an LF takes its line with it (CR LF is one line end); the lines before ``first`` stay as they were.
    got = _lines_of(bytes(bare).decode())
    assert [x for x in got if x] == [x for k, x in enumerate(lines) if x and not comment(k, x)]
    assert got[:first] == lines[:first]


def test_a_low_row_estimate_grows_the_outputs(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    # Long lines first, short ones after: the estimate from the first lines is too small.
    path = tmp_path / "log.csv"
    rows = [f"{k},{0.1:.70f},0.2,0.3" for k in range(100)] + [f"{k},1,2,3" for k in range(100, 6000)]
    path.write_text("t_ns,gx_rad_s,gy_rad_s,gz_rad_s\n" + "\n".join(rows) + "\n")
    monkeypatch.setattr(tabular, "_SAMPLE_BYTES", 4096)
    monkeypatch.setattr(tabular, "BLOCK_BYTES", 4096)
    assert tabular._row_estimate(tabular.read_header(path)) < 6000
    stream = imuprop.read(path)
    np.testing.assert_array_equal(stream.t_ns, np.arange(6000))
    assert stream.omega_b[0].tolist() == [0.1, 0.2, 0.3]
    assert stream.omega_b[-1].tolist() == [1.0, 2.0, 3.0]


@pytest.mark.parametrize("sep", [",", "  "], ids=["csv", "aligned"])
def test_nan_and_empty_cells_are_arrows_and_the_text_paths_nan(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, sep: str
) -> None:
    # A sensor's dropouts written as nan (any case or sign), or as empty cells in a CSV: the typed path
    # takes them as nulls, NaN where the text path reads NaN; the other numbers to the bit.
    spellings = ["nan", "NaN", "-nan", "+NAN", *([""] if sep == "," else [])]
    values = np.random.default_rng(9).normal(size=(5000, 3))
    cells = [[repr(v) for v in row] for row in values.tolist()]
    for k in range(7, 5000, 211):
        cells[k][k % 3] = spellings[k % len(spellings)]
    path = tmp_path / "log.txt"
    path.write_text(
        "t_ns,gx_rad_s,gy_rad_s,gz_rad_s\n".replace(",", sep)
        + "".join(sep.join([str(k * 1000), *row]) + "\n" for k, row in enumerate(cells))
    )
    monkeypatch.setattr(tabular, "BLOCK_BYTES", 1 << 15)
    with monkeypatch.context() as mp:
        _never_as_text(mp)
        typed = imuprop.read(path)
    monkeypatch.setattr(tabular, "load_typed_columns", lambda *args, **kwargs: None)
    text = imuprop.read(path)
    np.testing.assert_array_equal(typed.t_ns, text.t_ns)
    np.testing.assert_array_equal(typed.omega_b, text.omega_b)  # NaN where NaN
    assert np.isnan(typed.omega_b).sum() == len(range(7, 5000, 211))


@pytest.mark.parametrize("cell", ["nan(1)", "NA", "1_0.5"])
def test_a_number_arrow_reads_as_python_does_not_is_the_text_paths_call(tmp_path: Path, cell: str) -> None:
    # Arrow's typed columns read nan(1) as NaN; Python refuses it, so the table is read as text.
    path = tmp_path / "log.csv"
    lines = [f"{k},0.1,{cell if k == 1499 else '0.2'},0.3" for k in range(2000)]
    path.write_text("t_ns,gx_rad_s,gy_rad_s,gz_rad_s\n" + "\n".join(lines) + "\n")
    if cell == "1_0.5":
        assert imuprop.read(path).omega_b[1499, 1] == 10.5  # Python's float reads digit groups
        return
    with pytest.raises(
        InputError, match=rf"column 'gy_rad_s': expected numbers, found '{re.escape(cell)}' in data row 1500"
    ):
        imuprop.read(path)


@pytest.mark.parametrize("suffix", [".csv", ".csv.gz"])
@pytest.mark.parametrize(
    ("cell", "message"),
    [
        ("1" * 2000, "line 1501: expected a number of at most 1024 characters in field 3"),
        ("9" * (5 << 20), "line 1501: expected lines of at most"),
    ],
    ids=["long-cell", "long-line"],
)
def test_an_integer_ns_table_refuses_an_overlong_cell_or_line(
    tmp_path: Path, suffix: str, cell: str, message: str
) -> None:
    # As the text path does: Arrow would read the cell as a number (inf).
    lines = [f"{k},0.1,{cell if k == 1499 else '0.2'},0.3" for k in range(2000)]
    text = ("t_ns,gx_rad_s,gy_rad_s,gz_rad_s\n" + "\n".join(lines) + "\n").encode()
    path = tmp_path / f"log{suffix}"
    path.write_bytes(gzip.compress(text, compresslevel=1) if suffix.endswith(".gz") else text)
    with pytest.raises(InputError, match=message):
        imuprop.read(path)


stamp_text = st.one_of(
    st.builds(
        lambda sign, whole, frac: f"{sign}{whole}.{frac}",
        st.sampled_from(["", "-", "+"]),
        st.one_of(st.integers(0, 10**11).map(str), st.text("0", max_size=70)),
        st.text("0123456789", max_size=12),
    ),
    st.text("0123456789.+-eE ", min_size=1, max_size=70),
    st.builds(  # exponent notation, numpy's and MATLAB's: the exponent of 1 to 5 digits
        lambda sign, whole, frac, e, esign, exp: f"{sign}{whole}.{frac}{e}{esign}{exp}",
        st.sampled_from(["", "-", "+"]),
        st.integers(0, 10**6).map(str),
        st.text("0123456789", max_size=20),
        st.sampled_from(["e", "E"]),
        st.sampled_from(["", "-", "+"]),
        st.text("0123456789", min_size=1, max_size=5),
    ),
)


@settings(max_examples=300, deadline=None)
@given(stamps=st.lists(stamp_text, min_size=1, max_size=12), unit=st.sampled_from(["s", "ms", "us"]))
# Arrow reads these; the strict parse refuses the first two (a long exponent, a long cell) and the third (int64).
@example(stamps=["1.5", "1e00003"], unit="s")
@example(stamps=["0" * 70 + "1.5"], unit="s")
@example(stamps=["9223372036.854775808"], unit="s")
@example(stamps=["-9223372036.854775808", "1.000000000", "2.0000000000"], unit="s")
def test_arrows_decimal_stamps_are_the_strict_parse_or_left_to_it(
    tmp_path_factory: pytest.TempPathFactory, stamps: list[str], unit: str
) -> None:
    path = tmp_path_factory.mktemp("stamps") / "log.csv"
    path.write_text(f"t [{unit}],gx [rad/s],gy [rad/s],gz [rad/s]\n" + "".join(f"{t},0.1,0.2,0.3\n" for t in stamps))
    header = tabular.read_header(path)
    cols = [header.columns[k] for k in range(4)]
    typed = tabular.load_typed_columns(header, cols, unit, [3])
    if typed is None:
        return  # the text path reads it, strictly
    expected = parse_time_ns(np.array(stamps), unit, path, "t")  # raises if Arrow took what the strict parse refuses
    assert typed.t_ns.tolist() == expected.tolist()


@settings(max_examples=300, deadline=None)
@given(
    stamps=st.lists(st.one_of(stamp_text, stamp_text.map(lambda t: f" {t}  ")), min_size=1, max_size=12),
    unit=st.sampled_from(["s", "ms", "us", "ns"]),
)
@example(stamps=["1.5", " 2.25 ", "+3", "-4.000000001"], unit="s")
@example(stamps=["1.5", "2.0000000005"], unit="s")  # a tenth decimal: rounded by the strict parse
@example(stamps=["12", "1e3", ""], unit="ns")
def test_the_text_paths_stamps_are_the_strict_parse_whichever_reads_them(
    tmp_path_factory: pytest.TempPathFactory, stamps: list[str], unit: str
) -> None:
    # A NaN cell sends the table to its text path, where Arrow's exact decimal parse takes plain stamps and
    # leaves the rest to the strict parse: the same stamps, or the same error, as the strict parse alone.
    path = tmp_path_factory.mktemp("stamps") / "log.csv"
    rows = "".join(f"{t},nan,0.2,0.3\n" for t in stamps)
    path.write_text(f"t [{unit}],gx [rad/s],gy [rad/s],gz [rad/s]\n" + rows)

    def outcome() -> object:
        try:
            return imuprop.read(path).t_ns.tolist()
        except InputError as exc:
            return str(exc)

    both = outcome()
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(tabular, "_decimal_ns", lambda *args: None)
        strict = outcome()
    assert both == strict


def test_stamps_in_exponent_notation_are_arrows_and_the_strict_parse(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # numpy.savetxt's and MATLAB's %.16e seconds: read by the typed path (the strict parse took 0.5 ms a row).
    t_ns = 1_400_000_000_000_000_000 + np.arange(3000, dtype=np.int64) * 5_000_100
    stamps = [f"{t * 1e-9:.16e}" for t in t_ns.tolist()]
    path = tmp_path / "log.csv"
    path.write_text("t [s],gx [rad/s],gy [rad/s],gz [rad/s]\n" + "".join(f"{t},0.1,0.2,0.3\n" for t in stamps))
    with monkeypatch.context() as mp:
        _never_as_text(mp)
        typed = imuprop.read(path)
    strict = parse_time_ns(np.array(stamps), "s", path, "t")
    np.testing.assert_array_equal(typed.t_ns, strict)
    assert np.abs(typed.t_ns - t_ns).max() < 1000  # float64 seconds near 1.4e9 s: a quarter µs a step
    # numpy.savetxt's default, %.18e: seconds since boot carry 16 decimals, rounded to the ns as the strict
    # parse rounds them (half away from zero), in decimal arithmetic.
    since_boot = [f"{t:.18e}" for t in (np.arange(3000) * 0.005 + 123.456).tolist()]
    path.write_text("t [s],gx [rad/s],gy [rad/s],gz [rad/s]\n" + "".join(f"{t},0.1,0.2,0.3\n" for t in since_boot))
    with monkeypatch.context() as mp:
        _never_as_text(mp)
        typed = imuprop.read(path)
    np.testing.assert_array_equal(typed.t_ns, parse_time_ns(np.array(since_boot), "s", path, "t"))
    # A stamp that needs rounding (a 10th decimal once scaled) or a 5-digit exponent: the strict parse's.
    for cell, expected in (("1.4000000000000000001e+09", 1_400_000_000_000_000_000), ("1.5e00001", None)):
        path.write_text(f"t [s],gx [rad/s],gy [rad/s],gz [rad/s]\n{cell},0.1,0.2,0.3\n2e9,0.1,0.2,0.3\n")
        if expected is None:
            with pytest.raises(InputError, match="expected a number"):
                imuprop.read(path)
        else:
            assert imuprop.read(path).t_ns[0] == expected


def test_px4_integer_stamps_are_scaled_exactly(tmp_path: Path) -> None:
    path = tmp_path / "LOG_sensor_combined_0.csv"
    top = 2**63 // 1000
    rows = [f"{t},0.1,0.2,0.3" for t in (0, 5, top - 1)]
    path.write_text("timestamp,gyro_rad[0],gyro_rad[1],gyro_rad[2]\n" + "\n".join(rows) + "\n")
    assert imuprop.read(path).t_ns.tolist() == [0, 5000, (top - 1) * 1000]
    path.write_text(path.read_text() + f"{top + 1},0.1,0.2,0.3\n")
    with pytest.raises(InputError, match="outside the int64 ns range"):
        imuprop.read(path)


def _table_with(path: Path, row: int, line: str) -> None:
    lines = [f"{1000 + k}.5,0.1,0.2,0.3" for k in range(2000)]
    lines[row - 1] = line
    path.write_text("t [s],gx [rad/s],gy [rad/s],gz [rad/s]\n" + "\n".join(lines) + "\n")


@pytest.mark.parametrize(
    ("line", "expected"),
    [
        ("1500.5,0.1,zero,0.3", "column 'gy [rad/s]': expected numbers, found 'zero' in data row 1500"),
        ("15x0.5,0.1,0.2,0.3", "time column 't [s]': expected a number, found '15x0.5' in data row 1500"),
        ("1500.5,0.1,0.2", "line 1501: expected 4 fields as in the header, found 3"),
    ],
)
def test_a_fault_in_a_later_block_names_its_row(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, line: str, expected: str
) -> None:
    path = tmp_path / "log.csv"
    _table_with(path, 1500, line)
    monkeypatch.setattr(tabular, "BLOCK_BYTES", 512)
    with pytest.raises(InputError, match=expected.replace("[", r"\[").replace("]", r"\]")):
        imuprop.read(path)


def _bits(values: np.ndarray) -> list[int]:
    return values.astype(np.float64).view(np.int64).tolist()  # type: ignore[no-any-return]


@settings(max_examples=300, deadline=None)
@given(st.lists(st.floats(allow_nan=False), min_size=1, max_size=50))
def test_arrow_floats_are_pythons_to_the_bit(values: list[float]) -> None:
    texts = [repr(v) for v in values] + [f"{v:.25e}" for v in values] + [f"{v:.3g}" for v in values]
    got = parse_arrow_float(pa.array(texts), Path("x.csv"), "g")
    assert _bits(got) == _bits(np.array([float(t) for t in texts]))


@settings(max_examples=300, deadline=None)
@given(
    st.lists(
        st.tuples(st.integers(0, 10**30), st.integers(0, 10**30), st.integers(-330, 310), st.sampled_from("+- ")),
        min_size=1,
        max_size=30,
    )
)
def test_long_decimals_round_as_python_rounds(parts: list[tuple[int, int, int, str]]) -> None:
    # Digits beyond double precision, halfway cases and subnormals: correctly rounded on both sides.
    texts = [f"{sign.strip()}{i}.{f}e{e}" for i, f, e, sign in parts]
    got = parse_arrow_float(pa.array(texts), Path("x.csv"), "g")
    assert _bits(got) == _bits(np.array([float(t) for t in texts]))


def test_what_arrow_reads_differently_goes_the_python_way() -> None:
    got = parse_arrow_float(pa.array(["1_000", " 2.5 ", "", "NaN", "-inf"]), Path("x.csv"), "g")
    assert got[:2].tolist() == [1000.0, 2.5]
    assert np.isnan(got[2:4]).all()
    assert got[4] == -np.inf
    with pytest.raises(InputError, match=r"found 'nan\(1\)' in data row 12"):
        parse_arrow_float(pa.array(["1", "nan(1)"]), Path("x.csv"), "g", first_row=10)


@pytest.mark.parametrize("newline", ["\n", "\r\n", "\r"], ids=["lf", "crlf", "cr"])
@pytest.mark.parametrize("block", [997, 1 << 22], ids=["small-blocks", "one-block"])
def test_every_line_ending_is_cut_between_blocks(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, newline: str, block: int
) -> None:
    # A block ends at its last line end, \n or \r: a \r\n split between two blocks leaves an empty line.
    path = tmp_path / "log.csv"
    rows = [f"{k},{0.001 * k!r},0.2,-0.3" for k in range(3000)]
    path.write_bytes(newline.join(["t_ns,gx_rad_s,gy_rad_s,gz_rad_s", *rows, ""]).encode())
    monkeypatch.setattr(tabular, "BLOCK_BYTES", block)
    stream = imuprop.read(path)
    np.testing.assert_array_equal(stream.t_ns, np.arange(3000))
    np.testing.assert_array_equal(stream.omega_b[:, 0], [float(repr(0.001 * k)) for k in range(3000)])


@pytest.mark.parametrize("end", [b"\n", b"\r"], ids=["lf", "cr"])
@pytest.mark.parametrize("at", [0, 1, 511, 512, 1023, 5000, 6900])
def test_a_line_of_the_cell_limit_is_seen_wherever_it_falls(at: int, end: bytes) -> None:
    # Lines of 100 bytes pass; one of 1024 bytes or more (here 1100 and its neighbours' ends) never does.
    line = b"x" * 99 + end
    assert tabular._short_lines(memoryview(line * 80), 1024)
    data = bytearray(line * 80)
    data[at : at + 1100] = b"y" * 1100
    assert not tabular._short_lines(memoryview(bytes(data[:8000])), 1024)


@pytest.mark.parametrize("suffix", [".csv", ".csv.gz", ".csv.zst"])
@pytest.mark.parametrize(
    "case",
    [(False, ","), (True, ","), (False, "   "), (True, "   ")],
    ids=["typed", "read-again-as-text", "aligned-typed", "aligned-read-again-as-text"],
)
def test_a_table_read_draws_a_bar_that_ends_full(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, terminal: Terminal, suffix: str, case: tuple[bool, str]
) -> None:
    text_path, sep = case  # sep: a comma, or the blanks of aligned columns
    rows = [f"{k * 5_000_000},{0.001 * k!r},0.2,-0.3" for k in range(20_000)]
    if text_path:  # an exponent in the last block: Arrow's typed columns leave the table to the text path
        rows[-3] = "9.9985e10,0.1,0.2,-0.3"
    body = "\n".join(["t_ns,gx_rad_s,gy_rad_s,gz_rad_s", *rows, ""]).replace(",", sep).encode()
    path = tmp_path / f"log{suffix}"
    if suffix == ".csv.gz":
        body = gzip.compress(body)
    elif suffix == ".csv.zst":
        import zstandard

        body = zstandard.ZstdCompressor().compress(body)
    path.write_bytes(body)
    monkeypatch.setattr(tabular, "BLOCK_BYTES", 1 << 14)
    stream = imuprop.read(path, progress=True)
    np.testing.assert_array_equal(stream.t_ns, np.arange(20_000) * 5_000_000)
    drawn = terminal.draws()
    assert all(d.startswith(f"reading {path.name} [") for d in drawn)
    passes = [[d for d in drawn if d.endswith(" s") == first] for first in (True, False)]
    if not text_path:
        assert passes[1] == []
    else:
        assert all(d.endswith(" s again, as text") for d in passes[1])
    for shown in passes if text_path else passes[:1]:
        shares = [terminal.share(d) for d in shown]
        assert len(shares) > 3  # drawn as it went
        assert shares == sorted(shares)  # never back within a pass
    assert terminal.share(drawn[-1]) == 100  # the last pass ends full
    assert terminal.getvalue().endswith("\n")
    terminal.clear()
    imuprop.read(path)
    assert terminal.getvalue() == ""
