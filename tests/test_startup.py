"""The first minute: help without the numerical libraries, a notice before compiling, timings in the report."""

from __future__ import annotations

import json
import os
import pty
import select
import subprocess
import sys
import time
from pathlib import Path

import pytest
from conftest import Terminal

ROOT = Path(__file__).resolve().parents[1]
HEAVY = ("numpy", "numba", "rosbags", "mcap", "rerun", "pyarrow")
# Runs the CLI, then prints which heavy modules were imported when it exited (click exits through SystemExit).
_WRAPPER = """
import atexit, sys
atexit.register(lambda: print("LOADED", sorted(m for m in {heavy!r} if m in sys.modules)))
from imuprop.cli import main
sys.argv = ["imuprop", *sys.argv[1:]]
main()
"""


@pytest.mark.parametrize(
    "args", [["--help"], ["integrate", "--help"], ["compare", "--help"], ["view", "--help"], ["--version"]]
)
def test_help_and_version_load_no_numerical_library(args: list[str]) -> None:
    code = _WRAPPER.format(heavy=HEAVY)
    done = subprocess.run([sys.executable, "-c", code, *args], capture_output=True, text=True, check=True, cwd=ROOT)
    assert done.stdout.strip().splitlines()[-1] == "LOADED []"
    assert "Usage" in done.stdout or "version" in done.stdout


def test_version_is_the_installed_packages() -> None:
    from importlib.metadata import version

    import imuprop

    command = [sys.executable, "-m", "imuprop.cli", "--version"]
    done = subprocess.run(command, capture_output=True, text=True, check=True)
    assert done.stdout == f"imuprop, version {version('imuprop')}\n"
    assert imuprop.__version__ == version("imuprop")


def _run_on_terminal(
    args: list[str], env: dict[str, str], cli: tuple[str, ...] = ("-m", "imuprop.cli")
) -> tuple[int, str]:
    """Run ``python CLI ARGS`` with stderr on a pseudo-terminal; returns (exit code, what the terminal showed)."""
    master, slave = pty.openpty()
    proc = subprocess.Popen(
        [sys.executable, *cli, *args],
        stdin=subprocess.DEVNULL,
        stdout=subprocess.DEVNULL,
        stderr=slave,
        cwd=ROOT,
        env=env,
    )
    os.close(slave)
    shown = b""
    deadline = time.monotonic() + 600
    while time.monotonic() < deadline:
        ready, _, _ = select.select([master], [], [], 0.5)
        if ready:
            try:
                chunk = os.read(master, 4096)
            except OSError:  # the terminal closed with the process
                break
            if not chunk:
                break
            shown += chunk
        elif proc.poll() is not None:
            break
    os.close(master)
    return proc.wait(), shown.decode("utf-8", "replace")


@pytest.fixture
def empty_cache(tmp_path: Path) -> dict[str, str]:
    return {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "numba-cache")}


def test_a_compile_is_announced_on_a_terminal(tmp_path: Path, empty_cache: dict[str, str]) -> None:
    args = ["integrate", "sample_data/coning.csv", "--report", str(tmp_path / "r.json")]
    code, shown = _run_on_terminal(args, empty_cache)
    assert code == 0, shown
    assert f"compiling the quat/exp/cubic integrator once; cached in {tmp_path / 'numba-cache'}" in shown
    # The compile is the compile stage's, before the run: the run's stage is its integration alone.
    timings = json.loads((tmp_path / "r.json").read_text())["timings_s"]
    assert timings["compile"] > 5 * timings["integrate quat/exp/cubic"]
    # Now cached: said no more.
    code, shown = _run_on_terminal(args, empty_cache)
    assert code == 0, shown
    assert "compiling" not in shown


# The CLI, and on exit how numba came by the Euler and quaternion kernels in this process.
_STATS_WRAPPER = """
import atexit, sys
def said():
    from imuprop.kernels import euler, quat
    for name, k in (("euler", euler.forward), ("quat", quat.product)):
        hits, misses = sum(k.stats.cache_hits.values()), sum(k.stats.cache_misses.values())
        sys.stderr.write(f"{name} hits={hits} misses={misses}\\n")
atexit.register(said)
from imuprop.cli import main
sys.argv = ["imuprop", *sys.argv[1:]]
main()
"""


def test_runs_with_no_kernel_in_common_compile_in_two_processes(tmp_path: Path, empty_cache: dict[str, str]) -> None:
    report = tmp_path / "r.json"
    args = ["compare", "sample_data/coning.csv", "--runs", "quat/exp/zoh,euler/forward/zoh", "--report", str(report)]
    code, shown = _run_on_terminal(args, empty_cache, ("-c", _STATS_WRAPPER))
    assert code == 0, shown
    assert f"compiling the quat/exp/zoh integrator once; cached in {tmp_path / 'numba-cache'}" in shown
    assert "compiling the euler/forward/zoh integrator once, in a second process" in shown
    # This process compiled the quaternion's kernels and loaded the Euler ones the other compiled.
    assert "quat hits=0 misses=1" in shown
    assert "euler hits=1 misses=0" in shown
    first = json.loads(report.read_text())
    assert first["timings_s"]["compile"] > 0
    # Everything cached now: nothing compiled, nothing said, the same figures.
    code, shown = _run_on_terminal(args, empty_cache, ("-c", _STATS_WRAPPER))
    assert code == 0, shown
    assert "compiling" not in shown
    assert "euler hits=1 misses=0" in shown
    assert "quat hits=1 misses=0" in shown
    assert [r["drift"] for r in json.loads(report.read_text())["runs"]] == [r["drift"] for r in first["runs"]]


def test_a_bias_fit_compiles_its_run_here_while_a_second_process_compiles_the_others(
    tmp_path: Path, empty_cache: dict[str, str]
) -> None:
    report = tmp_path / "r.json"
    args = ["integrate", "sample_data/coning.csv", "--method", "euler", "--solver", "forward", "--bias", "fit"]
    code, shown = _run_on_terminal([*args, "-o", str(tmp_path / "t.csv"), "--report", str(report)], empty_cache,
                                   ("-c", _STATS_WRAPPER))  # fmt: skip
    assert code == 0, shown
    # One run only, but the fit integrates quat/exp/cubic first: the Euler run's kernels go to the other process.
    assert "compiling the euler/forward/zoh integrator once, in a second process" in shown
    assert "quat hits=0 misses=1" in shown
    assert "euler hits=1 misses=0" in shown
    assert json.loads(report.read_text())["bias"]["mode"] == "fit"


def test_a_second_process_that_fails_leaves_the_compile_here(tmp_path: Path, empty_cache: dict[str, str]) -> None:
    report = tmp_path / "r.json"
    args = ["compare", "sample_data/coning.csv", "--runs", "quat/exp/zoh,euler/forward/zoh", "--report", str(report)]
    failing = _STATS_WRAPPER.replace(
        "from imuprop.cli import main", "sys.executable = '/bin/false'\nfrom imuprop.cli import main"
    )
    code, shown = _run_on_terminal(args, empty_cache, ("-c", failing))
    assert code == 0, shown
    assert "euler hits=0 misses=1" in shown  # compiled here after all, and said so
    assert f"compiling the euler/forward/zoh integrator once; cached in {tmp_path / 'numba-cache'}" in shown
    labels = [f"{r['method']}/{r['solver']}/{r['omega']}" for r in json.loads(report.read_text())["runs"]]
    assert labels == ["quat/exp/zoh", "euler/forward/zoh"]


def test_the_shares_of_a_compile_have_no_kernel_in_common(empty_cache: dict[str, str]) -> None:
    code = (
        "from imuprop.integration import compile_shares as s\n"
        "print(s(['quat/exp/cubic', 'matrix/exp/cubic', 'euler/rk4/cubic'], 2000, 'every'))\n"
        "print(s(['quat/exp/cubic', 'quat/rk4/cubic'], 2000, 'every'))\n"  # the product in common
        "print(s(['quat/exp/zoh', 'euler/rk4/zoh'], 300_000, 'every'))\n"  # long enough to split: the join too
        "print(s(['quat/exp/zoh', 'euler/rk4/zoh'], 300_000, 'never'))\n"
        # A bias fit integrates quat/exp/cubic here first: its kernels count here, and so do runs sharing one.
        "print(s(['euler/rk4/cubic'], 2000, 'every', ['quat/exp/cubic']))\n"
        "print(s(['matrix/exp/cubic'], 2000, 'every', ['quat/exp/cubic']))\n"
        "print(s(['euler/rk4/zoh', 'quat/exp/zoh'], 2000, 'every', ['quat/exp/cubic']))\n"
        "print(s(['euler/rk4/zoh', 'quat/exp/zoh'], 2000, 'every'))\n"
        # Runs that share everything send their join to the second process, where it outweighs its start.
        "print(s(['quat/exp/zoh'], 300_000, 'every'))\n"
        "print(s(['quat/exp/cubic', 'quat/rk4/cubic'], 300_000, 'every'))\n"
        "print(s(['matrix/forward/zoh'], 300_000, 'every'))\n"  # two kernels, and two to join them
        "print(s(['quat/exp/zoh'], 300_000, 'every', ['quat/exp/zoh']))\n"  # a fit's run: it may split here
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, env=empty_cache)
    assert done.stdout.splitlines() == [
        "(['quat/exp/cubic', 'matrix/exp/cubic'], ['euler/rk4/cubic'])",
        "(['quat/exp/cubic', 'quat/rk4/cubic'], [])",
        "(['quat/exp/zoh/split'], ['euler/rk4/zoh'])",
        "(['quat/exp/zoh/split'], ['euler/rk4/zoh'])",
        "([], ['euler/rk4/cubic'])",
        "(['matrix/exp/cubic'], [])",
        "(['quat/exp/zoh'], ['euler/rk4/zoh'])",
        "(['euler/rk4/zoh'], ['quat/exp/zoh'])",
        "(['quat/exp/zoh'], ['quat/exp/zoh/join'])",
        "(['quat/exp/cubic', 'quat/rk4/cubic'], ['quat/exp/cubic/join'])",
        "(['matrix/forward/zoh/split'], [])",
        "(['quat/exp/zoh/split'], [])",
    ]


@pytest.mark.parametrize(
    ("label", "joins"),
    [("quat/exp/zoh/join", ["join"]), ("matrix/forward/zoh/join", ["chain_forward_raw", "join_raw"])],
)
def test_a_join_alone_is_compiled_for_the_run_that_splits(
    empty_cache: dict[str, str], label: str, joins: list[str]
) -> None:
    """``…/join`` compiles what splitting adds and nothing else; a split run then compiles none of it again."""
    compile_join = f"from imuprop.integration import compile_runs; compile_runs([{label!r}])"
    subprocess.run([sys.executable, "-c", compile_join], check=True, env=empty_cache)
    m, s, o, _ = label.split("/")
    look = (
        "from imuprop import propagate\n"
        "from imuprop.kernels import is_cached\n"
        "from imuprop.options import Method, OmegaModel, Solver\n"
        f"p = propagate.plan(Method({m!r}), Solver({s!r}), OmegaModel({o!r}))\n"
        "print(sorted(k.py_func.__name__ for k in p.used(300_000, 1) if is_cached(k)))\n"
        "from imuprop.integration import compile_runs\n"
        f"compile_runs(['{m}/{s}/{o}/split'])\n"
        "print(sorted(k.py_func.__name__ for k in p.used(300_000, 1)[len(p.kernels) :] if k.stats.cache_misses))\n"
    )
    done = subprocess.run([sys.executable, "-c", look], check=True, env=empty_cache, capture_output=True, text=True)
    cached, compiled_again = done.stdout.splitlines()
    assert cached == str(sorted(joins))
    assert compiled_again == "[]"


def test_no_notice_when_piped_or_quiet(tmp_path: Path, empty_cache: dict[str, str]) -> None:
    args = ["integrate", "sample_data/coning.csv", "--method", "euler", "--report", str(tmp_path / "r.json")]
    command = [sys.executable, "-m", "imuprop.cli", *args]
    piped = subprocess.run(command, check=False, capture_output=True, text=True, cwd=ROOT, env=empty_cache)
    assert piped.returncode == 0, piped.stderr
    assert "compiling" not in piped.stderr
    for quiet in (["--quiet", *args], [*args, "-q"]):
        code, shown = _run_on_terminal(quiet, {**empty_cache, "NUMBA_CACHE_DIR": str(tmp_path / "other")})
        assert code == 0, shown
        assert "compiling" not in shown
        assert "[" not in shown  # nor any progress bar


def test_the_report_times_every_stage_within_the_wall_time(tmp_path: Path) -> None:
    report = tmp_path / "r.json"
    out = tmp_path / "t.csv"
    args = ["integrate", "sample_data/coning.csv", "-o", str(out), "--report", str(report)]
    start = time.perf_counter()
    subprocess.run([sys.executable, "-m", "imuprop.cli", *args], check=True, capture_output=True, cwd=ROOT)
    wall = time.perf_counter() - start
    timings = json.loads(report.read_text())["timings_s"]
    # The command line looks up its runs' kernels (and compiles what the cache lacks) in a stage of its own.
    stages = ["read", "reference", "compile", "quality", "align and bias", "integrate quat/exp/cubic", "metrics"]
    assert list(timings) == [*stages, "report", f"write {out}"]
    assert all(v >= 0.0 for v in timings.values())
    assert sum(timings.values()) <= wall


# The CLI, saying as each run's stage starts which of the kernels it uses on the log's 2.64e5 samples
# (the joins too: long enough to be split) this process has not loaded yet.
_LOADED_WRAPPER = """
import sys
from imuprop import progress, propagate
from imuprop.options import Method, OmegaModel, Solver
stage = progress.Stopwatch.stage
def checked(self, name):
    if name.startswith("integrate "):
        p = propagate.plan(*(t(v) for t, v in zip((Method, Solver, OmegaModel), name.split(" ")[1].split("/"))))
        kernels = p.used(263_999, 1)
        assert len(kernels) > len(p.kernels) or p.method is Method.EULER  # the runs that can split do
        sys.stderr.write(f"{name}: not loaded {[k.py_func.__name__ for k in kernels if not k.overloads]}\\n")
    return stage(self, name)
progress.Stopwatch.stage = checked
from imuprop.cli import main
sys.argv = ["imuprop", *sys.argv[1:]]
main()
"""


@pytest.mark.parametrize(
    "runs",
    [
        ["quat/exp/cubic", "matrix/forward/zoh", "euler/forward/zoh"],  # a quaternion join, a matrix one, none
        ["quat/exp/cubic"],  # its join compiled in the second process
    ],
    ids=["three runs", "one run"],
)
def test_a_runs_stage_starts_with_its_kernels_loaded(
    tmp_path: Path, empty_cache: dict[str, str], runs: list[str]
) -> None:
    """Compiled here, in a second process or by an earlier command: loaded in the compile stage, not in the run's."""
    log = tmp_path / "long.csv"  # 2.64e5 samples: the quaternion run is split and joined
    simulate = ["simulate", "coning", "--duration", "1320", "-o", str(log)]
    subprocess.run([sys.executable, "-m", "imuprop.cli", *simulate], check=True, capture_output=True)
    args = ["compare", str(log), "--runs", ",".join(runs), "--report", str(tmp_path / "r.json")]
    for _ in ("empty cache", "cache filled"):
        command = [sys.executable, "-c", _LOADED_WRAPPER, *args]
        done = subprocess.run(command, capture_output=True, text=True, env=empty_cache, check=False)
        assert done.returncode == 0, done.stderr
        said = [ln for ln in done.stderr.splitlines() if ": not loaded" in ln]
        assert said == [f"integrate {run}: not loaded []" for run in runs]


def test_compare_times_each_run(tmp_path: Path) -> None:
    report = tmp_path / "r.json"
    args = ["compare", "sample_data/euler_sine.csv", "--runs", "quat,euler/forward", "--report", str(report)]
    subprocess.run([sys.executable, "-m", "imuprop.cli", *args], check=True, capture_output=True, cwd=ROOT)
    timings = json.loads(report.read_text())["timings_s"]
    assert {"integrate quat/exp/cubic", "integrate euler/forward/zoh"} <= set(timings)


# Runs the CLI (or, with LIBRARY, the same run through the library) after PRELUDE, then says whether
# numba loaded its registries and, if so, whether scipy.linalg and cffi were imported and what they
# learnt of BLAS and of CFFI; whether numba colours its error messages, and whose is the method that
# types a call (numba's, or imuprop's remembering the scalar signatures).
_PROBE_WRAPPER = """
import atexit, sys
{prelude}
def said():
    from numba.core import errors
    from numba.core.types.functions import BaseFunction
    loaded = "numba.np.arraymath" in sys.modules
    if loaded:
        import numba.np.arraymath
        from numba.core.typing import cffi_utils
        probes = ["BLAS", "scipy.linalg" in sys.modules, numba.np.arraymath._HAVE_BLAS,
                  "CFFI", "cffi" in sys.modules, cffi_utils.SUPPORTED]
    else:
        probes = ["no registries"]
    print(*probes, type(errors.termcolor()).__name__, BaseFunction.get_call_type.__module__)
atexit.register(said)
if sys.argv[1] == "LIBRARY":
    import imuprop
    imuprop.integrate(imuprop.read(sys.argv[2]), solver="forward", omega="zoh")
elif sys.argv[1] == "WORKER":  # as a worker of the embedded cluster runs a log
    from imuprop.batch import process_log
    from imuprop.logrun import LogOptions
    from imuprop.options import parse_runs
    assert process_log(sys.argv[2], LogOptions(), parse_runs("quat/forward/zoh"), own_process=True).error is None
else:
    from imuprop.cli import main
    sys.argv = ["imuprop", *sys.argv[1:]]
    main()
"""


OURS, NUMBAS = "imuprop.kernels", "numba.core.types.functions"  # whose method types a call
_RUN = ["--method", "quat", "--solver", "forward", "--omega", "zoh"]  # the cheapest run to compile


def _probed(tmp_path: Path, prelude: str, mode: str, env: dict[str, str]) -> str:
    """What :data:`_PROBE_WRAPPER` says after running ``mode`` (``cli``, ``WORKER``, ``LIBRARY``) on a bundled log."""
    log = "sample_data/coning.csv"
    args = ["integrate", log, *_RUN, "-q", "-o", str(tmp_path / "t.csv")] if mode == "cli" else [mode, log]
    code = _PROBE_WRAPPER.format(prelude=prelude)
    env = {k: v for k, v in env.items() if k != "NUMBA_DISABLE_ERROR_MESSAGE_HIGHLIGHTING"}
    done = subprocess.run(
        [sys.executable, "-c", code, *args], capture_output=True, text=True, check=True, cwd=ROOT, env=env
    )
    return done.stdout.strip().splitlines()[-1]


@pytest.mark.parametrize(
    ("prelude", "mode", "expected"),
    [
        # the command line: neither probe, no colour, the scalar signatures kept
        ("", "cli", f"BLAS False False CFFI False False NOPColorScheme {OURS}"),
        ("import scipy.linalg", "cli", f"BLAS True True CFFI False False NOPColorScheme {OURS}"),  # a free probe
        ("import cffi", "cli", f"BLAS False False CFFI True True NOPColorScheme {OURS}"),
        ("import numba", "cli", f"BLAS False False CFFI False False HighlightColorScheme {OURS}"),  # colours as set
        ("", "WORKER", f"BLAS False False CFFI False False NOPColorScheme {OURS}"),  # a worker of the embedded cluster
        ("", "LIBRARY", f"BLAS True True CFFI True True HighlightColorScheme {NUMBAS}"),  # numba as it is
    ],
)
def test_the_command_line_skips_numbas_probes_and_the_library_does_not(
    tmp_path: Path, empty_cache: dict[str, str], prelude: str, mode: str, expected: str
) -> None:
    pytest.importorskip("scipy.linalg")  # without SciPy, cffi or colorama there is nothing to skip
    pytest.importorskip("cffi")
    pytest.importorskip("colorama")
    assert _probed(tmp_path, prelude, mode, empty_cache) == expected  # an empty cache: the run compiles


@pytest.mark.parametrize(
    ("mode", "expected"),
    [
        ("cli", f"no registries NOPColorScheme {OURS}"),
        ("WORKER", f"no registries NOPColorScheme {OURS}"),
        ("LIBRARY", f"BLAS True True CFFI True True HighlightColorScheme {NUMBAS}"),  # numba as it is
    ],
)
def test_the_command_line_loads_cached_kernels_without_numbas_registries(
    tmp_path: Path, empty_cache: dict[str, str], mode: str, expected: str
) -> None:
    pytest.importorskip("scipy.linalg")
    pytest.importorskip("cffi")
    pytest.importorskip("colorama")
    first = _probed(tmp_path, "", mode, empty_cache)
    assert "BLAS" in first  # the first run compiled, so numba loaded its registries
    assert _probed(tmp_path, "", mode, empty_cache) == expected


def test_skipping_the_probes_changes_no_output(tmp_path: Path, empty_cache: dict[str, str]) -> None:
    pytest.importorskip("scipy.linalg")
    other = {**empty_cache, "NUMBA_CACHE_DIR": str(tmp_path / "other-cache")}
    written: list[bytes] = []
    # compiled with the probes skipped, then loaded from that cache alone; compiled with numba's probes made
    for prelude, env in (("", empty_cache), ("", empty_cache), ("import scipy.linalg, cffi", other)):
        out = tmp_path / f"t{len(written)}.csv"
        args = ["integrate", "sample_data/coning.csv", "--method", "matrix", "-q", "-o", str(out)]
        code = _PROBE_WRAPPER.format(prelude=prelude)
        done = subprocess.run(
            [sys.executable, "-c", code, *args], capture_output=True, text=True, check=True, cwd=ROOT, env=env
        )
        written.append(out.read_bytes())
        assert ("no registries" in done.stdout) == (len(written) == 2)
    assert written[0] == written[1] == written[2]
    assert written[0].count(b"\n") > 1000


# Runs the CLI with an exit handler and an object whose finaliser speaks, and (THREAD FILE) a
# thread still running when the command returns: it ends 0.5 s after FILE appears.
_EXIT_WRAPPER = """
import atexit, os, sys, threading, time
class Tell:
    def __del__(self):
        sys.stderr.write("FINALIZED\\n")
keep = Tell()
atexit.register(lambda: sys.stderr.write("ATEXIT\\n"))
def outlast(path):
    deadline = time.monotonic() + 60
    while not os.path.exists(path) and time.monotonic() < deadline:
        time.sleep(0.01)
    time.sleep(0.5)
    sys.stderr.write("JOINED\\n")
if sys.argv[1] == "THREAD":
    threading.Thread(target=outlast, args=(sys.argv[2],)).start()
    del sys.argv[1:3]
from imuprop.cli import main
sys.argv = ["imuprop", *sys.argv[1:]]
main()
"""


@pytest.mark.parametrize("thread", [False, True], ids=["alone", "with-a-thread"])
def test_the_command_line_exits_after_its_handlers_without_the_teardown(tmp_path: Path, thread: bool) -> None:
    def run(*args: str) -> subprocess.CompletedProcess[str]:
        command = [sys.executable, "-c", _EXIT_WRAPPER, *args]
        return subprocess.run(command, capture_output=True, text=True, check=False, cwd=ROOT)

    out = tmp_path / "t.csv"
    outlast = ["THREAD", str(out)] if thread else []
    done = run(*outlast, "integrate", "sample_data/coning.csv", "-q", "-o", str(out))
    assert done.returncode == 0, done.stderr
    assert len(out.read_text().splitlines()) == 1002  # the header and every sample
    assert "ATEXIT" in done.stderr
    # A thread still running is waited for, and the interpreter then exits as usual.
    assert ("FINALIZED" in done.stderr) is thread
    assert ("JOINED" in done.stderr) is thread
    bad = run("integrate", str(tmp_path / "missing.csv"), "-o", str(out))
    assert bad.returncode == 1
    assert f"Error: {tmp_path / 'missing.csv'}: no such file or directory" in bad.stderr
    assert "ATEXIT" in bad.stderr
    usage = run("integrate", "--bogus")
    assert usage.returncode == 2
    assert "No such option '--bogus'" in usage.stderr


def test_a_long_integration_draws_a_bar_on_a_terminal(monkeypatch: pytest.MonkeyPatch, terminal: Terminal) -> None:
    import numpy as np

    from imuprop import integrate, propagate
    from imuprop.model import GyroStream

    monkeypatch.setattr(propagate, "BLOCK", 1000)
    n = 200_000
    stream = GyroStream(np.arange(n, dtype=np.int64) * 5_000_000, np.full((n, 3), 0.1), "log.csv", "csv")
    integrate(stream, method="matrix", solver="rk4", omega="linear", progress=True)
    assert "integrating matrix/rk4/linear [" in terminal.getvalue()
    assert "100%" in terminal.getvalue()
    terminal.clear()
    integrate(stream, method="matrix", solver="rk4", omega="linear")
    assert terminal.getvalue() == ""


@pytest.mark.parametrize(
    ("fit", "label"), [("bias", "fitting the bias ["), ("bias+scale", "fitting the calibration [")]
)
def test_the_bias_and_calibration_fits_draw_a_bar_on_a_terminal(terminal: Terminal, fit: str, label: str) -> None:
    from imuprop import simulate
    from imuprop.pipeline import run

    m = simulate.motion("euler-sine", rate_hz=200.0, duration_s=10.0, bias_rad_s=(0.01, -0.02, 0.005), seed=3)
    stream = simulate.to_stream(m)
    for enabled in (True, False):
        terminal.clear()
        run(stream, bias="fit", fit=fit, progress=enabled)
        shown = terminal.getvalue()
        if enabled:
            assert label in shown
            assert shown.split(label)[-1].split("\n")[0].count("100%") == 1  # the bar ends full
        else:
            assert label not in shown
