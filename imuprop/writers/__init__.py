"""Writers: one module per output format, chosen by the output path's suffix.

Each module provides ``write(path: Path, result: PipelineResult) -> None``.
Trajectory formats (CSV, TUM, Parquet) write one file per run: the path as
given when there is one run, ``<stem>.<method>-<solver>-<omega><suffix>``
beside it when there are several.
"""

from __future__ import annotations

import importlib
import os
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

from imuprop.errors import OutputError

if TYPE_CHECKING:
    from imuprop.pipeline import PipelineResult

WRITERS: dict[str, str] = {
    ".csv": "imuprop.writers.csv",
    ".tum": "imuprop.writers.tum",
    ".parquet": "imuprop.writers.parquet",
    ".json": "imuprop.writers.report",
    ".rrd": "imuprop.writers.rerun",
}


def check_output(
    path: str | Path,
    *,
    inputs: Sequence[str | Path | None] = (),
    suffixes: Sequence[str] | None = None,
    option: str = "the output",
) -> Path:
    """Validate an output path before any work is done.

    Args:
        path: the output file.
        inputs: files or bag folders the command reads; an output that is one of
            them, or lies inside one, is refused rather than overwriting data.
        suffixes: the suffixes allowed (default: every writer's).
        option: what the path was given for, in the message about a wrong suffix.

    Raises:
        OutputError: a wrong suffix, a missing folder, a folder where the file
            should be, no permission to write, or an input in the way.
    """
    path = Path(path)
    target = path.resolve()
    for given in inputs:
        if given is None:
            continue
        source = Path(given).resolve()
        same_file = target.exists() and source.exists() and os.path.samefile(target, source)  # hard links too
        if same_file or target == source or source in target.parents:
            raise OutputError(f"{path}: refusing to overwrite the input {given}; choose another output path")
    allowed = tuple(WRITERS) if suffixes is None else tuple(suffixes)
    if path.suffix.lower() not in allowed:
        found = path.suffix or "(none)"
        if len(allowed) == 1:
            raise OutputError(f"{path}: expected a {allowed[0]} file for {option}, found suffix {found!r}")
        raise OutputError(f"{path}: unknown output suffix {found!r}; expected one of {', '.join(allowed)}")
    if not path.parent.is_dir():
        raise OutputError(f"{path}: folder {path.parent} does not exist")
    if path.is_dir():
        raise OutputError(f"{path}: expected a file path for {option}, found a folder")
    if not os.access(path if path.exists() else path.parent, os.W_OK):
        raise OutputError(f"{path}: cannot write {option}: permission denied")
    return path


def write(path: str | Path, result: PipelineResult) -> list[Path]:
    """Write ``result`` to ``path`` in the format its suffix names; returns the files written."""
    path = check_output(path)
    module = importlib.import_module(WRITERS[path.suffix.lower()])
    try:
        written: list[Path] = module.write(path, result)
    except OSError as exc:
        raise OutputError(f"{path}: cannot write: {exc.strerror or exc}") from None
    return written


def run_paths(path: Path, labels: list[str]) -> list[Path]:
    """One output path per run label (see the module docstring)."""
    if len(labels) == 1:
        return [path]
    return [path.with_name(f"{path.stem}.{label.replace('/', '-')}{path.suffix}") for label in labels]


__all__ = ["WRITERS", "check_output", "run_paths", "write"]
