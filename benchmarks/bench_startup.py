"""Start-up cost: whole-process CPU of ``imuprop --help``, ``COMMAND --help`` and ``--version`` against
``python -c "import click"``, measured in the same run (target: at most 2× that).

Run from the repository root:

    python benchmarks/bench_startup.py
"""

from __future__ import annotations

import os
import resource
import subprocess
import sys

TARGET = 2.0
COMMANDS = [["--help"], ["integrate", "--help"], ["compare", "--help"], ["view", "--help"], ["--version"]]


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


if __name__ == "__main__":
    main()
