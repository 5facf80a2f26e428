"""Writers: one module per output format, chosen by the output path's suffix.

Each module provides ``write(path: Path, result: PipelineResult, bar: Progress) -> list[Path]``,
advancing ``bar`` once per run it has written (the bar shows on a terminal when
writing lasts); :func:`write_reference` writes the reference as associated with
the runs (:mod:`imuprop.writers.associated`). Figures (``.png``, ``.pdf``, ``.svg``,
:mod:`imuprop.writers.plots`) show every run in one file.
Trajectory formats (CSV, TUM, Parquet) write one file per run: the path as
given when there is one run, ``<stem>.<method>-<solver>-<omega><suffix>``
beside it when there are several.
"""

from __future__ import annotations

import importlib
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

from imuprop import outputs
from imuprop.errors import OutputError
from imuprop.outputs import run_paths
from imuprop.progress import Progress

if TYPE_CHECKING:
    from imuprop.pipeline import PipelineResult

WRITERS: dict[str, str] = {
    ".csv": "imuprop.writers.csv",
    ".tum": "imuprop.writers.tum",
    ".parquet": "imuprop.writers.parquet",
    ".json": "imuprop.writers.report",
    ".rrd": "imuprop.writers.rrd",
    ".png": "imuprop.writers.plots",
    ".pdf": "imuprop.writers.plots",
    ".svg": "imuprop.writers.plots",
}


def check_output(
    path: str | Path,
    *,
    inputs: Sequence[str | Path | None] = (),
    suffixes: Sequence[str] | None = None,
    option: str = "the output",
) -> Path:
    """Validate an output path before any work is done (see :func:`imuprop.outputs.check_output`).

    Args:
        path: the output file.
        inputs: files or bag folders the command reads, never to be overwritten.
        suffixes: the suffixes allowed (default: every writer's).
        option: what the path was given for, in the message about a wrong suffix.

    Raises:
        OutputError: a wrong suffix, a missing folder, a folder where the file
            should be, no permission to write, or an input in the way.
    """
    allowed = tuple(WRITERS) if suffixes is None else tuple(suffixes)
    return outputs.check_output(path, suffixes=allowed, inputs=inputs, option=option)


def write(path: str | Path, result: PipelineResult, *, progress: bool = False) -> list[Path]:
    """Write ``result`` to ``path`` in the format its suffix names; returns the files written.

    ``progress`` draws a bar by run on a terminal when writing lasts.
    """
    path = check_output(path)
    module = importlib.import_module(WRITERS[path.suffix.lower()])
    try:
        with Progress(len(result.runs), f"writing {path.name}", enabled=progress) as bar:
            written: list[Path] = module.write(path, result, bar)
    except OSError as exc:
        raise OutputError(f"{path}: cannot write: {exc.strerror or exc}") from None
    return written


def write_reference(path: str | Path, result: PipelineResult) -> Path:
    """Write the reference as associated with the runs to ``path`` (``.tum`` or ``.csv``).

    See :mod:`imuprop.writers.associated`.
    """
    from imuprop.writers.associated import SUFFIXES
    from imuprop.writers.associated import write_reference as write_associated

    path = check_output(path, suffixes=SUFFIXES, option="the reference")
    try:
        return write_associated(path, result)
    except OSError as exc:
        raise OutputError(f"{path}: cannot write: {exc.strerror or exc}") from None


__all__ = ["WRITERS", "check_output", "run_paths", "write", "write_reference"]
