"""Static figures (-o FILE.png|.pdf|.svg, compare --plot): what they draw is the pipeline's own data."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
from click.testing import CliRunner
from PIL import Image

from imuprop import simulate as sim
from imuprop.cli import cli
from imuprop.columns import euler_rpy_rad
from imuprop.palette import hex_color, run_color
from imuprop.pipeline import PipelineResult, run
from imuprop.writers import plots

RUNS = ("quat/exp/linear", "matrix/forward/zoh", "euler/rk4/linear")


@pytest.fixture(scope="module")
def result() -> PipelineResult:
    """Coning at 50 Hz with its truth as reference and a 0.3 s gap (an event to shade)."""
    m = sim.motion("coning", rate_hz=50.0, duration_s=6.0)
    stream = sim.to_stream(m, source="/data/cone.csv")
    keep = np.r_[0:100, 115 : len(stream)]
    stream = stream.replace(t_ns=stream.t_ns[keep], omega_b=stream.omega_b[keep])
    return run(stream, runs=list(RUNS))


def _lines(fig: object) -> dict[str, tuple[np.ndarray, np.ndarray, str]]:
    out = {}
    for ax in fig.axes:  # type: ignore[attr-defined]
        for line in ax.get_lines():
            if line.get_gid():
                out[line.get_gid()] = (
                    np.asarray(line.get_xdata(), dtype=float),
                    np.asarray(line.get_ydata(), dtype=float),
                    line.get_color(),
                )
    return out


def _band_extremes(fig: object) -> dict[str, tuple[float, float]]:
    """The lowest and highest value of each line's bands (``<gid>/band``), by the line's gid."""
    out = {}
    for ax in fig.axes:  # type: ignore[attr-defined]
        for band in ax.collections:
            gid = band.get_gid()
            if gid and gid.endswith("/band"):
                y = np.concatenate([path.vertices[:, 1] for path in band.get_paths()])
                out[gid.removesuffix("/band")] = (float(y.min()), float(y.max()))
    return out


def test_the_figure_draws_the_reports_drift_split_into_tilt_and_heading(result: PipelineResult) -> None:
    lines = _lines(plots.figure(result))
    t0 = result.stream.t_ns[0]
    for i, (label, out) in enumerate(zip(RUNS, result.runs, strict=True)):
        assert out.error_deg is not None
        assert out.error is not None
        assert out.result.drift is not None
        x, y, color = lines[f"drift/{label}"]
        np.testing.assert_array_equal(x, (out.trajectory.t_ns - t0) * 1e-9)
        np.testing.assert_array_equal(y, out.error_deg)
        assert color == hex_color(run_color(i))
        # The report's figures are those of the curve drawn.
        ok = np.isfinite(y)
        assert y[ok][-1] == pytest.approx(out.result.drift.final_deg, rel=1e-12)
        assert np.max(y[ok]) == pytest.approx(out.result.drift.max_deg, rel=1e-12)
        _, tilt, tilt_color = lines[f"tilt/{label}"]
        _, heading, _ = lines[f"heading/{label}"]
        assert tilt_color == color
        assert np.max(tilt[ok]) == pytest.approx(out.result.drift.tilt["max_deg"], rel=1e-12)
        assert heading[ok][-1] == pytest.approx(out.result.drift.heading["final_deg"], rel=1e-12)
        # cos(total/2) = cos(tilt/2)·cos(heading/2) (imuprop.metrics).
        np.testing.assert_allclose(
            np.cos(np.radians(y[ok]) / 2), np.cos(np.radians(tilt[ok]) / 2) * np.cos(np.radians(heading[ok]) / 2),
            atol=1e-12,
        )  # fmt: skip
    assert not any(out.error_deg is not None and out.trajectory.label not in RUNS for out in result.runs)


def test_the_figure_shades_every_event(result: PipelineResult) -> None:
    fig = plots.figure(result)
    drift_ax = next(ax for ax in fig.axes if ax.get_title().startswith("drift"))
    shaded = list(drift_ax.patches)
    assert len(shaded) == len(result.report.events) >= 1
    gap = next(e for e in result.report.events if e.kind == "gap")
    x0, x1 = shaded[0].get_x(), shaded[0].get_x() + shaded[0].get_width()  # type: ignore[attr-defined]
    t0 = result.stream.t_ns[0]
    assert (x0, x1) == pytest.approx(((gap.t0_ns - t0) * 1e-9, (gap.t1_ns - t0) * 1e-9))
    assert drift_ax.get_xlabel() == "time since the first sample (s)"
    assert drift_ax.get_ylabel() == "error (deg)"
    legend = drift_ax.get_legend()
    assert legend is not None
    assert [t.get_text() for t in legend.get_texts()] == [*RUNS, "events", "total", "tilt", "heading"]


def test_the_figure_draws_the_euler_angles_and_the_rates(result: PipelineResult) -> None:
    lines = _lines(plots.figure(result))
    for label, out in zip(RUNS, result.runs, strict=True):
        rpy = np.degrees(euler_rpy_rad(out.trajectory))
        for k, angle in enumerate(("roll", "pitch", "yaw")):
            x, y, _ = lines[f"{angle}/{label}"]
            ok = np.isfinite(y)  # NaN only where the angle wraps across ±180°
            assert np.count_nonzero(~ok) == np.count_nonzero(np.abs(np.diff(rpy[:, k])) > 180)
            np.testing.assert_array_equal(y[ok], rpy[:, k])
    assert {f"{a}/reference" for a in ("roll", "pitch", "yaw")} <= set(lines)
    for k, axis in enumerate("xyz"):
        x, y, _ = lines[f"omega/{axis}"]
        np.testing.assert_array_equal(y, result.stream.omega_b[:, k])
        np.testing.assert_array_equal(x, (result.stream.t_ns - result.stream.t_ns[0]) * 1e-9)


def test_no_envelope_is_drawn_without_a_noise_model(result: PipelineResult) -> None:
    assert all(plots.predicted_envelope(out) is None for out in result.runs)
    fig = plots.figure(result)
    drift_ax = next(ax for ax in fig.axes if ax.get_title().startswith("drift"))
    assert list(drift_ax.collections) == []


@pytest.mark.parametrize("suffix", [".png", ".pdf", ".svg"])
def test_integrate_writes_a_non_blank_figure(tmp_path: Path, suffix: str) -> None:
    log, out = tmp_path / "cone.csv", tmp_path / f"cone{suffix}"
    runner = CliRunner()
    done = runner.invoke(cli, ["simulate", "coning", "-o", str(log), "--rate", "50", "--duration", "3"])
    assert done.exit_code == 0, done.stderr
    done = runner.invoke(cli, ["integrate", str(log), "-o", str(out)])
    assert done.exit_code == 0, done.stderr
    assert f"wrote {out}" in done.stderr
    data = out.read_bytes()
    assert len(data) > 5_000
    if suffix == ".png":
        with Image.open(out) as img:
            rgb = np.asarray(img.convert("RGB"), dtype=np.int16)
        assert rgb.shape[1] >= 2000  # 11 in at 200 dpi
        assert rgb.std() > 10.0
        assert np.mean(rgb.min(axis=-1) < 200) > 0.01  # ink, not a white page
    elif suffix == ".pdf":
        assert data.startswith(b"%PDF")
    else:
        assert b"<svg" in data[:2000]
        assert data.count(b"<path") > 20


def test_compare_plot_writes_the_figure_and_refuses_a_wrong_suffix(tmp_path: Path) -> None:
    log = tmp_path / "cone.csv"
    runner = CliRunner()
    assert runner.invoke(cli, ["simulate", "coning", "-o", str(log), "--rate", "50", "--duration", "3"]).exit_code == 0
    out = tmp_path / "cmp.svg"
    done = runner.invoke(cli, ["compare", str(log), "--plot", str(out)])
    assert done.exit_code == 0, done.stderr
    assert out.stat().st_size > 5_000
    done = runner.invoke(cli, ["compare", str(log), "--plot", str(tmp_path / "x.jpg")])
    assert done.exit_code == 1
    expected = "unknown output suffix '.jpg'; expected one of .png, .pdf, .svg"
    assert done.stderr == f"Error: {tmp_path / 'x.jpg'}: {expected}\n"
    assert not (tmp_path / "x.jpg").exists()


@pytest.mark.parametrize("seed", range(5))
def test_m4_rows_keep_each_columns_ends_extremes_and_breaks(seed: int) -> None:
    rng = np.random.default_rng(seed)
    n, bins = 20_000, int(rng.integers(50, 400))
    t = np.cumsum(rng.uniform(0.5, 1.5, n))
    y = np.cumsum(rng.normal(size=n))
    y[rng.integers(0, n, 40)] = np.nan  # breaks: single NaN rows
    y[5000:5300] = np.nan  # and a long one
    rows = plots.m4_rows(t, y, bins)
    assert np.all(np.diff(rows) > 0)
    assert rows.size <= 4 * bins + 2 * 41 * 2
    column = np.minimum(((t - t[0]) * (bins / (t[-1] - t[0]))).astype(int), bins - 1)
    kept = np.zeros(n, bool)
    kept[rows] = True
    for c in np.unique(column):
        in_c = np.flatnonzero(column == c)
        assert kept[in_c[0]]
        assert kept[in_c[-1]]
        finite = in_c[np.isfinite(y[in_c])]
        if finite.size:
            assert np.nanmax(y[in_c]) == np.max(y[finite[kept[finite]]])
            assert np.nanmin(y[in_c]) == np.min(y[finite[kept[finite]]])
    edges = np.flatnonzero(np.diff(np.isnan(y).astype(int)))
    assert kept[edges].all()  # every run of NaN starts and ends where it did
    assert kept[edges + 1].all()
    np.testing.assert_array_equal(plots.m4_rows(t[:400], y[:400], 100), np.arange(400))


def _dense_series(kind: str, n: int) -> tuple[np.ndarray, np.ndarray]:
    """A long series of one kind: noise on a slow wave, a fast oscillation, or a wrapping angle that turns dense."""
    rng = np.random.default_rng(7)
    t = np.arange(n, dtype=np.float64) * 0.005
    if kind == "noisy":
        return t, np.sin(t / 20.0) + 0.05 * rng.normal(size=n)
    if kind == "fast":  # 5 Hz coning's angles: several swings in a pixel column
        return t, 10.0 * np.sin(2 * np.pi * 5.0 * t) + 0.5 * np.sin(t / 30.0)
    # A heading turning slowly (wrapping at ±180°, NaN at each wrap), then oscillating fast.
    yaw = np.where(t < t[-1] / 2, 12.0 * t, 12.0 * t[n // 2] + 40.0 * np.sin(2 * np.pi * 3 * t))
    wrapped = (yaw + 180.0) % 360.0 - 180.0
    wrapped[1:][np.abs(np.diff(wrapped)) > 180.0] = np.nan
    return t, wrapped


@pytest.mark.parametrize(
    ("kind", "style"),
    [
        ("noisy", {"color": "k", "lw": 1.2}),
        ("fast", {"color": "#ff7f0e", "lw": 1.2}),
        ("fast", {"color": "#555555", "lw": 4.2, "alpha": 0.3}),  # the reference: wide and faint
        ("wrapping", {"color": "k", "lw": 2.5}),
    ],
)
def test_a_long_series_draws_the_pixels_of_all_its_samples(kind: str, style: dict[str, Any]) -> None:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    n = 200_000
    t, y = _dense_series(kind, n)
    images = []
    for reduced in (False, True):
        fig = Figure(figsize=(plots.WIDTH_IN / 3, 2.0), dpi=plots.DPI)
        ax = fig.add_axes((0.0, 0.0, 1.0, 1.0))
        if reduced:
            plots._draw(ax, plots.BINS // 3, [(t, y, style)])
        else:
            ax.plot(t, y, **style)
        ax.set_xlim(t[0], t[-1])
        ax.set_ylim(np.nanmin(y) - 1.0, np.nanmax(y) + 1.0)
        canvas = FigureCanvasAgg(fig)
        canvas.draw()  # type: ignore[no-untyped-call]
        images.append(np.asarray(canvas.buffer_rgba())[..., :3].astype(int))  # type: ignore[no-untyped-call]
    drawn = plots.reduce_series(t, y, plots.BINS // 3)
    assert drawn.line_x.size + sum(b.size for b in drawn.bands) < n / 30
    assert drawn.bands  # a dense part is a band
    differ = np.abs(images[0] - images[1]).max(axis=2)
    assert (images[0] < 250).mean() > 0.05  # the line covers the panel's band
    assert (differ > 96).mean() < 0.004


@pytest.mark.parametrize("seed", range(4))
def test_what_a_long_series_draws_holds_each_columns_extremes_and_keeps_its_breaks(seed: int) -> None:
    rng = np.random.default_rng(seed)
    n, bins = 30_000, int(rng.integers(50, 300))
    t = np.cumsum(rng.uniform(0.5, 1.5, n))
    # A slow walk with dense noise in some stretches, and NaN breaks.
    y = np.cumsum(rng.normal(scale=0.05, size=n))
    for a in rng.integers(0, n - 3000, 3):
        y[a : a + 3000] += rng.normal(scale=3.0, size=3000)
    y[rng.integers(0, n, 30)] = np.nan
    drawn = plots.reduce_series(t, y, bins)
    assert drawn.bands
    assert drawn.line_x.size + sum(b.size for b in drawn.bands) < n / 10
    column = np.minimum(((t - t[0]) * (bins / (t[-1] - t[0]))).astype(int), bins - 1)
    ok = np.isfinite(drawn.line_x)
    rows = np.searchsorted(t, drawn.line_x[ok])  # every point of the line is a sample
    np.testing.assert_array_equal(t[rows], drawn.line_x[ok])
    np.testing.assert_array_equal(y[rows], drawn.line_y[ok])
    banded = np.concatenate(drawn.bands)
    assert not np.isnan(y[np.isin(column, column[banded])]).any()  # a column with a break is never a band
    for band in drawn.bands:  # its first sample, its tops forward, its last, its bottoms back
        assert np.all(np.diff(band[: band.size // 2 + 1]) >= 0)
        assert np.all(np.diff(band[band.size // 2 :]) <= 0)
        assert band[0] in rows
        assert band[band.size // 2] in rows  # the line meets it at both ends
    for c in np.unique(column):
        values = y[column == c]
        if not np.isfinite(values).any():
            continue
        shown = np.r_[drawn.line_y[ok][column[rows] == c], y[banded[column[banded] == c]]]
        assert np.nanmax(values) == np.nanmax(shown)
        assert np.nanmin(values) == np.nanmin(shown)
    # Each run of NaN breaks the line where it did.
    edges = np.flatnonzero(np.diff(np.isnan(y).astype(int)))
    assert np.isin(edges, rows).all()
    assert np.isin(edges + 1, rows).all()
    # A column that moves less than TALL of the range, or only one way (a ramp), is a line; a short series, every
    # sample.
    slow = np.sin(t / t[-1] * 6.0)
    assert not plots.reduce_series(t, slow, round(12.0 / plots.TALL)).bands
    assert not plots.reduce_series(t, slow, round(1.0 / plots.TALL)).bands  # steep in places: ramps
    assert plots.reduce_series(t, slow + 0.1 * rng.normal(size=n), round(1.0 / plots.TALL)).bands
    np.testing.assert_array_equal(plots.reduce_series(t[:400], y[:400], 100).line_y, y[:400])


def test_a_long_runs_figure_keeps_the_reports_drift_figures() -> None:
    m = sim.motion("coning", rate_hz=200.0, duration_s=600.0, noise_rad_s=0.01, seed=2, coning_rate_rad_s=20 * np.pi)
    result = run(sim.to_stream(m, source="/data/long.csv"), runs=["quat/exp/zoh"])
    fig = plots.figure(result)
    lines = _lines(fig)
    out = result.runs[0]
    assert out.error_deg is not None
    assert out.result.drift is not None
    x, y, _ = lines["drift/quat/exp/zoh"]
    assert y.size < out.error_deg.size / 4
    t = (out.trajectory.t_ns - result.stream.t_ns[0]) * 1e-9
    ok = np.isfinite(x)
    rows = np.searchsorted(t, x[ok])
    np.testing.assert_array_equal(t[rows], x[ok])  # every point drawn is a sample
    np.testing.assert_array_equal(out.error_deg[rows], y[ok])
    bands = _band_extremes(fig)
    top = max(np.nanmax(y), bands.get("drift/quat/exp/zoh", (np.nan, -np.inf))[1])
    assert top == pytest.approx(out.result.drift.max_deg, rel=1e-12)
    assert y[np.isfinite(y)][-1] == pytest.approx(out.result.drift.final_deg, rel=1e-12)
    # 10 Hz coning's angles and rates swing four times a pixel column: drawn as bands, to their extremes.
    rpy = np.degrees(euler_rpy_rad(out.trajectory))
    for k, angle in enumerate(("roll", "pitch")):
        x, y, _ = lines[f"{angle}/quat/exp/zoh"]
        assert np.isfinite(y).sum() < 50
        low, high = bands[f"{angle}/quat/exp/zoh"]
        assert (low, high) == (rpy[:, k].min(), rpy[:, k].max())
    for k, axis in enumerate("xy"):
        assert bands[f"omega/{axis}"] == (result.stream.omega_b[:, k].min(), result.stream.omega_b[:, k].max())


def test_the_series_are_reduced_on_threads_and_drawn_as_on_one(
    result: PipelineResult, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The figure's numpy work goes to the process's threads; what is drawn is what one thread draws."""
    import threading

    names: list[str] = []
    reduce = plots.reduce_series

    def seen(*args: Any, **kw: Any) -> plots.Reduced:
        names.append(threading.current_thread().name)
        return reduce(*args, **kw)

    monkeypatch.setattr(plots, "reduce_series", seen)
    monkeypatch.setattr(plots, "threads", lambda: 2)
    on_two = _lines(plots.figure(result))
    assert any(name.startswith("imuprop-figure") for name in names)
    names.clear()
    monkeypatch.setattr(plots, "threads", lambda: 1)
    on_one = _lines(plots.figure(result))
    assert not any(name.startswith("imuprop-figure") for name in names)
    assert on_two.keys() == on_one.keys()
    for gid, (x, y, color) in on_one.items():
        np.testing.assert_array_equal(on_two[gid][0], x)
        np.testing.assert_array_equal(on_two[gid][1], y)
        assert on_two[gid][2] == color
