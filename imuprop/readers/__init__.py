"""Readers: one module per container, chosen by a registry keyed by suffix or directory.

Each reader module provides two functions:

* ``read(path: Path, options: ReadOptions) -> GyroStream`` — the gyro stream as
  recorded (no sorting, no dropping: :mod:`imuprop.timing` does that by policy);
* ``describe(path: Path, options: ReadOptions) -> dict`` — what is in the file
  for ``imuprop info`` (JSON-safe).

Modules are imported only when a file of theirs is opened, so that the
command line starts fast and a missing optional dependency hurts only its format.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType
from typing import Any

from imuprop.errors import InputError
from imuprop.model import GyroStream


@dataclass(frozen=True)
class ReadOptions:
    """Options every reader accepts; each uses those that apply to its format.

    Attributes:
        topic: the IMU topic or channel (bags, MCAP); ``None`` picks the only one.
        time_source: ``header`` (message stamps) or ``log`` (record time).
        time_col: CSV column holding time, by name or 0-based index.
        gyro_cols: CSV columns holding ω x, y, z, by name or index.
        gyro_unit: ``rad/s`` or ``deg/s`` for CSV files whose header does not say.
        time_unit: ``s``, ``ms``, ``us`` or ``ns`` for CSV files whose header does not say.
        delimiter: CSV delimiter; ``None`` detects ``,`` ``;`` tab or whitespace.
        progress: show a progress bar on a terminal for long reads.
    """

    topic: str | None = None
    time_source: str = "header"
    time_col: str | None = None
    gyro_cols: tuple[str, str, str] | None = None
    gyro_unit: str | None = None
    time_unit: str | None = None
    delimiter: str | None = None
    progress: bool = False


@dataclass(frozen=True)
class ReaderSpec:
    """A registry entry: which paths a reader module claims."""

    module: str
    format: str
    suffixes: tuple[str, ...] = ()
    directory: bool = False

    def load(self) -> ModuleType:
        """Import the reader module."""
        return importlib.import_module(self.module)


REGISTRY: tuple[ReaderSpec, ...] = (
    ReaderSpec("imuprop.readers.tabular", "csv", (".csv", ".tsv", ".txt", ".dat")),
    ReaderSpec("imuprop.readers.rosbag", "ros1", (".bag",)),
    ReaderSpec("imuprop.readers.rosbag", "ros2", (".db3",), directory=True),
    ReaderSpec("imuprop.readers.mcap", "mcap", (".mcap",)),
)


def find_reader(path: Path) -> ReaderSpec:
    """The registry entry for ``path``.

    Raises:
        InputError: the path does not exist or no reader claims it.
    """
    if not path.exists():
        raise InputError(f"{path}: no such file or directory")
    if path.is_dir():
        if (path / "metadata.yaml").is_file():
            return next(s for s in REGISTRY if s.directory)
        raise InputError(
            f"{path}: expected a file or a ROS 2 bag directory with metadata.yaml, found a directory without one"
        )
    suffix = path.suffix.lower()
    for spec in REGISTRY:
        if suffix in spec.suffixes:
            return spec
    known = ", ".join(sorted({s for spec in REGISTRY for s in spec.suffixes}))
    raise InputError(
        f"{path}: unknown log format {suffix or '(no suffix)'!r}; expected one of {known} or a bag directory"
    )


def read(path: str | Path, **options: Any) -> GyroStream:
    """Read the gyro stream of a log file or bag directory.

    Args:
        path: a ``.csv``/``.tsv``/``.txt`` table, ``.bag`` (ROS 1), ``.db3`` or a
            ROS 2 bag directory, or ``.mcap``.
        **options: fields of :class:`ReadOptions`.

    Returns:
        The stream as recorded (see :class:`~imuprop.model.GyroStream`).
    """
    path = Path(path)
    return find_reader(path).load().read(path, ReadOptions(**options))  # type: ignore[no-any-return]


def describe(path: str | Path, **options: Any) -> dict[str, Any]:
    """What a log holds, for ``imuprop info`` (JSON-safe)."""
    path = Path(path)
    return find_reader(path).load().describe(path, ReadOptions(**options))  # type: ignore[no-any-return]


__all__ = ["REGISTRY", "ReadOptions", "ReaderSpec", "describe", "find_reader", "read"]
