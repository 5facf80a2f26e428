"""Inputs that once hung, ran out of memory or ended in a traceback: each a one-line error naming its line."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from imuprop.readers.lines import MAX_CELL_CHARS, MAX_LINE_BYTES

ROOT = Path(__file__).resolve().parents[1]
CLI = [sys.executable, "-c", "from imuprop.cli import main; main()"]
HEADER = "t_s,gx_rad_s,gy_rad_s,gz_rad_s\n"


def rows(n: int) -> str:
    return "".join(f"{k * 0.01:.2f},0.1,0.2,0.3\n" for k in range(n))


# The command line after importing what reading a table loads, its address space then limited to what
# is mapped plus argv[1] bytes. Limiting the whole process instead made the outcome depend on where the
# limit fell among the libraries' own reservations (a limit that let a large table fail could stop a
# small one from loading Arrow, or not, by a few MiB either way).
_BUDGET_WRAPPER = """
import resource, sys
import numpy, pyarrow, pyarrow.compute, pyarrow.csv
from imuprop.cli import main
with open("/proc/self/status") as fh:
    mapped = next(int(line.split()[1]) * 1024 for line in fh if line.startswith("VmSize:"))
limit = mapped + int(sys.argv.pop(1))
resource.setrlimit(resource.RLIMIT_AS, (limit, limit))
main()
"""


def run(
    *args: str | Path, timeout: float = 120, budget_bytes: int | None = None, env: dict[str, str] | None = None
) -> subprocess.CompletedProcess[str]:
    command = CLI if budget_bytes is None else [sys.executable, "-c", _BUDGET_WRAPPER, str(budget_bytes)]
    # One malloc arena: a thread's own arena would reserve 64 MiB of address space, counted against the budget.
    env = {
        **os.environ,
        "PYTHONPATH": str(ROOT),
        **({} if budget_bytes is None else {"MALLOC_ARENA_MAX": "1"}),
        **(env or {}),
    }
    return subprocess.run(
        [*command, *map(str, args)],
        capture_output=True,
        text=True,
        timeout=timeout,  # a hang fails the test instead of blocking the suite
        env=env,
        stdin=subprocess.DEVNULL,
        check=False,
    )


def one_line_error(proc: subprocess.CompletedProcess[str]) -> str:
    assert proc.returncode == 1, proc.stderr
    assert "Traceback" not in proc.stderr
    assert "Exception ignored" not in proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    return lines[0]


@pytest.fixture
def log(tmp_path: Path) -> Path:
    path = tmp_path / "log.csv"
    path.write_text(HEADER + rows(50))
    return path


@pytest.mark.parametrize("command", ["info", "integrate"])
def test_a_named_pipe_is_refused_without_reading_it(tmp_path: Path, command: str) -> None:
    fifo = tmp_path / "pipe.csv"
    os.mkfifo(fifo)
    extra = ["--report", str(tmp_path / "r.json")] if command == "integrate" else []
    line = one_line_error(run(command, fifo, *extra, timeout=60))
    assert line == f"Error: {fifo}: expected the log as a regular file, found a named pipe (FIFO)"


def test_dev_zero_is_refused_as_a_log_and_as_a_reference(log: Path, tmp_path: Path) -> None:
    assert one_line_error(run("info", "/dev/zero", timeout=60)).endswith("found a character device")
    line = one_line_error(run("integrate", log, "--reference", "/dev/zero", "--report", tmp_path / "r.json"))
    assert line == "Error: /dev/zero: expected the reference as a regular file, found a character device"


def test_a_folder_where_a_file_is_expected(log: Path, tmp_path: Path) -> None:
    folder = tmp_path / "folder.csv"
    folder.mkdir()
    assert "found a directory without one" in one_line_error(run("info", folder))
    line = one_line_error(run("integrate", log, "--reference", folder, "--report", tmp_path / "r.json"))
    assert line == f"Error: {folder}: reference: expected a table file, found a folder"


@pytest.mark.parametrize("where", ["log", "output", "reference", "noise model"])
def test_a_name_too_long_for_the_system_is_a_one_line_error(log: Path, tmp_path: Path, where: str) -> None:
    long = tmp_path / ("a" * 300 + ".csv")  # a component past NAME_MAX: stat raises ENAMETOOLONG, not ENOENT
    args: dict[str, list[str | Path]] = {
        "log": ["info", long],
        "output": ["integrate", log, "-o", long],
        "reference": ["compare", log, "--reference", long],
        "noise model": ["compare", log, "--noise", long],
    }
    line = one_line_error(run(*args[where]))
    assert line.startswith(f"Error: {long}: ")
    assert "too long" in line


@pytest.mark.parametrize(
    ("variable", "value", "expected"),
    [
        ("NUMBA_NUM_THREADS", "0", "expected a positive number of threads"),  # numba's import raised
        ("NUMBA_DISABLE_JIT", "1", "imuprop's integration loops need numba's compiler"),  # no dispatchers
    ],
)
def test_a_numba_setting_the_kernels_cannot_run_under_is_a_one_line_error(
    log: Path, tmp_path: Path, variable: str, value: str, expected: str
) -> None:
    proc = run("integrate", log, "-o", tmp_path / "out.csv", env={variable: value})
    assert one_line_error(proc).startswith(f"Error: {variable}={value}: {expected}")
    assert not (tmp_path / "out.csv").exists()


def test_a_named_pipe_inside_a_bag_folder_is_refused(tmp_path: Path) -> None:
    bag = tmp_path / "bag"
    bag.mkdir()
    os.mkfifo(bag / "metadata.yaml")
    (bag / "bag_0.db3").write_bytes(b"")
    line = one_line_error(run("info", bag, timeout=60))
    assert line.endswith("metadata.yaml: expected the bag file as a regular file, found a named pipe (FIFO)")


def test_a_line_longer_than_a_block_is_named(tmp_path: Path) -> None:
    path = tmp_path / "long.csv"
    path.write_text(HEADER + rows(100) + "1," + "9" * (MAX_LINE_BYTES + 10) + ",0,0\n" + rows(10))
    line = one_line_error(run("info", path))
    assert line == f"Error: {path}: line 102: expected lines of at most {MAX_LINE_BYTES} bytes, found a longer one"


def test_a_row_of_ten_million_fields_is_named(tmp_path: Path) -> None:
    path = tmp_path / "wide.csv"
    path.write_text(HEADER + rows(30) + ",".join(["0"] * 10**7) + "\n")
    assert one_line_error(run("info", path)).startswith(f"Error: {path}: line 32: expected lines of at most")


def test_a_huge_cell_is_named_by_its_line(tmp_path: Path) -> None:
    path = tmp_path / "cell.csv"
    path.write_text(HEADER + rows(20) + "0.3," + "1" * (MAX_CELL_CHARS + 1) + ",0,0\n" + rows(5))
    line = one_line_error(run("info", path))
    assert line == (
        f"Error: {path}: line 22: expected a number of at most {MAX_CELL_CHARS} characters in field 2, "
        f"found {MAX_CELL_CHARS + 1}"
    )


@pytest.mark.parametrize(
    ("bad", "line"),
    [
        ("\r0.9,1,2\n", 23),  # a lone CR inside a line ends it, as it does for Arrow
        ("0.9,1,2\r\n", 22),  # CR LF is one line end
        ("\r\r0.9,1,2\r", 24),
    ],
    ids=["cr-inside", "crlf", "cr-only"],
)
def test_the_line_named_counts_a_lone_cr_as_a_line_end(tmp_path: Path, bad: str, line: int) -> None:
    """A refused table's lines are counted as the table is read: ended by \\n, \\r\\n or a lone \\r.

    With a byte that is not UTF-8 after it, the table is refused before its rows are checked, and the
    line at fault is found by reading the file again line by line (``readers.lines.first_problem``).
    """
    for tail in (b"", b"\x80"):
        path = tmp_path / f"cr{len(tail)}.csv"
        path.write_bytes((HEADER + rows(20)).encode() + bad.encode() + rows(3).encode() + tail)
        found = one_line_error(run("info", path))
        assert found == f"Error: {path}: line {line}: expected 4 fields as in the header, found 3: '0.9,1,2'"


@pytest.mark.parametrize(
    ("header", "odd"),
    [
        ("t_s,gx_rad_s,gy_rad_s,gz_rad_s,ax_m_s2,ay_m_s2,az_m_s2\n", "1e200,1e200,0"),  # accel with its unit
        ("t_s,gx_rad_s,gy_rad_s,gz_rad_s,ax,ay,az\n", "1e200,-1e300,inf"),  # accel whose unit is guessed
        ("t_s,gx_rad_s,gy_rad_s,gz_rad_s,qw,qx,qy,qz\n", "1e200,1e200,0,0"),  # the log's own reference
    ],
    ids=["accel", "accel-unitless", "reference"],
)
@pytest.mark.parametrize("command", ["info", "compare"])
def test_values_too_large_to_square_raise_no_numpy_warning(tmp_path: Path, header: str, odd: str, command: str) -> None:
    """Rows whose squares overflow are read as any other bad row, with no RuntimeWarning printed beside them.

    The command runs with numpy's warnings made errors, so one would be a traceback.
    """
    width = header.count(",") - 3
    normal = "0,0,9.81" if width == 3 else "1,0,0,0"

    log = tmp_path / "odd.csv"
    log.write_text(header + "".join(f"{k * 0.005:.3f},0,0,0.1,{odd if k == 100 else normal}\n" for k in range(400)))
    env = {**os.environ, "PYTHONPATH": str(ROOT), "PYTHONWARNINGS": "error::RuntimeWarning"}
    proc = subprocess.run([*CLI, command, str(log)], capture_output=True, text=True, env=env, timeout=120, check=False)
    assert "Traceback" not in proc.stderr
    assert "Warning" not in proc.stderr
    assert proc.returncode in (0, 1), proc.stderr
    if proc.returncode == 1:
        one_line_error(proc)


def test_binary_garbage_after_valid_rows_is_named_without_a_traceback(tmp_path: Path) -> None:
    path = tmp_path / "garbage.csv"
    rng = np.random.default_rng(5)
    noise = rng.integers(128, 256, 50_000, dtype=np.uint8).tobytes()  # never UTF-8: no byte below 0x80 leads
    path.write_bytes((HEADER + rows(10_000)).encode() + noise)
    line = one_line_error(run("info", path))
    assert line == f"Error: {path}: line 10002: expected UTF-8 text, found undecodable bytes at byte 1 of the line"
    assert line.isascii()


def test_a_header_wider_than_the_sniff_window_says_so(tmp_path: Path) -> None:
    path = tmp_path / "header.csv"
    width = 20_000
    path.write_text(",".join(f"c{i}" for i in range(width)) + "\n" + ",".join(["0"] * width) + "\n")
    line = one_line_error(run("info", path))
    assert "line 1: expected the header line within the first 65536 bytes, found it longer" in line


def test_a_csv_under_a_memory_limit_is_a_one_line_error(tmp_path: Path) -> None:
    t = np.arange(2_000_000, dtype=np.int64) * 5_000_000
    big, small = tmp_path / "big.csv", tmp_path / "small.csv"
    # Decimal seconds, read as text; gyro, accelerometer and a reference, so that reading needs the most.
    for path, n in ((big, t.size), (small, 100)):
        with path.open("w") as fh:
            fh.write("t_s,gx_rad_s,gy_rad_s,gz_rad_s,ax_m_s2,ay_m_s2,az_m_s2,qw,qx,qy,qz\n")
            rows = (f"{v // 10**9}.{v % 10**9:09d},0.125,-0.25,0.5,0,0,9.8,1,0,0,0" for v in t[:n].tolist())
            fh.write("\n".join(rows) + "\n")
    # 250 MiB of address space past the libraries': the small table reads in a few, the big one needs about 800.
    budget = 250 << 20
    assert run("info", small, budget_bytes=budget).returncode == 0
    line = one_line_error(run("info", big, budget_bytes=budget))
    assert line.startswith(f"Error: {big} (")
    assert "ran out of memory reading it" in line


@pytest.mark.parametrize("command", ["info", "integrate"])
def test_a_compiled_module_that_cannot_be_loaded_for_memory_is_a_one_line_error(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, command: str
) -> None:
    from click.testing import CliRunner

    from imuprop.cli import cli
    from imuprop.readers import tabular

    log = tmp_path / "log.csv"
    log.write_text(HEADER + rows(10))
    # what the loader says when the address space is spent as pyarrow.compute is first imported
    failed = ImportError(
        "/site-packages/pyarrow/_compute.cpython-311-x86_64-linux-gnu.so: failed to map segment from shared object",
        name="pyarrow._compute",
    )

    def no_memory(*_: object) -> None:
        raise failed

    monkeypatch.setattr(tabular, "read", no_memory)
    monkeypatch.setattr(tabular, "describe", no_memory)
    args = ["info", str(log)] if command == "info" else ["integrate", str(log), "-o", str(tmp_path / "t.csv")]
    done = CliRunner().invoke(cli, args)
    assert done.exit_code == 1
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1, done.stderr
    assert lines[0].startswith(
        f"Error: {log} (0.0 MiB on disk): ran out of memory reading it: cannot load pyarrow._compute"
    )
    assert "failed to map segment" in lines[0]
    # any other failed import is a bug, and stays one
    monkeypatch.setattr(tabular, "read", lambda *_: __import__("no_such_module_here"))
    assert isinstance(CliRunner().invoke(cli, ["integrate", str(log), "-o", str(tmp_path / "t.csv")]).exception,
                      ModuleNotFoundError)  # fmt: skip
