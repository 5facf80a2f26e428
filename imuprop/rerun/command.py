"""What ``imuprop view`` does with a pipeline result: save it, stream it to a viewer, render it.

Every output is checked (:func:`check_view_outputs`) before the pipeline runs; then
:func:`view` writes the ``.rrd``, the screenshot and/or opens a viewer, and says
what it did in one line each.
"""

from __future__ import annotations

import tempfile
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from imuprop.errors import ConfigError
from imuprop.outputs import check_outputs
from imuprop.rerun.layout import MAX_TRANSFORMS
from imuprop.rerun.recording import save
from imuprop.rerun.render import check_renderer
from imuprop.rerun.render import screenshot as render_screenshot
from imuprop.rerun.viewer import display_available, no_display_error, spawn

if TYPE_CHECKING:
    from imuprop.pipeline import PipelineResult


def default_save_path(result: PipelineResult, folder: Path | None = None) -> Path:
    """Where ``imuprop view`` saves the recording when there is no display.

    ``<log name>.rrd`` in ``folder`` (default: the current one), or
    ``<log name>-N.rrd`` with the first N that names no existing file: a
    default never overwrites anything.
    """
    name = Path(result.stream.source).name or "imuprop"
    stem = Path(name).stem or name
    base = folder or Path.cwd()
    path = base / f"{stem}.rrd"
    n = 1
    while path.exists():
        path = base / f"{stem}-{n}.rrd"
        n += 1
    return path


@dataclass(frozen=True)
class ViewOutcome:
    """What :func:`view` did, for the command line to report.

    Attributes:
        saved: the ``.rrd`` file written, if any.
        port: the port of the viewer spawned, if any.
        screenshot: the PNG written, if any.
        messages: one line each, for the user.
    """

    saved: Path | None
    port: int | None
    screenshot: Path | None
    messages: tuple[str, ...]


def check_view_outputs(
    save_to: Path | None = None,
    screenshot: Path | None = None,
    *,
    spawn_viewer: bool | None = None,
    inputs: Sequence[str | Path | None] = (),
) -> None:
    """Refuse, before any work is done, what :func:`view` could not deliver.

    Args:
        save_to: the ``.rrd`` to write, if any.
        screenshot: the PNG to write, if any.
        spawn_viewer: as :func:`view`.
        inputs: the files and folders read, never to be written (see :func:`imuprop.outputs.check_output`).

    Raises:
        OutputError: a wrong suffix, a missing folder, an input in the way, one path
            for both outputs, a screenshot where the headless renderer is missing, or
            ``spawn_viewer=True`` without a display.
    """
    wanted = [
        (given, (suffix,), what, param)
        for given, suffix, param, what in (
            (save_to, ".rrd", "save_to", "the recording"),
            (screenshot, ".png", "screenshot", "the screenshot"),
        )
        if given is not None
    ]
    check_outputs(wanted, inputs=inputs)
    if screenshot is not None:
        check_renderer(Path(screenshot))
    if spawn_viewer and not display_available():
        raise no_display_error()


def _check_at(result: PipelineResult, at_s: float) -> None:
    """Refuse, before anything is written, a screenshot time outside the stream."""
    t_ns = result.stream.t_ns
    end = float(t_ns[-1] - t_ns[0]) / 1e9 if t_ns.size else 0.0
    if not 0.0 <= at_s <= end:
        name = Path(result.stream.source).name or str(result.stream.source)
        raise ConfigError(f"at_s {at_s:g}: expected seconds within 0..{end:g} of {name}", param="at_s")


def _screenshot(
    result: PipelineResult, png: Path, *, saved: Path | None, at_s: float | None, max_transforms: int
) -> None:
    """Render the recording ``saved`` to ``png``, or one written for the purpose when nothing was saved."""
    if saved is not None:
        render_screenshot(saved, png, at_s=at_s)
        return
    with tempfile.TemporaryDirectory(prefix="imuprop-") as tmp:
        rrd = Path(tmp) / f"{Path(result.stream.source).stem or 'imuprop'}.rrd"
        save(rrd, result, max_transforms=max_transforms)
        render_screenshot(rrd, png, at_s=at_s)


def view(
    result: PipelineResult,
    *,
    save_to: Path | None = None,
    spawn_viewer: bool | None = None,
    screenshot: Path | None = None,
    at_s: float | None = None,
    max_transforms: int = MAX_TRANSFORMS,
    folder: Path | None = None,
) -> ViewOutcome:
    """``imuprop view``: save, spawn a viewer and/or render a screenshot of one recording.

    Args:
        result: what :func:`imuprop.pipeline.run` returned.
        save_to: write the recording to this ``.rrd`` file.
        spawn_viewer: ``True`` opens a viewer (an error without a display), ``False``
            never does, ``None`` opens one when there is a display and nothing else
            was asked for.
        screenshot: render the recording headless to this PNG (see :mod:`imuprop.rerun.render`).
        at_s: time of the screenshot in seconds since the first sample (default: the end).
        max_transforms: decimation threshold of the orientation rows.
        folder: where the recording goes when nothing else was asked for and there is
            no display (default: the current folder).
    """
    check_view_outputs(save_to, screenshot, spawn_viewer=spawn_viewer, inputs=(result.stream.source,))
    if screenshot is not None and at_s is not None:
        _check_at(result, at_s)
    messages: list[str] = []
    saved: Path | None = None
    if save_to is not None:
        saved = Path(save_to)
        save(saved, result, max_transforms=max_transforms)
        messages.append(f"wrote {saved}")
    shot: Path | None = None
    if screenshot is not None:
        shot = Path(screenshot)
        _screenshot(result, shot, saved=saved, at_s=at_s, max_transforms=max_transforms)
        messages.append(f"wrote {shot}")
    want_spawn = spawn_viewer
    if want_spawn is None:
        want_spawn = saved is None and shot is None and display_available()
    port: int | None = None
    if want_spawn:
        port = spawn(result, max_transforms=max_transforms).port
        messages.append(f"streamed the recording to a Rerun viewer on 127.0.0.1:{port}")
    elif saved is None and shot is None:
        saved = default_save_path(result, folder)
        save(saved, result, max_transforms=max_transforms)
        messages.append(f"no display found: wrote {saved}; open it with `rerun {saved}` where there is a display")
    return ViewOutcome(saved, port, shot, tuple(messages))


__all__ = ["ViewOutcome", "check_view_outputs", "default_save_path", "view"]
