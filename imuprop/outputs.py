"""Output paths checked before any work is done, atomic writes, and the per-run paths of several runs.

Every path the tool writes goes through :func:`check_output` (or
:func:`check_outputs` for all of a command's outputs at once) before the
pipeline runs: an output may not be an input, by resolved path or by device
and inode (so neither a symlink nor a hard link to an input gets through),
may not lie inside a folder that is read (a bag), and may not be named twice.

Every file is then written through :func:`atomic_path` / :func:`atomic_open`
(a text table through :func:`write_table`):
into a temporary file in the target's own folder, flushed and fsynced, and
renamed over the target. A write that fails or is interrupted leaves the
previous file as it was and no partial file; of two commands writing one path
at once, the file holds one of them whole.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Callable, Iterator, Sequence
from contextlib import closing, contextmanager
from pathlib import Path
from typing import IO, Any

from imuprop import ordered
from imuprop.errors import OutputError

#: Files a ROS 2 bag folder holds that are read with it (a storage file given alone has its folder read too).
_BAG_MARKERS = ("metadata.yaml",)


def _inode(path: Path) -> tuple[int, int] | None:
    """``(st_dev, st_ino)`` of what ``path`` names after symlinks, ``None`` when nothing is there."""
    try:
        st = path.stat()
    except OSError:
        return None
    return st.st_dev, st.st_ino


def _read_places(given: str | Path) -> list[Path]:
    """The input itself and, for a file in a bag folder, the folder it is read with."""
    source = Path(given)
    places = [source]
    if source.is_file() and any((source.parent / m).is_file() for m in _BAG_MARKERS):
        places.append(source.parent)
    return places


def _collides(path: Path, place: Path) -> bool:
    """Whether writing ``path`` would touch ``place`` (a file read, or a folder read whole)."""
    target, source = path.resolve(), place.resolve()
    if target == source or (place.is_dir() and source in target.parents):
        return True
    here = _inode(place)
    if here is None:
        return False
    if _inode(path) == here:  # a hard link, or a symlink the resolution above could not see through
        return True
    return place.is_dir() and any(_inode(parent) == here for parent in target.parents)


def _input_clash(path: Path, inputs: Sequence[str | Path | None]) -> str | None:
    """Why writing ``path`` would overwrite one of ``inputs``, or ``None``."""
    for given in inputs:
        if given is None or str(given) == "-":
            continue
        for place in _read_places(given):
            if _collides(path, place):
                what = "the input" if place == Path(given) else f"the bag folder {place} of the input"
                return f"refusing to overwrite {what} {given}; choose another output path"
    return None


def check_folder_name(path: str | Path, suffixes: Sequence[str]) -> None:
    """Refuse a path without a suffix (a ROS 2 bag folder) that reads as a suffix meant: ``out.``, ``.csv``.

    ``Path('out.').suffix`` and ``Path('.csv').suffix`` are empty, so either would name a folder.

    Raises:
        OutputError: the name ends in a dot, or is one of ``suffixes``.
    """
    name = Path(path).name
    if name.endswith(".") or name.lower() in suffixes:
        raise OutputError(
            f"{path}: expected a name with a suffix ({', '.join(suffixes)}) or a ROS 2 bag folder's name, "
            f"found {name!r}"
        )


def check_output(
    path: str | Path,
    *,
    suffixes: Sequence[str],
    inputs: Sequence[str | Path | None] = (),
    option: str = "the output",
    taken: Sequence[str | Path] = (),
    param: str | None = None,
) -> Path:
    """Validate an output path before any work is done.

    Args:
        path: the output file.
        suffixes: the suffixes allowed (lower case, with the dot: ``.rrd``); empty allows any.
        inputs: files or bag folders the command reads; an output that is one of
            them (by resolved path, or by device and inode through symlinks and
            hard links), or lies inside one, is refused rather than overwriting
            data. A file of a bag folder protects the folder too.
        option: what the path was given for, in the message about a wrong suffix.
        taken: outputs of the same command already checked; the same file again is refused.
        param: the caller's parameter the path was given as (``save_to``): the
            messages then start with it (``save_to 'x.png': …``) and carry it.

    Returns:
        ``path`` as a :class:`~pathlib.Path`.

    Raises:
        OutputError: a wrong suffix, a missing folder, a folder where the file
            should be, no permission to write, an input in the way, or an
            output given twice.
    """
    path = Path(path)
    head = str(path) if param is None else f"{param} {str(path)!r}"

    def refuse(message: str) -> OutputError:
        return OutputError(f"{head}: {message}", param=param)

    clash = _input_clash(path, inputs)
    if clash is not None:
        raise refuse(clash)
    for other in taken:
        if Path(other).resolve() == path.resolve() or (
            _inode(path) is not None and _inode(path) == _inode(Path(other))
        ):
            raise refuse(f"given twice as an output (also as {other}); each output needs its own path")
    allowed = tuple(suffixes)
    if allowed and path.suffix.lower() not in allowed:
        found = path.suffix or "(none)"
        if len(allowed) == 1:
            raise refuse(f"expected a {allowed[0]} file for {option}, found suffix {found!r}")
        raise refuse(f"unknown output suffix {found!r}; expected one of {', '.join(allowed)}")
    if not path.parent.is_dir():
        raise refuse(f"folder {path.parent} does not exist")
    if path.is_dir():
        raise refuse(f"expected a file path for {option}, found a folder")
    if path.exists() and not path.is_file():
        raise refuse(f"expected a regular file for {option}, found a special file")
    if not os.access(path if path.exists() else path.parent, os.W_OK) or not os.access(path.resolve().parent, os.W_OK):
        raise refuse(f"cannot write {option}: permission denied")
    return path


def check_outputs(
    outputs: Sequence[tuple[str | Path, Sequence[str], str] | tuple[str | Path, Sequence[str], str, str | None]],
    *,
    inputs: Sequence[str | Path | None] = (),
) -> list[Path]:
    """:func:`check_output` over all of a command's outputs: each ``(path, suffixes, option[, param])``.

    Raises:
        OutputError: as :func:`check_output`, or one file named by two outputs.
    """
    checked: list[Path] = []
    for path, suffixes, option, *param in outputs:
        checked.append(
            check_output(
                path, suffixes=suffixes, inputs=inputs, option=option, taken=checked, param=param[0] if param else None
            )
        )
    return checked


def _file_mode(target: Path) -> int:
    """The permission bits a new file gets (the umask's), or those of the file being replaced."""
    try:
        return target.stat().st_mode & 0o7777
    except OSError:
        umask = os.umask(0)
        os.umask(umask)
        return 0o666 & ~umask


def _fsync_dir(folder: Path) -> None:
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


@contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """A temporary path to write ``path``'s content to; renamed over ``path`` when the block succeeds.

    The temporary file lies in the target's folder (after symlinks, so a
    symlinked output keeps its link) and has the target's suffix. On success it
    is fsynced and renamed over the target; on any failure, an interrupt
    included, it is removed and the target is left as it was.

    Raises:
        OutputError: the folder cannot be written or the file cannot be completed.
    """
    target = Path(path).resolve()
    try:
        fd, name = tempfile.mkstemp(prefix=f".{target.stem}.", suffix=f".part{target.suffix}", dir=target.parent)
    except OSError as exc:
        raise OutputError(f"{path}: cannot write: {exc.strerror or exc}") from None
    os.close(fd)
    tmp = Path(name)
    try:
        yield tmp
        os.chmod(tmp, _file_mode(target))
        with tmp.open("rb+") as fh:
            os.fsync(fh.fileno())
        os.replace(tmp, target)
    except OSError as exc:
        raise OutputError(f"{path}: cannot write: {exc.strerror or exc}") from None
    finally:
        tmp.unlink(missing_ok=True)
    _fsync_dir(target.parent)


@contextmanager
def atomic_open(path: str | Path, mode: str = "w") -> Iterator[IO[str]]:
    """``open(path, mode)`` written atomically (see :func:`atomic_path`); text, UTF-8, Unix line ends."""
    with atomic_path(path) as tmp, tmp.open(mode, encoding="utf-8", newline="") as fh:
        yield fh
        fh.flush()


def atomic_write_bytes(path: str | Path, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically (see :func:`atomic_path`)."""
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)


def atomic_write_text(path: str | Path, text: str) -> None:
    """Write ``text`` (UTF-8) to ``path`` atomically (see :func:`atomic_path`)."""
    with atomic_open(path) as fh:
        fh.write(text)


#: Rows formatted at a time: their text (about 3 MB) stays in cache, and Arrow's cost per call is small beside it.
FORMAT_ROWS = 1 << 14
#: Slices formatted at once at most, each on its own thread (Arrow releases the GIL while it formats);
#: no more than :func:`imuprop.ordered.threads`.
FORMAT_THREADS = 2


def write_table(
    path: Path, first_line: str, arrays: list[Any], delimiter: str = ",", advance: Callable[[int], None] | None = None
) -> None:
    """Write ``first_line``, then one line per row of the Arrow ``arrays`` (columns), atomically.

    Arrow's CSV writer in C++: integers as they are, floats in their shortest
    form that reads back bit for bit, decimals with every digit of their scale,
    nothing quoted. The table is formatted :data:`FORMAT_ROWS` rows at a time,
    up to :data:`FORMAT_THREADS` slices at once, and written in order: the text
    in memory is a few slices, not the file. ``advance``, when given, is called with
    each slice's row count once it is written.
    """
    import pyarrow as pa
    import pyarrow.csv as pacsv

    table = pa.table(arrays, names=[f"c{k}" for k in range(len(arrays))])
    options = pacsv.WriteOptions(include_header=False, delimiter=delimiter, quoting_style="none")

    def text(start: int) -> Any:
        sink = pa.BufferOutputStream()
        pacsv.write_csv(table.slice(start, FORMAT_ROWS), sink, options)
        return sink.getvalue()

    threads = min(FORMAT_THREADS, ordered.threads())
    with atomic_path(path) as tmp, tmp.open("wb") as fh:
        fh.write((first_line + "\n").encode("utf-8"))
        slices = ordered.in_order(text, range(0, table.num_rows, FORMAT_ROWS), threads, "imuprop-csv-write")
        with closing(slices):
            for start, piece in zip(range(0, table.num_rows, FORMAT_ROWS), slices, strict=True):
                fh.write(piece)
                if advance is not None:
                    advance(min(FORMAT_ROWS, table.num_rows - start))


def run_paths(path: Path, labels: list[str]) -> list[Path]:
    """One output path per run label.

    The path as given when there is one run; ``<stem>.<method>-<solver>-<omega><suffix>``
    beside it (the label's ``/`` as ``-``) when there are several.
    """
    if len(labels) == 1:
        return [path]
    return [path.with_name(f"{path.stem}.{label.replace('/', '-')}{path.suffix}") for label in labels]


__all__ = [
    "atomic_open",
    "atomic_path",
    "atomic_write_bytes",
    "atomic_write_text",
    "check_output",
    "check_outputs",
    "run_paths",
    "write_table",
]
