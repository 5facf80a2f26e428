"""Drawing a long log's figure (``-o FILE.png``): bands over its dense spans, against M4 lines alone.

Run from the repository root:

    python benchmarks/bench_figure.py               # 10⁶ samples: coning at 3 Hz, and a varied motion
    python benchmarks/bench_figure.py --samples 200000 --repeat 1

For each log, ``compare``'s three default runs are integrated and scored once; then the figure is
drawn and saved as a PNG (``imuprop.writers.plots.write``, what ``-o fig.png`` runs) two ways,
alternated, the fastest of ``--repeat`` each: as the package draws it, a span of a pixel column
whose samples swing across more than ``plots.TALL`` of its panel drawn as a band, and with every
span drawn through its M4 rows (the baseline: the package's figure before bands, the same M4 rows).
It prints both times, their ratio (no target: the figure) and the share of the image's pixels that
differ by more than 96 levels of 255 between the two (the tests hold a panel's to under 0.4 % of
the whole line's).
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from PIL import Image

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_integrate import varied_stream

from imuprop.model import GyroStream
from imuprop.options import DEFAULT_RUNS
from imuprop.pipeline import PipelineResult, run
from imuprop.progress import Progress
from imuprop.simulate import motion, to_stream
from imuprop.writers import plots


def coning(samples: int) -> GyroStream:
    """``samples`` of 3 Hz coning at 200 Hz with its truth as reference: every panel a dense oscillation."""
    m = motion("coning", rate_hz=200.0, duration_s=(samples - 1) / 200.0, coning_rate_rad_s=6 * math.pi)
    return to_stream(m, source="coning.csv")


def draw(result: PipelineResult, path: Path, *, bands: bool) -> float:
    """Seconds to draw and save the figure of ``result`` at ``path``, with bands or M4 lines alone."""
    swings = plots.SWINGS
    plots.SWINGS = swings if bands else math.inf  # no span swings that far: every span a line
    try:
        t0 = time.perf_counter()
        with Progress(1, "figure", enabled=False) as bar:
            plots.write(path, result, bar)
        return time.perf_counter() - t0
    finally:
        plots.SWINGS = swings


def bench(name: str, stream: GyroStream, folder: Path, repeat: int) -> None:
    """Both figures of ``stream``, alternated; their times, ratio and pixel difference."""
    result = run(stream, runs=DEFAULT_RUNS)
    best = {True: math.inf, False: math.inf}
    for _ in range(repeat):
        for bands in (True, False):
            best[bands] = min(best[bands], draw(result, folder / f"{name}_{bands}.png", bands=bands))
    images = [np.asarray(Image.open(folder / f"{name}_{b}.png").convert("RGB"), dtype=np.int16) for b in (True, False)]
    differ = float((np.abs(images[0] - images[1]).max(axis=2) > 96).mean())
    print(
        f"{name:>8} ({len(stream)} samples): bands {best[True]:.2f} s, M4 lines {best[False]:.2f} s "
        f"({best[False] / best[True]:.2f}x); pixels differing by > 96 levels: {100 * differ:.2f} %"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=1_000_000)
    parser.add_argument("--repeat", type=int, default=2)
    args = parser.parse_args()
    print(f"python {sys.version.split()[0]}, load average {' '.join(f'{v:.2f}' for v in os.getloadavg())}")
    with tempfile.TemporaryDirectory() as tmp:
        bench("coning", coning(args.samples), Path(tmp), args.repeat)
        bench("varied", varied_stream(args.samples), Path(tmp), args.repeat)
    print(f"load average at the end {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
