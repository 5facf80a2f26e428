"""Headless screenshots of a recording, rendered by Rerun's own viewer.

The viewer binary shipped with rerun-sdk runs with ``--headless`` (no window, no
display) on Vulkan; without a GPU, Mesa's software Vulkan driver (lavapipe, the
Debian package ``mesa-vulkan-drivers``) renders it. imuprop starts the viewer on
127.0.0.1 and a free port, opens the ``.rrd``, pauses at the requested time on the
``elapsed`` timeline through ``rerun.experimental.ViewerClient`` and takes the
picture, then stops the viewer.
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path
from typing import IO, Any

from imuprop.errors import ConfigError, OutputError
from imuprop.outputs import atomic_write_bytes
from imuprop.rerun.layout import TIMELINE_ELAPSED, WINDOW_SIZE
from imuprop.rerun.viewer import free_port, viewer_command, viewer_env, wait_for_port

VULKAN_ICD_DIRS = ("/usr/share/vulkan/icd.d", "/etc/vulkan/icd.d", "/usr/local/share/vulkan/icd.d")
INSTALL_HINT = (
    "install a Vulkan driver: on Debian/Ubuntu `apt-get install mesa-vulkan-drivers` "
    "(software rendering, no GPU needed)"
)
_STABLE_TRIES = 6


def renderer_problem() -> str | None:
    """Why headless rendering cannot work here, or ``None`` when it should.

    Checks that a Vulkan driver manifest (ICD) is installed on Linux; other systems
    have a native graphics driver.
    """
    if not sys.platform.startswith("linux"):
        return None
    if os.environ.get("VK_ICD_FILENAMES") or os.environ.get("VK_DRIVER_FILES"):
        return None
    for folder in VULKAN_ICD_DIRS:
        if any(Path(folder).glob("*.json")):
            return None
    return f"no Vulkan driver found in {', '.join(VULKAN_ICD_DIRS)}"


def check_renderer(png: Path) -> None:
    """Refuse, before any work is done, a screenshot ``png`` where headless rendering cannot work.

    Raises:
        OutputError: no Vulkan driver; the message names ``png`` and says what to install.
    """
    problem = renderer_problem()
    if problem is not None:
        raise OutputError(f"{png}: headless rendering needs Vulkan: {problem}; {INSTALL_HINT}")


def _log_tail(log: IO[bytes], lines: int = 3) -> str:
    log.flush()
    log.seek(0)
    text = log.read().decode("utf-8", "replace")
    kept = [ln.strip() for ln in text.splitlines() if ln.strip() and ("ERROR" in ln or "panic" in ln.lower())]
    return " | ".join(kept[-lines:])


def _wait_loaded(client: Any, proc: subprocess.Popen[bytes], png: Path, timeout_s: float) -> Any:
    """The viewer's state once it shows a recording and has finished loading it."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            break
        state = client.get_state()
        if state.recordings and not state.loading:
            return state
        time.sleep(0.1)
    raise OutputError(f"{png}: expected the viewer to load the recording within {timeout_s:g} s, found it did not")


def _elapsed_range_s(state: Any, rrd: Path) -> tuple[float, float]:
    for rec in state.recordings:
        for timeline in rec.timelines:
            if timeline.name == TIMELINE_ELAPSED and timeline.start is not None and timeline.end is not None:
                return timeline.start / 1e9, timeline.end / 1e9
    raise ConfigError(f"{rrd}: expected an imuprop recording with an {TIMELINE_ELAPSED!r} timeline, found none")


def _view_id(state: Any, view: str, rrd: Path) -> str:
    names = [v.name for v in state.views]
    for v in state.views:
        if v.name == view:
            return str(v.view_id)
    raise ConfigError(f"{rrd}: expected a view named {view!r}, found {', '.join(map(repr, names)) or 'none'}")


def _start_viewer(rrd: Path, window_size: tuple[int, int], log: IO[bytes]) -> tuple[subprocess.Popen[bytes], int]:
    port = free_port()
    env = viewer_env()
    env.setdefault("WGPU_BACKEND", "vulkan")
    cmd = viewer_command(
        port, "--headless", "--hide-welcome-screen", "--window-size", f"{window_size[0]}x{window_size[1]}", str(rrd)
    )
    proc = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=log, stderr=subprocess.STDOUT, env=env)
    return proc, port


def _connect(proc: subprocess.Popen[bytes], port: int, png: Path, log: IO[bytes], timeout_s: float) -> tuple[Any, Any]:
    """The viewer's client and its state once loaded; failures name ``png``, the picture asked for."""
    from rerun.experimental import ViewerClient

    try:
        wait_for_port(port, proc, timeout_s)
        client = ViewerClient.connect(f"rerun+http://127.0.0.1:{port}/proxy")
        return client, _wait_loaded(client, proc, png, timeout_s)
    except (OutputError, RuntimeError, ConnectionError) as exc:
        tail = _log_tail(log)
        if "adapter" in tail.lower() or "vulkan" in tail.lower():
            raise OutputError(
                f"{png}: the headless viewer found no graphics adapter ({tail}); {INSTALL_HINT}"
            ) from None
        raise OutputError(f"{png}: the headless viewer failed: {exc}{' (' + tail + ')' if tail else ''}") from None


def _capture(client: Any, t_s: float, view_id: str | None, png: Path) -> bytes:
    import numpy as np

    client.set_time(TIMELINE_ELAPSED, duration=np.timedelta64(round(t_s * 1e9), "ns"), play_state="paused")
    picture: bytes = client.take_screenshot(view_id)
    for _ in range(_STABLE_TRIES):
        again: bytes = client.take_screenshot(view_id)
        if again == picture:
            break
        picture = again
    if not picture:
        raise OutputError(f"{png}: expected a PNG from the viewer, found an empty answer")
    return picture


def _stop(proc: subprocess.Popen[bytes]) -> None:
    proc.terminate()
    try:
        proc.wait(timeout=10)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()


def screenshot(
    rrd: Path,
    png: Path,
    *,
    at_s: float | None = None,
    view: str | None = None,
    window_size: tuple[int, int] = WINDOW_SIZE,
    timeout_s: float = 60.0,
) -> float:
    """Render ``rrd`` to ``png`` with the headless viewer.

    Args:
        rrd: a recording written by :func:`imuprop.rerun.recording.save`.
        png: the picture to write.
        at_s: seconds since the first sample (the ``elapsed`` timeline); default the end.
        view: the name of one view to capture (e.g. a run label), default the whole viewer.
        window_size: viewer size (width, height) in logical points.
        timeout_s: how long the viewer may take to start and load the file.

    Returns:
        The time shown, in seconds since the first sample.

    Raises:
        OutputError: the renderer is unavailable (the message names ``png`` and says
            what to install), or the viewer failed.
        ConfigError: ``at_s`` outside the recording, or an unknown view.
    """
    return screenshots(rrd, [(png, at_s)], view=view, window_size=window_size, timeout_s=timeout_s)[0]


def screenshots(
    rrd: Path,
    shots: Sequence[tuple[Path, float | None]],
    *,
    view: str | None = None,
    views: Sequence[str | None] | None = None,
    window_size: tuple[int, int] = WINDOW_SIZE,
    timeout_s: float = 60.0,
) -> list[float]:
    """Render ``rrd`` at several times or of several views in one viewer session, one PNG each.

    Each picture is taken again until two consecutive renders agree, so that data
    still streaming into the viewer is not caught half drawn.

    Args:
        rrd: a recording written by :func:`imuprop.rerun.recording.save`.
        shots: ``(png path, seconds since the first sample or None for the end)`` pairs.
        view: as :func:`screenshot`, for every picture.
        views: per picture, the name of the view to capture (``None``: the whole
            viewer); overrides ``view``.
        window_size: as :func:`screenshot`.
        timeout_s: as :func:`screenshot`.

    Returns:
        The time shown in each picture, in seconds since the first sample.
    """
    rrd = Path(rrd)
    shots = [(Path(p), at) for p, at in shots]
    names = list(views) if views is not None else [view] * len(shots)
    if len(names) != len(shots):
        raise ValueError(f"expected one view per shot, found {len(names)} views for {len(shots)} shots")
    if not rrd.is_file():
        raise OutputError(f"{rrd}: expected a .rrd recording to render, found no such file")
    for png, _ in shots:
        if not png.parent.is_dir():
            raise OutputError(f"{png}: folder {png.parent} does not exist")
    if not shots:
        return []
    check_renderer(shots[0][0])
    pictures: list[tuple[Path, bytes]] = []
    shown: list[float] = []
    with tempfile.TemporaryFile(prefix="imuprop-viewer-") as log:
        proc, port = _start_viewer(rrd, window_size, log)
        try:
            client, state = _connect(proc, port, shots[0][0], log, timeout_s)
            start, end = _elapsed_range_s(state, rrd)
            for (png, at_s), name in zip(shots, names, strict=True):
                view_id = _view_id(state, name, rrd) if name is not None else None
                t = end if at_s is None else float(at_s)
                if not start <= t <= end:
                    raise ConfigError(
                        f"at_s {t:g}: expected seconds within {start:g}..{end:g} of {rrd.name}", param="at_s"
                    )
                pictures.append((png, _capture(client, t, view_id, png)))
                shown.append(t)
        finally:
            _stop(proc)
    for png, picture in pictures:
        atomic_write_bytes(png, picture)
    return shown


__all__ = ["INSTALL_HINT", "WINDOW_SIZE", "check_renderer", "renderer_problem", "screenshot", "screenshots"]
