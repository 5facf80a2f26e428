"""Readers, chosen by a registry keyed by suffix or directory shape.

Bags and MCAP files are containers: the registry names the class of each
(:class:`imuprop.readers.container.Container`), and one shared reading
(:mod:`imuprop.readers.container`) serves them all. Tables are read by
:mod:`imuprop.readers.tabular`, PX4 ULog files by :mod:`imuprop.readers.ulog`.
Either way the reading module provides:

* ``read(path: Path, options: ReadOptions) -> GyroStream`` — the gyro stream as
  recorded (no sorting, no dropping: :mod:`imuprop.quality` does that by policy);
* ``describe(path: Path, options: ReadOptions) -> dict`` — what is in the file
  for ``imuprop info`` (JSON-safe);
* for formats with orientation topics, ``read_orientation(path, topic, options)
  -> OrientationSeries``.

Modules are imported only when a file of theirs is opened, so that the
command line starts fast and a missing optional dependency hurts only its format.
"""

from __future__ import annotations

import contextlib
import importlib
from dataclasses import dataclass
from functools import partial
from pathlib import Path
from types import ModuleType
from typing import TYPE_CHECKING, Any

from imuprop.errors import ConfigError, InputError, lack_of_memory_as
from imuprop.model import GyroStream, OrientationSeries
from imuprop.readers.compressed import OPENERS, compressed_suffixes, compression

if TYPE_CHECKING:
    from imuprop.readers.container import Container


@dataclass(frozen=True)
class ReadOptions:
    """Options every reader accepts; each uses those that apply to its format.

    Attributes:
        topic: the IMU topic or channel (bags, MCAP), ``NAME[:INSTANCE]`` (ULog);
            ``None`` picks the only one (ULog: ``sensor_combined`` first).
        time_source: ``header`` (message stamps) or ``log`` (record time), bags
            and MCAP; ``None`` (not given) is ``header``. ULog: ``log`` is
            ``timestamp``, the default, ``header`` is ``timestamp_sample``.
        time_col: CSV column holding time, by name or 0-based index.
        gyro_cols: CSV columns holding ω x, y, z, by name or index.
        gyro_unit: ``rad/s`` or ``deg/s``: for CSV files whose header does not
            say; for bags and MCAP (rad/s by ROS convention) ``deg/s`` converts
            and is reported as a ``units`` event.
        time_unit: ``s``, ``ms``, ``us`` or ``ns`` for CSV files whose header does not say.
        delimiter: CSV delimiter; ``None`` detects ``,`` ``;`` tab or whitespace.
        skip_rows: CSV lines before the header to ignore (``None``: none).
        progress: show a progress bar on a terminal for long reads.
        input: ``rate`` or ``delta-angle``: what a CSV's gyro columns hold when
            their names do not say; ``None`` goes by the names.
    """

    topic: str | None = None
    time_source: str | None = None
    time_col: str | None = None
    gyro_cols: tuple[str, str, str] | None = None
    gyro_unit: str | None = None
    time_unit: str | None = None
    delimiter: str | None = None
    skip_rows: int | None = None
    progress: bool = False
    input: str | None = None

    def __post_init__(self) -> None:
        """Refuse values of the wrong type, as a library caller may pass them; a column index may be an int.

        Raises:
            ConfigError: naming the field.
        """
        for name in ("topic", "time_source", "gyro_unit", "time_unit", "delimiter", "input"):
            value = getattr(self, name)
            if value is not None and not isinstance(value, str):
                raise ConfigError(f"{name} {value!r}: expected text", param=name)
        if self.time_col is not None:
            object.__setattr__(self, "time_col", _column(self.time_col, "time_col"))
        if self.gyro_cols is not None:
            cols = self.gyro_cols.split(",") if isinstance(self.gyro_cols, str) else self.gyro_cols
            if not (isinstance(cols, list | tuple) and len(cols) == 3):
                raise ConfigError(f"gyro_cols {self.gyro_cols!r}: expected three columns X,Y,Z", param="gyro_cols")
            object.__setattr__(self, "gyro_cols", tuple(_column(c, "gyro_cols") for c in cols))
        if self.skip_rows is not None and not (
            isinstance(self.skip_rows, int) and not isinstance(self.skip_rows, bool) and self.skip_rows >= 0
        ):
            raise ConfigError(f"skip_rows {self.skip_rows!r}: expected a number of lines, 0 or more", param="skip_rows")
        if not isinstance(self.progress, bool):
            raise ConfigError(f"progress {self.progress!r}: expected True or False", param="progress")


def _column(value: object, name: str) -> str:
    """A column named or indexed (an int is taken as its 0-based index, as text), else ConfigError."""
    if isinstance(value, int) and not isinstance(value, bool) and value >= 0:
        return str(value)
    if isinstance(value, str):
        return value
    raise ConfigError(f"{name} {value!r}: expected a column name or 0-based index", param=name)


@dataclass(frozen=True)
class ReaderSpec:
    """A registry entry: which paths a format claims, and what opens them.

    Attributes:
        module: the module of the container class, or of a table reader.
        format: ``csv``, ``ros1``, ``ros2``, ``mcap`` or ``ulog``.
        suffixes: file name endings claimed.
        directory: whether the format is a directory (a ROS 2 bag).
        container: the container class in ``module`` (its ``open(path)`` opens
            one); ``None`` for a table, whose module reads it itself.
    """

    module: str
    format: str
    suffixes: tuple[str, ...] = ()
    directory: bool = False
    container: str | None = None

    def load(self) -> ModuleType:
        """The module with ``read(path, options)`` and ``describe(path, options)`` for this format."""
        return importlib.import_module("imuprop.readers.container" if self.container else self.module)

    def open(self, path: Path) -> Container:
        """The container at ``path``, opened.

        Raises:
            InputError: a table, or a file the container class cannot open.
        """
        if self.container is None:
            raise InputError(f"{path}: expected a bag or MCAP file, found a table")
        opener = getattr(importlib.import_module(self.module), self.container).open
        return opener(path)  # type: ignore[no-any-return]


_TABLES = (".csv", ".tsv", ".txt", ".dat")
REGISTRY: tuple[ReaderSpec, ...] = (
    ReaderSpec("imuprop.readers.tabular", "csv", (*_TABLES, *compressed_suffixes(_TABLES))),
    # .bag.active: what a ROS 1 recorder that crashed leaves, without its index section.
    ReaderSpec("imuprop.readers.ros1", "ros1", (".bag", ".bag.active"), container="Ros1Bag"),
    ReaderSpec("imuprop.readers.ros2", "ros2", (".db3",), directory=True, container="Ros2Bag"),
    ReaderSpec("imuprop.readers.mcap", "mcap", (".mcap",), container="McapFile"),
    ReaderSpec("imuprop.readers.ulog", "ulog", (".ulg",)),
)


def _kind(mode: int) -> str:
    import stat

    kinds = ((stat.S_ISFIFO, "a named pipe (FIFO)"), (stat.S_ISCHR, "a character device"),
             (stat.S_ISBLK, "a block device"), (stat.S_ISSOCK, "a socket"), (stat.S_ISDIR, "a folder"))  # fmt: skip
    return next((name for test, name in kinds if test(mode)), "not a regular file")


def check_regular_file(path: Path, what: str = "log") -> None:
    """Refuse anything but a regular file (after symlinks) where a file is read.

    A named pipe would block or be read once only, a device (``/dev/zero``)
    never ends; neither has a size to bound the reading by.

    Raises:
        InputError: ``path`` is missing, a folder, a FIFO, a device or a socket.
    """
    import stat

    try:
        mode = path.stat().st_mode
    except OSError as exc:
        raise InputError(f"{path}: cannot read the {what}: {exc.strerror or exc}") from None
    if not stat.S_ISREG(mode):
        raise InputError(f"{path}: expected the {what} as a regular file, found {_kind(mode)}")


def find_reader(path: Path) -> ReaderSpec:
    """The registry entry for ``path``.

    Raises:
        InputError: the path does not exist or no reader claims it.
    """
    if not path.exists():
        raise InputError(f"{path}: no such file or directory")
    if path.is_dir():
        metadata = path / "metadata.yaml"
        for part in [*path.glob("*.mcap"), *path.glob("*.db3"), *([metadata] if metadata.exists() else [])]:
            check_regular_file(part, "bag file")
        if (path / "metadata.yaml").is_file() or _lone_storage(path) is not None:
            return next(s for s in REGISTRY if s.directory)
        raise InputError(_not_a_bag(path))
    check_regular_file(path)
    suffix = path.suffix.lower()
    name = path.name.lower()
    for spec in REGISTRY:
        if suffix in spec.suffixes or any(name.endswith(s) for s in spec.suffixes if s.count(".") > 1):
            return spec
    known = ", ".join(sorted({s for spec in REGISTRY for s in spec.suffixes if compression(Path(s)) is None}))
    raise InputError(
        f"{path}: unknown log format {suffix or '(no suffix)'!r}; expected one of {known} "
        f"(tables also as {'/'.join(OPENERS)}) or a bag directory"
    )


#: Files of a ROS 2 bag's storage: MCAP or sqlite3 (with the sqlite3 side files of an open database).
STORAGE_SUFFIXES = (".mcap", ".db3")
_SIDE_FILES = ("-shm", "-wal", "-journal")


def _entries(path: Path) -> list[Path]:
    """A folder's entries, hidden ones left out, sorted."""
    return sorted(e for e in path.iterdir() if not e.name.startswith("."))


def _lone_storage(path: Path) -> Path | None:
    """The one storage file of a folder without ``metadata.yaml`` that holds nothing else, or ``None``.

    Such a folder is what a ROS 2 recorder that crashed before writing its
    metadata leaves; a folder holding other files too is not taken for a bag.
    """
    entries = _entries(path)
    storages = [e for e in entries if e.is_file() and e.suffix.lower() in STORAGE_SUFFIXES]
    sides = {s.name + side for s in storages for side in _SIDE_FILES}
    others = [e for e in entries if e not in storages and e.name not in sides]
    return storages[0] if len(storages) == 1 and not others else None


def _is_bag_folder(path: Path) -> bool:
    return path.is_dir() and ((path / "metadata.yaml").is_file() or _lone_storage(path) is not None)


def _not_a_bag(path: Path) -> str:
    """Why a folder without ``metadata.yaml`` is no bag: the bags it holds, its storage files, or its other files."""
    entries = _entries(path)
    bags = [e.name for e in entries if _is_bag_folder(e)]
    if bags:
        return (
            f"{path}: expected a file or a ROS 2 bag directory, found a directory of {len(bags)} bag(s): "
            f"{', '.join(bags)}; name one of them"
        )
    storages = [e.name for e in entries if e.is_file() and e.suffix.lower() in STORAGE_SUFFIXES]
    found = "a directory without one"
    if len(storages) > 1:
        found += f" and {len(storages)} storage files to join ({', '.join(storages)})"
    elif storages:
        others = [e.name for e in entries if e.name != storages[0] and not e.name.startswith(storages[0] + "-")]
        shown = ", ".join(others[:5]) + (f" and {len(others) - 5} more" if len(others) > 5 else "")
        found += f" holding {storages[0]} among other files ({shown}); name the file to read"
    return f"{path}: expected a file or a ROS 2 bag directory with metadata.yaml, found {found}"


def folder_notice(path: Path) -> str | None:
    """The notice for a folder read as a bag without ``metadata.yaml`` (from its only storage file), else ``None``."""
    if not path.is_dir() or (path / "metadata.yaml").is_file():
        return None
    lone = _lone_storage(path)
    if lone is None:
        return None
    return (
        f"{path}: no metadata.yaml; read as a ROS 2 bag from {lone.name}, the only file in the folder "
        "(what a recorder that stopped before writing its metadata leaves)"
    )


def out_of_memory(path: str | Path, exc: MemoryError) -> InputError:
    """A memory error while reading ``path`` as one line: the file, its size, and what could not be had."""
    size = ""
    with contextlib.suppress(OSError):
        size = f" ({Path(path).stat().st_size / 2**20:.1f} MiB on disk)"
    needed = " ".join(str(exc).split()) or "an allocation of unknown size failed"
    return InputError(f"{path}{size}: ran out of memory reading it: {needed}; free memory or read a smaller part")


def read(path: str | Path, **options: Any) -> GyroStream:
    """Read the gyro stream of a log file or bag directory.

    Args:
        path: a ``.csv``/``.tsv``/``.txt`` table, ``.bag`` (ROS 1), ``.db3`` or a
            ROS 2 bag directory, ``.mcap``, or ``.ulg`` (PX4 ULog).
        **options: fields of :class:`ReadOptions`.

    Returns:
        The stream as recorded (see :class:`~imuprop.model.GyroStream`).
    """
    path = Path(path)
    spec = find_reader(path)
    with lack_of_memory_as(partial(out_of_memory, path)):
        return spec.load().read(path, check_options(path, spec, ReadOptions(**options)))  # type: ignore[no-any-return]


def describe(path: str | Path, **options: Any) -> dict[str, Any]:
    """What a log holds, for ``imuprop info`` (JSON-safe)."""
    path = Path(path)
    spec = find_reader(path)
    with lack_of_memory_as(partial(out_of_memory, path)):
        return spec.load().describe(path, check_options(path, spec, ReadOptions(**options)))  # type: ignore[no-any-return]


def read_orientation_topic(path: str | Path, topic: str, **options: Any) -> OrientationSeries:
    """Read an orientation topic of any bag or MCAP as an :class:`~imuprop.model.OrientationSeries`.

    Args:
        path: ``.bag``, ``.db3``, ROS 2 bag directory, ``.mcap`` or ``.ulg``.
        topic: a PoseStamped, QuaternionStamped, Odometry or Imu topic (ULog: ``vehicle_attitude``).
        **options: fields of :class:`ReadOptions` (``time_source``).
    """
    path = Path(path)
    module = find_reader(path).load()
    if not hasattr(module, "read_orientation"):
        raise InputError(f"{path}: expected a bag, MCAP or ULog file to read topic {topic} from, found a table")
    return module.read_orientation(path, topic, ReadOptions(**options))  # type: ignore[no-any-return]


#: Options that mean something only for tables, and only for bags, MCAP and ULog files.
TABLE_OPTIONS = ("time_col", "gyro_cols", "time_unit", "delimiter", "skip_rows", "input")
CONTAINER_OPTIONS = ("topic", "time_source")


def check_options(path: Path, spec: ReaderSpec, options: ReadOptions) -> ReadOptions:
    """``options``, refused when one given does not apply to the format of ``path``.

    Raises:
        ConfigError: a CSV option (``time_col``, ``gyro_cols``, ``time_unit``,
            ``delimiter``) for a bag or MCAP file, or a bag option (``topic``,
            ``time_source``) for a table.
    """
    table = spec.format == "csv"
    wrong = TABLE_OPTIONS if not table else CONTAINER_OPTIONS
    if options.input not in (None, "rate", "delta-angle"):
        raise ConfigError(f"input {options.input!r}: expected rate or delta-angle", param="input")
    given = [name for name in wrong if getattr(options, name) is not None]
    if given:
        kind = "bag, MCAP and ULog" if table else "CSV"
        raise ConfigError(
            f"{', '.join(given)}: {'applies' if len(given) == 1 else 'apply'} to {kind} logs only; "
            f"{path} is a {'table' if table else spec.format} log",
            param=given[0],
        )
    return options


__all__ = [
    "REGISTRY",
    "ReadOptions",
    "ReaderSpec",
    "check_options",
    "check_regular_file",
    "describe",
    "find_reader",
    "folder_notice",
    "out_of_memory",
    "read",
    "read_orientation_topic",
]
