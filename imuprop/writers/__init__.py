"""Writers: one module per output format, chosen by the output path's suffix.

Each module provides ``write(path: Path, result: PipelineResult, bar: Progress) -> list[Path]``
(the files written). ``bar`` counts the runs' samples (:func:`samples`), and a
writer advances it as it writes them: by the rows of each slice of a text
table, by a run's samples after each run, by the log's time written for ROS
messages, by a share a row of panels of a figure and one for saving it (the
bar shows on a terminal when writing lasts); :func:`write_reference` writes the
reference as associated with the runs (:mod:`imuprop.writers.associated`).
Figures (``.png``, ``.pdf``, ``.svg``, :mod:`imuprop.writers.plots`) show every
run in one file. A path without a suffix is a ROS 2 bag folder, written by
:mod:`imuprop.writers.ros` like ``.mcap``; only that writer takes ``with_input``.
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
from imuprop.errors import ConfigError, OutputError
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
    ".mcap": "imuprop.writers.ros",
}
#: The writer of an output without a suffix: a ROS 2 bag folder.
FOLDER_WRITER = "imuprop.writers.ros"
#: The writers that can copy the input log's own messages beside the results.
WITH_INPUT = frozenset({".mcap", ""})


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
            should be, no permission to write, or an input in the way; a name
            ending in a dot, or that is only a suffix (``out.``, ``.csv``:
            without a suffix, a path is a ROS 2 bag folder).
    """
    if suffixes is None and not Path(path).suffix:
        outputs.check_folder_name(path, tuple(WRITERS))
        return outputs.check_output(path, suffixes=("",), inputs=inputs, option="a ROS 2 bag folder")
    allowed = tuple(WRITERS) if suffixes is None else tuple(suffixes)
    return outputs.check_output(path, suffixes=allowed, inputs=inputs, option=option)


def check_with_input(paths: Sequence[str | Path], logs: Sequence[str | Path]) -> None:
    """Refuse ``with_input`` unless an output can copy the input's messages and every log has messages.

    Raises:
        ConfigError: no ``.mcap`` output nor ROS 2 bag folder among ``paths``, or a log that is a table.
    """
    if not any(Path(p).suffix.lower() in WITH_INPUT for p in paths):
        raise ConfigError(
            f"with_input: applies to .mcap outputs and ROS 2 bag folders, found {', '.join(map(str, paths)) or 'none'}",
            param="with_input",
        )
    from imuprop.writers.ros import check_input

    for log in logs:
        check_input(log)


def write(path: str | Path, result: PipelineResult, *, with_input: bool = False, progress: bool = False) -> list[Path]:
    """Write ``result`` to ``path`` in the format its suffix names; returns the files written.

    ``with_input`` also copies the input log's own messages (``.mcap`` and ROS 2 bag folders);
    ``progress`` draws a bar of the samples written on a terminal when writing lasts.
    """
    path = check_output(path)
    suffix = path.suffix.lower()
    module = importlib.import_module(WRITERS[suffix] if suffix else FOLDER_WRITER)
    try:
        with Progress(samples(result), f"writing {path.name}", enabled=progress) as bar:
            if with_input:
                check_with_input([path], [])
                written: list[Path] = module.write(path, result, bar, with_input=True)
            else:
                written = module.write(path, result, bar)
    except OSError as exc:
        raise OutputError(f"{path}: cannot write: {exc.strerror or exc}") from None
    return written


def samples(result: PipelineResult) -> int:
    """What a writer's bar counts: the samples of every run of ``result``."""
    return sum(run.trajectory.t_ns.size for run in result.runs)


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


__all__ = [
    "FOLDER_WRITER",
    "WITH_INPUT",
    "WRITERS",
    "check_output",
    "check_with_input",
    "run_paths",
    "samples",
    "write",
    "write_reference",
]
