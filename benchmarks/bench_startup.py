"""Start-up cost: whole-process CPU of ``imuprop --help``, ``COMMAND --help`` and ``--version`` against
``python -c "import click"``, measured in the same run (target: at most 2× that).

Then the whole-process CPU of ``imuprop integrate`` on a bundled log (cached kernels) against the
same command loading numba's registries before the cached kernels, as numba does without
``imuprop.kernels.load_cached_alone`` (with numba's probes, which import ``scipy.linalg`` and ``cffi``,
as they do without ``imuprop.kernels.skip_probes``), and against it ending with the interpreter's
teardown, which ``imuprop.cli`` skips once the command is done; and ``python -c "import numba"`` for scale.

Last, the README's first command (``imuprop compare sample_data/euler_sine.csv``, three runs) on an
empty numba cache, its runs compiled in two processes as shipped against one after another
(``pipeline.run(compile_ahead=False)``), in turn, ``--first-repeat`` times each (2; 0 skips it).

Run from the repository root:

    python benchmarks/bench_startup.py
"""

from __future__ import annotations

import argparse
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

TARGET = 2.0
#: The repository: the commands run there, where ``sample_data/`` is, wherever the benchmark is started from.
ROOT = Path(__file__).resolve().parents[1]
COMMANDS = [["--help"], ["integrate", "--help"], ["compare", "--help"], ["view", "--help"], ["--version"]]
# The command line, after PRELUDE.
_CLI = "import sys{prelude}; from imuprop.cli import main; sys.argv = ['imuprop', *sys.argv[1:]]; main()"


def child_cpu_s(args: list[str], repeat: int) -> float:
    """The least whole-process CPU seconds (user + system) of ``python ARGS`` over ``repeat`` runs."""
    return child_times(args, repeat)[0]


def child_times(args: list[str], repeat: int) -> tuple[float, float]:
    """The least whole-process CPU seconds and the least wall seconds of ``python ARGS`` over ``repeat`` runs."""
    cpu, wall = float("inf"), float("inf")
    for _ in range(repeat):
        before, t0 = resource.getrusage(resource.RUSAGE_CHILDREN), time.perf_counter()
        subprocess.run([sys.executable, *args], check=True, capture_output=True, cwd=ROOT)
        after, t1 = resource.getrusage(resource.RUSAGE_CHILDREN), time.perf_counter()
        cpu = min(cpu, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime))
        wall = min(wall, t1 - t0)
    return cpu, wall


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--first-repeat", type=int, default=2, help="empty-cache runs of the first command, each way")
    options = parser.parse_args()
    repeat = 7
    print(f"python {sys.version.split()[0]}, load average {' '.join(f'{v:.2f}' for v in os.getloadavg())}")
    click_s = child_cpu_s(["-c", "import click"], repeat)
    bare_s = child_cpu_s(["-c", "pass"], repeat)
    print(f"baseline python -c 'import click': {click_s * 1e3:6.1f} ms CPU (python -c pass: {bare_s * 1e3:.1f} ms)")
    for args in COMMANDS:
        cpu = child_cpu_s(["-m", "imuprop.cli", *args], repeat)
        verdict = "met" if cpu <= TARGET * click_s else "MISSED"
        print(f"imuprop {' '.join(args):18s} {cpu * 1e3:6.1f} ms CPU  {cpu / click_s:4.2f}× import click  "
              f"target ≤ {TARGET:.0f}× {verdict}")  # fmt: skip
    print(f"best of {repeat} runs each")
    bench_integrate(repeat)
    if options.first_repeat > 0:
        bench_first_command(options.first_repeat)


def bench_integrate(repeat: int) -> None:
    """``imuprop integrate`` on a bundled log as shipped, with numba's registries, and with the usual exit, in turn."""
    with tempfile.TemporaryDirectory() as tmp:
        args = ["integrate", "sample_data/coning.csv", "-q", "-o", os.path.join(tmp, "t.csv")]
        child_cpu_s(["-c", _CLI.format(prelude=""), *args], 1)  # fills numba's cache if it is empty
        teardown = ", imuprop.cli; imuprop.cli._leave = lambda exc: sys.exit(exc.code)"
        registries = ", imuprop.kernels as k; k.load_cached_alone = k.skip_probes = lambda: None"
        variants = {"as shipped": "", "loading numba's registries and probes first": registries,
                    "ending with the interpreter's teardown": teardown}  # fmt: skip
        best = dict.fromkeys(variants, (float("inf"), float("inf")))
        for _ in range(repeat):  # in turn, so that a neighbour's load falls on all of them
            for name, prelude in variants.items():
                cpu, wall = child_times(["-c", _CLI.format(prelude=prelude), *args], 1)
                best[name] = (min(best[name][0], cpu), min(best[name][1], wall))
        numba_s = child_cpu_s(["-c", "import numba"], repeat)
    cpu0, wall0 = best["as shipped"]
    print(f"\nimuprop integrate sample_data/coning.csv, best of {repeat}:")
    for name, (cpu, wall) in best.items():
        print(f"  {name:55s} {cpu:6.3f} s CPU ({cpu / cpu0:4.2f}×)  {wall:6.3f} s wall ({wall / wall0:4.2f}×)")
    print(f"  python -c 'import numba': {numba_s:.3f} s CPU")


# After "import sys" in _CLI: the pipeline made to compile every run here, one after another.
_SERIAL = ", imuprop.logrun as lr; run = lr.run; lr.run = lambda *a, **k: run(*a, **{**k, 'compile_ahead': False})"


def bench_first_command(repeat: int) -> None:
    """The README's first command on an empty cache: runs compiled in two processes against one after another."""
    best = {
        "two processes (as shipped)": (float("inf"), float("inf")),
        "one after another": (float("inf"), float("inf")),
    }
    args = ["compare", "sample_data/euler_sine.csv"]
    for _ in range(repeat):
        for name, prelude in zip(best, ("", _SERIAL), strict=True):
            with tempfile.TemporaryDirectory() as cache:
                os.environ["NUMBA_CACHE_DIR"] = cache
                try:
                    cpu, wall = child_times(["-c", _CLI.format(prelude=prelude), *args], 1)
                finally:
                    del os.environ["NUMBA_CACHE_DIR"]
            best[name] = (min(best[name][0], cpu), min(best[name][1], wall))
    cpu0, wall0 = best["one after another"]
    print(f"\nimuprop compare sample_data/euler_sine.csv on an empty cache, best of {repeat}:")
    for name, (cpu, wall) in best.items():
        print(f"  {name:28s} {wall:6.2f} s wall ({wall0 / wall:4.2f}× faster)  {cpu:6.2f} s CPU ({cpu / cpu0:4.2f}×)")


if __name__ == "__main__":
    main()
