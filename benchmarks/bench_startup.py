"""Start-up cost: whole-process CPU of ``imuprop --help``, ``COMMAND --help`` and ``--version`` against
``python -c "import click"``, measured in the same run (target: at most 2× that).

Then the whole-process CPU of ``imuprop integrate`` on a bundled log (cached kernels) against the
same command with ``scipy.linalg`` imported first, as numba's BLAS probe would import it without
``imuprop.kernels.skip_blas_probe``; and ``python -c "import numba"`` for scale.

Run from the repository root:

    python benchmarks/bench_startup.py
"""

from __future__ import annotations

import os
import resource
import subprocess
import sys
import tempfile

TARGET = 2.0
COMMANDS = [["--help"], ["integrate", "--help"], ["compare", "--help"], ["view", "--help"], ["--version"]]
# The command line, after PRELUDE.
_CLI = "import sys{prelude}; from imuprop.cli import main; sys.argv = ['imuprop', *sys.argv[1:]]; main()"


def child_cpu_s(args: list[str], repeat: int) -> float:
    """The least whole-process CPU seconds (user + system) of ``python ARGS`` over ``repeat`` runs."""
    best = float("inf")
    for _ in range(repeat):
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        subprocess.run([sys.executable, *args], check=True, capture_output=True)
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        best = min(best, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime))
    return best


def main() -> None:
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


def bench_integrate(repeat: int) -> None:
    """``imuprop integrate`` on a bundled log with numba's BLAS probe skipped and with it made, in turn."""
    with tempfile.TemporaryDirectory() as tmp:
        args = ["integrate", "sample_data/coning.csv", "-q", "-o", os.path.join(tmp, "t.csv")]
        child_cpu_s(["-c", _CLI.format(prelude=""), *args], 1)  # fills numba's cache if it is empty
        skip, probe = float("inf"), float("inf")
        for _ in range(repeat):
            skip = min(skip, child_cpu_s(["-c", _CLI.format(prelude=""), *args], 1))
            probe = min(probe, child_cpu_s(["-c", _CLI.format(prelude=", scipy.linalg"), *args], 1))
        numba_s = child_cpu_s(["-c", "import numba"], repeat)
    print(f"\nimuprop integrate sample_data/coning.csv: {skip:.3f} s CPU; with scipy.linalg imported as numba's"
          f" BLAS probe does: {probe:.3f} s → {probe / skip:.2f}× ({probe - skip:.3f} s saved);"
          f" python -c 'import numba': {numba_s:.3f} s")  # fmt: skip


if __name__ == "__main__":
    main()
