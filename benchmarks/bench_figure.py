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

import math
import os
import tempfile
from pathlib import Path

import numpy as np
from bench_integrate import varied_stream
from common import alternated, arguments, machine
from PIL import Image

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


def draw(result: PipelineResult, path: Path, *, bands: bool) -> None:
    """Draw and save the figure of ``result`` at ``path``, with bands or M4 lines alone."""
    swings = plots.SWINGS
    plots.SWINGS = swings if bands else math.inf  # no span swings that far: every span a line
    try:
        with Progress(1, "figure", enabled=False) as bar:
            plots.write(path, result, bar)
    finally:
        plots.SWINGS = swings


def bench(name: str, stream: GyroStream, folder: Path, repeat: int) -> None:
    """Both figures of ``stream``, alternated; their times, ratio and pixel difference."""
    result = run(stream, runs=DEFAULT_RUNS)
    paths = folder / f"{name}_bands.png", folder / f"{name}_lines.png"
    _, banded, _, lined = alternated(
        lambda: draw(result, paths[0], bands=True), lambda: draw(result, paths[1], bands=False), repeat
    )
    images = [np.asarray(Image.open(p).convert("RGB"), dtype=np.int16) for p in paths]
    differ = float((np.abs(images[0] - images[1]).max(axis=2) > 96).mean())
    times = f"bands {banded:.2f} s, M4 lines {lined:.2f} s ({lined / banded:.2f}x)"
    print(f"{name:>8} ({len(stream)} samples): {times}; pixels differing by > 96 levels: {100 * differ:.2f} %")


def main() -> None:
    args = arguments(__doc__, samples=1_000_000, repeat=2)
    print(machine())
    logs = {"coning": coning(args.samples), "varied": varied_stream(args.samples)}
    with tempfile.TemporaryDirectory() as tmp:
        for name, stream in logs.items():
            bench(name, stream, Path(tmp), args.repeat)
    print(f"load average at the end {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
