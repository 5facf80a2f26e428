"""Output paths checked before any work is done, and the per-run paths of several runs.

Pure path checks: nothing is written here. The result writers (:mod:`imuprop.writers`)
and the Rerun recording (:mod:`imuprop.rerun`) both refuse a bad output with these
before the pipeline runs.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

from imuprop.errors import OutputError


def check_output(
    path: str | Path,
    *,
    suffixes: Sequence[str],
    inputs: Sequence[str | Path | None] = (),
    option: str = "the output",
    param: str | None = None,
) -> Path:
    """Validate an output path before any work is done.

    Args:
        path: the output file.
        suffixes: the suffixes allowed (lower case, with the dot: ``.rrd``).
        inputs: files or bag folders the command reads; an output that is one of
            them, or lies inside one, is refused rather than overwriting data.
        option: what the path was given for, in the message about a wrong suffix.
        param: the caller's parameter the path was given as (``save_to``): the
            messages then start with it (``save_to 'x.png': …``) and carry it.

    Returns:
        ``path`` as a :class:`~pathlib.Path`.

    Raises:
        OutputError: a wrong suffix, a missing folder, a folder where the file
            should be, no permission to write, or an input in the way.
    """
    path = Path(path)
    head = str(path) if param is None else f"{param} {str(path)!r}"

    def refuse(message: str) -> OutputError:
        return OutputError(f"{head}: {message}", param=param)

    target = path.resolve()
    for given in inputs:
        if given is None:
            continue
        source = Path(given).resolve()
        same_file = target.exists() and source.exists() and os.path.samefile(target, source)  # hard links too
        if same_file or target == source or source in target.parents:
            raise refuse(f"refusing to overwrite the input {given}; choose another output path")
    allowed = tuple(suffixes)
    if path.suffix.lower() not in allowed:
        found = path.suffix or "(none)"
        if len(allowed) == 1:
            raise refuse(f"expected a {allowed[0]} file for {option}, found suffix {found!r}")
        raise refuse(f"unknown output suffix {found!r}; expected one of {', '.join(allowed)}")
    if not path.parent.is_dir():
        raise refuse(f"folder {path.parent} does not exist")
    if path.is_dir():
        raise refuse(f"expected a file path for {option}, found a folder")
    if not os.access(path if path.exists() else path.parent, os.W_OK):
        raise refuse(f"cannot write {option}: permission denied")
    return path


def run_paths(path: Path, labels: list[str]) -> list[Path]:
    """One output path per run label.

    The path as given when there is one run; ``<stem>.<method>-<solver>-<omega><suffix>``
    beside it (the label's ``/`` as ``-``) when there are several.
    """
    if len(labels) == 1:
        return [path]
    return [path.with_name(f"{path.stem}.{label.replace('/', '-')}{path.suffix}") for label in labels]


__all__ = ["check_output", "run_paths"]
