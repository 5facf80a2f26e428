"""Outputs never hurt inputs, are written whole or not at all, and stdout failures are one line."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
from collections.abc import Callable
from pathlib import Path

import pytest
from click.testing import CliRunner

from imuprop.cli import cli
from imuprop.errors import OutputError
from imuprop.outputs import atomic_open, atomic_path, check_output, check_outputs

ROOT = Path(__file__).resolve().parents[1]
CLI = [sys.executable, "-c", "from imuprop.cli import main; main()"]


def invoke(*args: str | Path) -> tuple[int, str, str]:
    result = CliRunner().invoke(cli, [str(a) for a in args], catch_exceptions=False)
    return result.exit_code, result.stdout, result.stderr


def simulate(path: Path, *extra: str) -> Path:
    code, _, err = invoke("simulate", "constant", "-o", path, "--rate", "100", "--duration", "2", *extra)
    assert code == 0, err
    return path


@pytest.fixture
def log(tmp_path: Path) -> Path:
    return simulate(tmp_path / "log.csv")


def env() -> dict[str, str]:
    return {**os.environ, "PYTHONPATH": str(ROOT)}


# Every option that writes a file, as the command line to run with LOG and OUT put in.
OUTPUT_OPTIONS: dict[str, Callable[[Path, Path], list[str | Path]]] = {
    "integrate -o .csv": lambda log, out: ["integrate", log, "-o", out.with_suffix(".csv")],
    "integrate -o .tum": lambda log, out: ["integrate", log, "-o", out.with_suffix(".tum")],
    "integrate -o .parquet": lambda log, out: ["integrate", log, "-o", out.with_suffix(".parquet")],
    "integrate -o .json": lambda log, out: ["integrate", log, "-o", out.with_suffix(".json")],
    "integrate -o .rrd": lambda log, out: ["integrate", log, "-o", out.with_suffix(".rrd")],
    "integrate --report": lambda log, out: ["integrate", log, "--report", out.with_suffix(".json")],
    "compare --report": lambda log, out: ["compare", log, "--report", out.with_suffix(".json")],
    "compare --rrd": lambda log, out: ["compare", log, "--rrd", out.with_suffix(".rrd")],
    "view --save": lambda log, out: ["view", log, "--save", out.with_suffix(".rrd"), "--no-spawn"],
    "view --screenshot": lambda log, out: ["view", log, "--screenshot", out.with_suffix(".png"), "--no-spawn"],
    "info --json": lambda log, out: ["info", log, "--json", out.with_suffix(".json")],
    "integrate -o .png": lambda log, out: ["integrate", log, "-o", out.with_suffix(".png")],
    "compare --plot": lambda log, out: ["compare", log, "--plot", out.with_suffix(".svg")],
    "integrate --reference-out": lambda log, out: ["integrate", log, "--reference-out", out.with_suffix(".tum")],
    "compare --reference-out": lambda log, out: ["compare", log, "--reference-out", out.with_suffix(".csv")],
    "noise --json": lambda log, out: ["noise", log, "--json", out.with_suffix(".json")],
    "noise --csv": lambda log, out: ["noise", log, "--csv", out.with_suffix(".csv")],
    "noise --png": lambda log, out: ["noise", log, "--png", out.with_suffix(".png")],
}


@pytest.mark.parametrize("link", ["symlink", "hardlink"])
@pytest.mark.parametrize("option", list(OUTPUT_OPTIONS))
def test_every_output_option_refuses_a_link_to_the_input(log: Path, tmp_path: Path, option: str, link: str) -> None:
    args = OUTPUT_OPTIONS[option](log, tmp_path / "out")
    out = Path(args[args.index(next(a for a in args if isinstance(a, Path) and a != log))])
    (os.symlink if link == "symlink" else os.link)(log, out)
    before = log.read_bytes()
    code, _, err = invoke(*args)
    assert code == 1, err
    assert "refusing to overwrite the input" in err
    assert len(err.strip().splitlines()) == 1
    assert log.read_bytes() == before
    assert out.exists()


def test_a_symlinked_folder_does_not_hide_the_input(log: Path, tmp_path: Path) -> None:
    alias = tmp_path / "alias"
    alias.symlink_to(tmp_path, target_is_directory=True)
    before = log.read_bytes()
    code, _, err = invoke("info", log, "--json", alias / "sub" / ".." / log.name)
    assert code == 1
    assert "refusing to overwrite" in err
    assert log.read_bytes() == before


def test_nothing_is_written_inside_a_bag_folder_that_is_read(tmp_path: Path) -> None:
    bag = simulate(tmp_path / "bag")
    meta = bag / "metadata.yaml"
    before = meta.read_bytes()
    for target in (meta, bag / "new.json"):
        code, _, err = invoke("info", bag, "--json", target)
        assert code == 1, err
        assert "refusing to overwrite the input" in err
    (db3,) = bag.glob("*.db3")
    code, _, err = invoke("info", db3, "--json", bag / "new.json")
    assert code == 1
    assert f"the bag folder {bag}" in err
    assert meta.read_bytes() == before
    assert not (bag / "new.json").exists()


@pytest.mark.parametrize(
    "outputs",
    [
        ["-o", "x.csv", "-o", "x.csv"],
        ["-o", "x.json", "--report", "x.json"],
        ["-o", "x.csv", "-o", "sub/../x.csv"],
        ["-o", "x.csv", "-o", "link.csv"],
        ["-o", "x.csv", "--reference-out", "x.csv"],
    ],
)
def test_an_output_given_twice_is_refused_before_any_work(log: Path, tmp_path: Path, outputs: list[str]) -> None:
    (tmp_path / "sub").mkdir()
    (tmp_path / "x.csv").write_text("old")
    (tmp_path / "link.csv").symlink_to(tmp_path / "x.csv")
    args = [str(tmp_path / a) if "." in a else a for a in outputs]
    code, _, err = invoke("integrate", log, *args)
    assert code == 1
    assert "given twice as an output" in err
    assert (tmp_path / "x.csv").read_text() == "old"


def test_view_refuses_one_path_for_two_outputs_and_check_output_keeps_its_signature(tmp_path: Path) -> None:
    with pytest.raises(OutputError, match="given twice"):
        check_outputs([(tmp_path / "a.rrd", (".rrd",), "--save"), (tmp_path / "a.rrd", (".rrd",), "--rrd")])
    assert check_output(tmp_path / "a.rrd", suffixes=(".rrd",), inputs=(None,), option="x") == tmp_path / "a.rrd"


def test_a_writer_through_a_symlink_replaces_the_target_and_keeps_the_link(log: Path, tmp_path: Path) -> None:
    real = tmp_path / "real.csv"
    real.write_text("old")
    link = tmp_path / "link.csv"
    link.symlink_to(real)
    code, _, err = invoke("integrate", log, "-o", link)
    assert code == 0, err
    assert link.is_symlink()
    assert real.read_text().startswith("t_ns,")


def test_a_failed_write_leaves_the_old_file_and_no_partial_one(tmp_path: Path) -> None:
    target = tmp_path / "out.csv"
    target.write_text("previous\n")
    os.chmod(target, 0o640)

    def fail() -> None:
        with atomic_open(target) as fh:
            fh.write("half")
            raise RuntimeError("disk gone")

    with pytest.raises(RuntimeError):
        fail()
    assert target.read_text() == "previous\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.csv"]
    with atomic_path(target) as tmp:
        assert tmp.parent == tmp_path
        assert tmp.suffix == ".csv"
        tmp.write_text("new\n")
    assert target.read_text() == "new\n"
    assert target.stat().st_mode & 0o777 == 0o640  # the replaced file's permissions
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.csv"]


def test_a_write_killed_midway_leaves_the_previous_file(log: Path, tmp_path: Path) -> None:
    out = tmp_path / "out.csv"
    out.write_text("previous\n")
    script = textwrap.dedent(
        f"""
        import sys, time
        import imuprop.writers.csv as w
        from imuprop.outputs import atomic_open

        def slow(path, cols, advance=None):
            with atomic_open(path) as fh:
                fh.write("t_ns,partial\\n")
                fh.flush()
                print("writing", flush=True)
                time.sleep(60)

        w.write_columns = slow
        sys.argv = ["imuprop", "integrate", {str(log)!r}, "-o", {str(out)!r}]
        from imuprop.cli import main
        main()
        """
    )
    proc = subprocess.Popen(
        [sys.executable, "-c", script], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env()
    )
    assert proc.stdout is not None
    assert proc.stdout.readline().strip() == "writing"
    assert any(p.name.startswith(".out.") for p in tmp_path.iterdir())  # the temporary file, being written
    proc.send_signal(signal.SIGTERM)
    proc.wait(timeout=30)
    assert proc.returncode == 128 + signal.SIGTERM
    assert out.read_text() == "previous\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["log.csv", "out.csv"]


def test_two_concurrent_writers_leave_one_complete_output(tmp_path: Path) -> None:
    logs = [simulate(tmp_path / f"log{k}.csv", "--duration", "20", "--param", f"rate_rad_s={k + 1}") for k in (0, 1)]
    expected = []
    for k, one in enumerate(logs):
        code, _, err = invoke("integrate", one, "-o", tmp_path / f"alone{k}.csv")
        assert code == 0, err
        expected.append((tmp_path / f"alone{k}.csv").read_bytes())
    assert expected[0] != expected[1]
    out = tmp_path / "out.csv"
    for _ in range(2):
        procs = [subprocess.Popen([*CLI, "integrate", str(one), "-o", str(out)], env=env()) for one in logs]
        assert [p.wait(timeout=300) for p in procs] == [0, 0]
        assert out.read_bytes() in expected
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]


def test_a_full_stdout_is_a_one_line_error(log: Path) -> None:
    for args in (["info", str(log)], ["compare", str(log), "--runs", "quat", "--report", "-"]):
        with open("/dev/full", "w") as full:
            proc = subprocess.run([*CLI, *args], check=False, stdout=full, stderr=subprocess.PIPE, text=True, env=env())
        assert proc.returncode == 1, proc.stderr
        assert (
            proc.stderr.strip().splitlines()[-1]
            == "Error: stdout: cannot write the output: no space left on the device; it is incomplete"
        )


def test_a_closed_pipe_is_a_one_line_error(log: Path) -> None:
    proc = subprocess.Popen(
        [*CLI, "compare", str(log), "--report", "-"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=env()
    )
    assert proc.stdout is not None
    assert proc.stderr is not None
    proc.stdout.close()  # as `| head` does once it has its lines
    err = proc.stderr.read().decode()
    assert proc.wait(timeout=120) == 1
    assert err.strip().splitlines()[-1:] == [
        "Error: stdout: cannot write the output: the reading end of the pipe was closed (broken pipe); it is incomplete"
    ]
