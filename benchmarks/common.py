"""What several benchmarks share: their two common arguments, the line they start with, alternated timing."""

from __future__ import annotations

import argparse
import os
import sys
import time
from collections.abc import Callable
from typing import Any


def arguments(doc: str, *, samples: int, repeat: int) -> argparse.Namespace:
    """``--samples`` and ``--repeat`` with these defaults, the script's docstring's first line as its help."""
    parser = argparse.ArgumentParser(description=doc.splitlines()[0])
    parser.add_argument("--samples", type=int, default=samples)
    parser.add_argument("--repeat", type=int, default=repeat)
    return parser.parse_args()


def machine() -> str:
    """The Python version and the load average: what a reader needs to weigh the figures that follow."""
    return f"python {sys.version.split()[0]}, load average {' '.join(f'{v:.2f}' for v in os.getloadavg())}"


def alternated(ours: Callable[[], Any], theirs: Callable[[], Any], repeat: int) -> tuple[Any, float, Any, float]:
    """What ``ours`` and ``theirs`` return, each beside the fastest of ``repeat`` alternated calls, in seconds."""
    best = [float("inf"), float("inf")]
    results: list[Any] = [None, None]
    for _ in range(repeat):
        for k, call in enumerate((ours, theirs)):
            t0 = time.perf_counter()
            results[k] = call()
            best[k] = min(best[k], time.perf_counter() - t0)
    return results[0], best[0], results[1], best[1]
