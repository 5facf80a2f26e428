"""Screenshots rendered by Rerun's own viewer, headless (Vulkan, software rendering where there is no GPU).

Where Vulkan is missing the tests skip, unless ``IMUPROP_REQUIRE_RENDERER=1`` (set by
``.ci/run``, which installs ``mesa-vulkan-drivers``): then they fail.
"""

from __future__ import annotations

import io
import os
import sys
from pathlib import Path

import numpy as np
import pytest
from numpy.typing import NDArray
from PIL import Image

from imuprop import rerun as rrw
from imuprop import simulate as sim
from imuprop.errors import ConfigError, OutputError
from imuprop.pipeline import PipelineResult, run
from imuprop.rerun import render

RUN = "quat/exp/linear"
STILL_S = 3.0


@pytest.fixture(autouse=True)
def _private_dirs(private_home: Path) -> None:
    """Every test here runs with rerun's (and Mesa's) folders in tmp_path."""


def _require_renderer() -> None:
    problem = render.renderer_problem()
    if problem is None:
        return
    if os.environ.get("IMUPROP_REQUIRE_RENDERER") == "1":
        pytest.fail(f"IMUPROP_REQUIRE_RENDERER=1 but {problem}")
    pytest.skip(f"headless renderer unavailable: {problem}")


def _result() -> PipelineResult:
    """Still for 3 s, then a constant 1 rad/s yaw for 5 s, at 50 Hz, with its truth as reference."""
    m = sim.motion("constant", rate_hz=50.0, duration_s=8.0, still_s=STILL_S)
    return run(sim.to_stream(m, source="spin.csv"), runs=[RUN])


def _pixels(path: Path) -> NDArray[np.int16]:
    with Image.open(path) as img:
        return np.asarray(img.convert("RGB"), dtype=np.int16)


def _body_mask(rgb: NDArray[np.int16]) -> NDArray[np.bool_]:
    """Pixels of the first run's orange body (230, 120, 40), shaded: red well above green above blue."""
    r, g, b = rgb[..., 0], rgb[..., 1], rgb[..., 2]
    return (r > 90) & (r - g > 40) & (g - b > 25)


def _changed(a: NDArray[np.int16], b: NDArray[np.int16]) -> float:
    """Fraction of pixels whose colour differs by more than 24 levels on some channel."""
    return float(np.mean(np.abs(a - b).max(axis=-1) > 24))


@pytest.fixture(scope="module")
def shots(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    _require_renderer()
    folder = tmp_path_factory.mktemp("shots")
    env = {var: str(folder / var.lower()) for var in ("HOME", "XDG_CONFIG_HOME", "XDG_DATA_HOME", "XDG_CACHE_HOME")}
    saved = {var: os.environ.get(var) for var in env}
    os.environ.update(env)
    try:
        rrd = folder / "spin.rrd"
        rrw.save(rrd, _result())
        names = {"still_a": 1.0, "still_b": 2.5, "turn_a": 5.0, "turn_b": 6.5}
        paths = {k: folder / f"{k}.png" for k in names}
        shown = render.screenshots(rrd, [(paths[k], t) for k, t in names.items()], view=RUN)
        assert shown == list(names.values())
        paths["whole"] = folder / "whole.png"
        assert render.screenshot(rrd, paths["whole"]) == pytest.approx(8.0)
    finally:
        for var, value in saved.items():
            if value is None:
                os.environ.pop(var, None)
            else:
                os.environ[var] = value
    return paths


def test_whole_viewer_picture_is_not_blank(shots: dict[str, Path]) -> None:
    rgb = _pixels(shots["whole"])
    assert rgb.shape == (render.WINDOW_SIZE[1], render.WINDOW_SIZE[0], 3)
    assert rgb.std() > 10.0
    packed = (rgb[..., 0].astype(np.int32) << 16) | (rgb[..., 1].astype(np.int32) << 8) | rgb[..., 2]
    assert len(np.unique(packed)) > 200
    assert _body_mask(rgb).mean() > 0.002


def test_view_picture_shows_the_body(shots: dict[str, Path]) -> None:
    rgb = _pixels(shots["turn_a"])
    assert 0.2 * render.WINDOW_SIZE[0] < rgb.shape[1] < render.WINDOW_SIZE[0]
    assert rgb.std() > 10.0
    assert 0.01 < _body_mask(rgb).mean() < 0.5


def test_still_body_renders_the_same_at_two_times(shots: dict[str, Path]) -> None:
    a, b = _pixels(shots["still_a"]), _pixels(shots["still_b"])
    assert a.shape == b.shape
    assert _changed(a, b) < 0.001


def test_rotating_body_renders_differently_at_two_times(shots: dict[str, Path]) -> None:
    a, b = _pixels(shots["turn_a"]), _pixels(shots["turn_b"])
    assert _changed(a, b) > 0.01
    ma, mb = _body_mask(a), _body_mask(b)
    overlap = np.logical_and(ma, mb).sum() / np.logical_or(ma, mb).sum()
    assert overlap < 0.9
    # 1.5 rad of yaw moves the body's outline, not its size on screen much.
    assert 0.5 < ma.sum() / mb.sum() < 2.0


def test_missing_vulkan_is_an_error_saying_what_to_install(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(sys, "platform", "linux")
    monkeypatch.setattr(render, "VULKAN_ICD_DIRS", (str(tmp_path / "icd.d"),))
    monkeypatch.delenv("VK_ICD_FILENAMES", raising=False)
    monkeypatch.delenv("VK_DRIVER_FILES", raising=False)
    rrd = tmp_path / "x.rrd"
    rrw.save(rrd, _result())
    with pytest.raises(OutputError) as info:
        render.screenshot(rrd, tmp_path / "x.png")
    message = str(info.value)
    assert "\n" not in message
    assert message.startswith(f"{tmp_path / 'x.png'}: headless rendering needs Vulkan")
    assert "apt-get install mesa-vulkan-drivers" in message
    assert not (tmp_path / "x.png").exists()


def test_missing_recording_is_an_error(tmp_path: Path) -> None:
    with pytest.raises(OutputError, match="no such file"):
        render.screenshot(tmp_path / "none.rrd", tmp_path / "x.png")


def test_time_outside_the_recording_is_refused(tmp_path: Path) -> None:
    _require_renderer()
    rrd = tmp_path / "x.rrd"
    rrw.save(rrd, _result())
    with pytest.raises(ConfigError, match=r"^at_s 9: expected seconds within 0\.\.8 of x\.rrd"):
        render.screenshot(rrd, tmp_path / "x.png", at_s=9.0)
    assert not (tmp_path / "x.png").exists()


def test_view_screenshot_without_save_leaves_only_the_picture(tmp_path: Path) -> None:
    _require_renderer()
    outcome = rrw.view(_result(), screenshot=tmp_path / "v.png", at_s=4.0)
    assert outcome.saved is None
    assert outcome.port is None
    assert sorted(p.name for p in tmp_path.iterdir() if p.is_file()) == ["v.png"]
    with Image.open(io.BytesIO((tmp_path / "v.png").read_bytes())) as img:
        assert img.size == render.WINDOW_SIZE


def test_cli_view_screenshot_at_a_time(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from click.testing import CliRunner

    from imuprop.cli import cli

    _require_renderer()
    monkeypatch.chdir(tmp_path)
    log, png = tmp_path / "spin.csv", tmp_path / "spin.png"
    runner = CliRunner()
    done = runner.invoke(cli, ["simulate", "constant", "-o", str(log), "--rate", "50", "--duration", "4"])
    assert done.exit_code == 0, done.stderr
    done = runner.invoke(cli, ["view", str(log), "--runs", RUN, "--screenshot", str(png), "--at", "1.5"])
    assert done.exit_code == 0, done.stderr
    assert done.stderr.strip() == f"wrote {png}"
    rgb = _pixels(png)
    assert rgb.shape == (render.WINDOW_SIZE[1], render.WINDOW_SIZE[0], 3)
    assert _body_mask(rgb).mean() > 0.002
    assert sorted(p.name for p in tmp_path.iterdir() if p.is_file()) == ["spin.csv", "spin.png"]


def test_spawned_viewer_receives_the_recording_and_its_blueprint(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import signal
    import time

    import psutil
    from rerun.experimental import ViewerClient

    _require_renderer()
    # The viewer imuprop spawns, made headless by a wrapper so that it runs without a display.
    real = rrw.rerun_executable()
    wrapper = tmp_path / "rerun-headless"
    wrapper.write_text(f'#!/bin/sh\nexec "{real}" --headless --hide-welcome-screen "$@"\n')
    wrapper.chmod(0o755)
    monkeypatch.setenv("RERUN_CLI_PATH", str(wrapper))
    monkeypatch.setenv("DISPLAY", ":imuprop-test")
    monkeypatch.setenv("WGPU_BACKEND", "vulkan")
    viewer = rrw.spawn(_result())
    try:
        client = ViewerClient.connect(f"rerun+http://127.0.0.1:{viewer.port}/proxy")
        deadline = time.monotonic() + 30
        state = client.get_state()
        while not (state.recordings and state.views) and time.monotonic() < deadline:
            time.sleep(0.2)
            state = client.get_state()
        assert len(state.recordings) == 1
        timelines = {t.name: t for t in state.recordings[0].timelines}
        assert set(timelines) >= {"stamp", "elapsed"}
        assert timelines["elapsed"].end == 8_000_000_000
        assert RUN in {v.name for v in state.views}
        # It listens on the loopback address only.
        listening = [c.laddr for c in psutil.Process(viewer.pid).net_connections("tcp") if c.status == "LISTEN"]
        assert listening
        assert {addr.ip for addr in listening} == {"127.0.0.1"}
        assert viewer.port in {addr.port for addr in listening}
    finally:
        os.kill(viewer.pid, signal.SIGTERM)


# --- The whole layout for 1, 3 and 6 runs, view by view --------------------------

LAYOUT_RUNS = {
    1: ("quat/exp/linear",),
    3: ("quat/exp/linear", "matrix/forward/zoh", "euler/rk4/linear"),
    6: (
        "quat/exp/linear",
        "quat/forward/zoh",
        "matrix/exp/linear",
        "matrix/forward/zoh",
        "euler/rk4/linear",
        "euler/forward/zoh",
    ),
}


def _color_pixels(rgb: NDArray[np.int16], color: tuple[int, int, int], tol: int = 30) -> NDArray[np.bool_]:
    """Pixels within ``tol`` levels of ``color`` on every channel (a line's core)."""
    return np.asarray(np.abs(rgb - np.array(color, dtype=np.int16)).max(axis=-1) <= tol)


def _shaded_pixels(rgb: NDArray[np.int16], color: tuple[int, int, int]) -> NDArray[np.bool_]:
    """Pixels that are ``color`` lit more or less brightly (a solid 3D body): s·color for s in [0.35, 1.3]."""
    c = np.array(color, dtype=np.float64)
    s = (rgb.astype(np.float64) @ c) / (c @ c)
    residual = np.abs(rgb - s[..., None] * c).max(axis=-1)
    return np.asarray((s > 0.35) & (s < 1.3) & (residual < 22) & (rgb.max(axis=-1) > 50))


@pytest.fixture(scope="module")
def layout_shots(tmp_path_factory: pytest.TempPathFactory) -> dict[int, tuple[PipelineResult, dict[str | None, Path]]]:
    """Per run count: the result and a PNG of every view by name (``None``: the whole window)."""
    from imuprop.rerun.blueprint import EVENTS_VIEW, LEGEND_VIEW, view_titles

    _require_renderer()
    folder = tmp_path_factory.mktemp("layout")
    env = {var: str(folder / var.lower()) for var in ("HOME", "XDG_CONFIG_HOME", "XDG_DATA_HOME", "XDG_CACHE_HOME")}
    saved = {var: os.environ.get(var) for var in env}
    os.environ.update(env)
    out: dict[int, tuple[PipelineResult, dict[str | None, Path]]] = {}
    try:
        for n, runs in LAYOUT_RUNS.items():
            m = sim.motion("coning", rate_hz=50.0, duration_s=6.0)
            result = run(sim.to_stream(m, source="cone.csv"), runs=list(runs))
            rrd = folder / f"cone{n}.rrd"
            rrw.save(rrd, result)
            names: list[str | None] = [None, *runs, *view_titles(result).values(), LEGEND_VIEW, EVENTS_VIEW]
            paths = {name: folder / f"{n}-{k}.png" for k, name in enumerate(names)}
            render.screenshots(rrd, [(paths[name], None) for name in names], views=names)
            out[n] = (result, paths)
    finally:
        for var, value in saved.items():
            if value is None:
                os.environ.pop(var, None)
            else:
                os.environ[var] = value
    return out


@pytest.mark.parametrize("n", sorted(LAYOUT_RUNS))
def test_no_view_is_blank_and_the_views_fill_the_window(
    layout_shots: dict[int, tuple[PipelineResult, dict[str | None, Path]]], n: int
) -> None:
    _, paths = layout_shots[n]
    area = 0
    title_px = 24  # a view's picture leaves out its title bar
    for name, path in paths.items():
        rgb = _pixels(path)
        packed = (rgb[..., 0].astype(np.int32) << 16) | (rgb[..., 1].astype(np.int32) << 8) | rgb[..., 2]
        assert rgb.std() > 8.0, name
        assert len(np.unique(packed)) > 40, name
        if name is not None:
            area += (rgb.shape[0] + title_px) * rgb.shape[1]
    # No empty cell: the views cover the window but its top bar and time panel.
    width, height = render.WINDOW_SIZE
    assert area > 0.9 * width * (height - 70)


@pytest.mark.parametrize("n", sorted(LAYOUT_RUNS))
def test_each_3d_view_shows_its_run_in_its_colour_and_no_other(
    layout_shots: dict[int, tuple[PipelineResult, dict[str | None, Path]]], n: int
) -> None:
    from imuprop.palette import run_color

    result, paths = layout_shots[n]
    for i, out in enumerate(result.runs):
        rgb = _pixels(paths[out.trajectory.label])
        own = _shaded_pixels(rgb, run_color(i)).mean()
        assert own > 0.003, out.trajectory.label
        for j in range(len(result.runs)):
            if j != i:
                # Only the body's axis arrows (red, green, blue) may come near another run's colour.
                assert _shaded_pixels(rgb, run_color(j)).mean() < 0.15 * own, (out.trajectory.label, j)


@pytest.mark.parametrize("n", sorted(LAYOUT_RUNS))
def test_every_run_shows_in_its_colour_across_each_plot(
    layout_shots: dict[int, tuple[PipelineResult, dict[str | None, Path]]], n: int
) -> None:
    """Each run's line is seen in each plot, at its start and at its end: nothing covers it."""
    from imuprop.palette import AXIS_COLORS, run_color
    from imuprop.rerun.blueprint import view_titles

    result, paths = layout_shots[n]
    titles = view_titles(result)
    for origin, title in titles.items():
        rgb = _pixels(paths[title])
        width = rgb.shape[1]
        if origin == "plots/gyro":
            colors = list(AXIS_COLORS)
        else:
            colors = [
                run_color(i)
                for i, o in enumerate(result.runs)
                if origin != "plots/numerical" or o.trajectory.method != "euler"
            ]
        for color in colors:
            mask = _color_pixels(rgb, color)
            assert mask.sum() > 30, (title, color)
            columns = np.flatnonzero(mask.any(axis=0))
            assert columns.min() < 0.2 * width, (title, color)
            assert columns.max() > 0.85 * width, (title, color)


@pytest.mark.parametrize("n", sorted(LAYOUT_RUNS))
def test_the_colour_key_names_every_run_the_reference_and_the_axes_in_order(
    layout_shots: dict[int, tuple[PipelineResult, dict[str | None, Path]]], n: int
) -> None:
    from imuprop.palette import AXIS_COLORS, REFERENCE_ON_DARK, run_color
    from imuprop.rerun.blueprint import LEGEND_VIEW

    result, paths = layout_shots[n]
    rgb = _pixels(paths[LEGEND_VIEW])
    entries = [run_color(i) for i in range(len(result.runs))] + [REFERENCE_ON_DARK, *AXIS_COLORS]
    centres = []
    for color in entries:
        # The swatch and its label, both in the entry's colour.
        mask = _color_pixels(rgb, color, 24)
        assert mask.sum() > 20, color
        centres.append(float(np.median(np.flatnonzero(mask.sum(axis=0) > 0))))
    assert centres == sorted(centres)
    assert np.min(np.diff(centres)) > 100  # far enough apart for the labels not to overlap
