"""A comparison that keeps only its report: runs scored a few at a time, the same figures in little memory."""

from __future__ import annotations

import json
import tracemalloc
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from click.testing import CliRunner

import imuprop
from imuprop import simulate
from imuprop.cli import cli
from imuprop.envelope import noise_model
from imuprop.model import GyroStream
from imuprop.options import VALID_COMBINATIONS
from imuprop.pipeline import run
from imuprop.writers.report import json_safe


def _figures(report: Any) -> dict[str, Any]:
    """A report's JSON but for what differs between two runs of the same work: timings and loop rates."""
    d: dict[str, Any] = json_safe(report.to_dict())
    d.pop("timings_s", None)
    for r in d["runs"]:
        r.pop("samples_per_s", None)
    return d


def _gapped(stream: GyroStream) -> GyroStream:
    """``stream`` with 0.3 s of samples missing a second in: a gap the ω model bridges."""
    keep = np.r_[0:200, 260 : len(stream)]
    return stream.replace(t_ns=stream.t_ns[keep], omega_b=stream.omega_b[keep])


def _cases() -> dict[str, tuple[GyroStream, dict[str, Any]]]:
    gimbal = simulate.to_stream(simulate.motion("gimbal-pass", duration_s=9.0, noise_rad_s=0.002, seed=1))
    coning = simulate.to_stream(simulate.motion("coning", duration_s=6.0, noise_rad_s=0.002, seed=2))
    noisy = simulate.motion("euler-sine", duration_s=8.0, arw_rad_sqrt_s=1e-3, seed=3)
    return {
        "reference": (gimbal, {"runs": "all"}),
        "no reference": (gimbal.replace(reference=None), {"runs": "all"}),
        "gaps and a bias fit": (_gapped(coning), {"runs": "all", "bias": "fit"}),
        "noise envelope": (simulate.to_stream(noisy), {"runs": "quat,matrix,euler", "noise": noise_model(arw=1e-3)}),
        "euler runs alone": (gimbal, {"runs": "euler/rk4/cubic,euler/forward/zoh,euler/rk4/zoh"}),
        "one run": (gimbal.replace(reference=None), {"runs": "matrix/rk4/linear"}),
    }


@pytest.mark.parametrize("case", list(_cases()))
def test_a_report_without_the_samples_is_the_report_with_them(case: str) -> None:
    stream, options = _cases()[case]
    kept = run(stream, **options)
    lean = run(stream, keep_samples=False, **options)
    assert len(kept.runs) == len(kept.report.runs)
    assert lean.runs == ()
    assert _figures(lean.report) == _figures(kept.report)
    assert kept.report.timings_s is not None
    assert lean.report.timings_s is not None
    assert set(lean.report.timings_s) == set(kept.report.timings_s)  # every run's integration, the scoring


def _peak_bytes(call: Callable[[], Any]) -> tuple[int, Any]:
    """The peak memory ``call`` allocates (tracemalloc), run once before so that its kernels are loaded."""
    call()
    tracemalloc.start()
    try:
        result = call()
        return tracemalloc.get_traced_memory()[1], result
    finally:
        tracemalloc.stop()


def test_every_run_of_a_long_log_without_its_samples_holds_a_few_runs_at_a_time() -> None:
    n = 60_000
    stream = simulate.to_stream(simulate.motion("coning", duration_s=(n - 1) / 200.0))
    kept, with_samples = _peak_bytes(lambda: run(stream, runs="all"))
    lean, without = _peak_bytes(lambda: run(stream, runs="all", keep_samples=False))
    api, report = _peak_bytes(lambda: imuprop.compare(stream, runs="all"))
    assert len(with_samples.runs) == len(VALID_COMBINATIONS) == 18
    # A quaternion run's samples and its errors are 72 bytes a sample; kept, all 18 are held at the end.
    assert kept > 18 * 72 * n
    assert lean < kept / 4
    assert api < kept / 4  # the library's compare makes the report alone too
    assert _figures(without.report) == _figures(with_samples.report) == _figures(report)
    default = imuprop.compare(stream)
    assert _figures(default) == _figures(run(stream, runs=imuprop.options.DEFAULT_RUNS).report)


def _compare(tmp_path: Path, log: Path, *extra: str) -> dict[str, Any]:
    report = tmp_path / f"report{len(extra)}.json"
    result = CliRunner().invoke(cli, ["compare", str(log), "--runs", "all", "--report", str(report), *extra])
    assert result.exit_code == 0, result.output
    d: dict[str, Any] = json.loads(report.read_text())
    d.pop("timings_s")
    for r in d["runs"]:
        r.pop("samples_per_s")
    return d


def test_compare_keeps_the_samples_only_for_a_figure_or_a_recording(tmp_path: Path) -> None:
    log = tmp_path / "cone.csv"
    assert CliRunner().invoke(cli, ["simulate", "coning", "--duration", "6", "-o", str(log)]).exit_code == 0
    alone = _compare(tmp_path, log)
    figure = tmp_path / "fig.png"
    drawn = _compare(tmp_path, log, "--plot", str(figure))
    assert figure.stat().st_size > 10_000  # the figure drew every run from its samples
    assert alone == drawn
