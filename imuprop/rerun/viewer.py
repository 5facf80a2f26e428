"""The Rerun viewer as a separate process: finding it, starting it on 127.0.0.1, streaming to it.

The viewer binary is the one shipped with rerun-sdk. imuprop starts it listening
on 127.0.0.1 only, on a port free at the time, with an environment of its own
(:func:`viewer_env`).
"""

from __future__ import annotations

import importlib.util
import os
import shutil
import socket
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from imuprop.errors import OutputError
from imuprop.rerun.blueprint import blueprint
from imuprop.rerun.layout import MAX_TRANSFORMS
from imuprop.rerun.recording import log_result, new_recording

if TYPE_CHECKING:
    from imuprop.pipeline import PipelineResult


def display_available() -> bool:
    """Whether a native viewer window can open here (a desktop OS, or X11/Wayland on Linux)."""
    if sys.platform in ("darwin", "win32"):
        return True
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def no_display_error() -> OutputError:
    """The error of a viewer asked for where no window can open, saying what to do instead."""
    return OutputError(
        "rerun viewer: expected a display ($DISPLAY or $WAYLAND_DISPLAY), found none; "
        "use save_to='FILE.rrd' and open it with `rerun FILE.rrd` where there is one"
    )


def rerun_executable() -> str:
    """Path of the ``rerun`` viewer binary shipped with rerun-sdk (``$RERUN_CLI_PATH`` wins).

    Raises:
        OutputError: when no viewer binary is found.
    """
    override = os.environ.get("RERUN_CLI_PATH")
    if override:
        return override
    spec = importlib.util.find_spec("rerun_cli")
    exe = "rerun.exe" if sys.platform == "win32" else "rerun"
    if spec is not None and spec.submodule_search_locations:
        candidate = Path(next(iter(spec.submodule_search_locations))) / exe
        if candidate.is_file():
            return str(candidate)
    found = shutil.which("rerun")
    if found is None:
        raise OutputError(
            "rerun viewer: expected the `rerun` binary of rerun-sdk 0.41, found none (pip install rerun-sdk)"
        )
    return found


def free_port() -> int:
    """A TCP port on 127.0.0.1 that is free right now."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        port: int = s.getsockname()[1]
        return port


def viewer_env() -> dict[str, str]:
    """Environment for a viewer process started by imuprop: this one's, with quiet defaults.

    Variables the user set win over the defaults: no first-run analytics banner
    (``RERUN_APP_ONLY``), and only the viewer's errors logged (``RUST_LOG``), so
    that its warnings do not follow imuprop's one-line errors.
    """
    env = dict(os.environ)
    env.setdefault("RERUN_APP_ONLY", "true")
    env.setdefault("RUST_LOG", "error")
    return env


def viewer_command(port: int, *flags: str) -> list[str]:
    """The viewer's command line: listening on 127.0.0.1:``port``, then ``flags``."""
    return [rerun_executable(), "--bind", "127.0.0.1", "--port", str(port), *flags]


def wait_for_port(port: int, proc: subprocess.Popen[Any], timeout_s: float) -> None:
    """Block until ``proc`` accepts TCP connections on 127.0.0.1:``port``.

    Raises:
        OutputError: the process exited, or the port stayed closed for ``timeout_s``.
    """
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        code = proc.poll()
        if code is not None:
            raise OutputError(f"rerun viewer: expected it to start on port {port}, found it exited with status {code}")
        try:
            with socket.create_connection(("127.0.0.1", port), timeout=0.2):
                return
        except OSError:
            time.sleep(0.05)
    raise OutputError(f"rerun viewer: expected it to listen on 127.0.0.1:{port} within {timeout_s:g} s, found nothing")


@dataclass(frozen=True)
class SpawnedViewer:
    """A viewer process :func:`spawn` started: it listens on 127.0.0.1:``port``."""

    port: int
    pid: int


def spawn(result: PipelineResult, *, max_transforms: int = MAX_TRANSFORMS, timeout_s: float = 20.0) -> SpawnedViewer:
    """Open a native viewer (listening on 127.0.0.1 only) and stream ``result`` to it.

    The viewer keeps running after imuprop exits (it has a session of its own).

    Returns:
        The viewer's port and process id.

    Raises:
        OutputError: no display, or the viewer did not start.
    """
    if not display_available():
        raise no_display_error()
    port = free_port()
    proc = subprocess.Popen(
        viewer_command(port, "--expect-data-soon"),
        stdin=subprocess.DEVNULL,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        env=viewer_env(),
        start_new_session=True,
    )
    wait_for_port(port, proc, timeout_s)
    rec = new_recording(result)
    try:
        rec.connect_grpc(f"rerun+http://127.0.0.1:{port}/proxy", default_blueprint=blueprint(result))
        log_result(rec, result, max_transforms=max_transforms)
        rec.flush()
    finally:
        rec.disconnect()
    return SpawnedViewer(port, proc.pid)


__all__ = [
    "SpawnedViewer",
    "display_available",
    "free_port",
    "no_display_error",
    "rerun_executable",
    "spawn",
    "viewer_command",
    "viewer_env",
    "wait_for_port",
]
