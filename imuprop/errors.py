"""The one error family of imuprop.

Every error a user can cause (a bad file, a bad option, data that cannot be
integrated) is an :class:`ImuPropError`. Its message is a single line that
names the file or parameter, what was expected and what was found. The command
line prints it and exits with status 1; anything else escaping is a bug.

The library names its own parameters, never command-line flags. An error about
one parameter carries its name in :attr:`ImuPropError.param`, and its message
starts with that name (``on_gap 'error': ...``); the command line swaps that
leading name for the flag (``--on-gap error: ...``). This module imports
nothing but the standard library's, so that importing it costs nothing.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from contextlib import contextmanager


class ImuPropError(Exception):
    """Base class of every error imuprop raises on purpose.

    Attributes:
        param: the library parameter the error is about (``on_gap``,
            ``time_offset_ns``), or ``None`` when it is about data. When set, the
            message starts with it.
    """

    def __init__(self, message: str, *, param: str | None = None) -> None:
        # One line, always: the CLI prints the message as is.
        text = " ".join(str(message).split())
        if param is not None and not text.startswith(param):
            raise ValueError(f"an error about {param!r} must start with its name, found {text!r}")
        self.param = param
        super().__init__(text)


class InputError(ImuPropError):
    """A log or reference file cannot be read or understood."""


class UnitsError(InputError):
    """Units of time or angular rate are unknown or inconsistent."""


class TimingError(ImuPropError):
    """Timestamps violate what the chosen policy accepts."""


class ReferenceDataError(ImuPropError):
    """A reference orientation is missing, invalid or does not overlap the log."""


class ConfigError(ImuPropError):
    """Options that contradict each other or name something unknown."""


class OutputError(ImuPropError):
    """An output cannot be written (unknown suffix, unwritable path)."""


#: What the dynamic loader says when it cannot map a compiled extension into the address space.
_NO_MEMORY_TO_LOAD = ("failed to map segment from shared object", "cannot allocate memory")


def _lack_of_memory(exc: BaseException) -> MemoryError | None:
    """``exc`` as a :class:`MemoryError` when it is one or an import that failed for want of memory, else ``None``.

    A compiled extension (NumPy's, Arrow's) is loaded when first imported, and
    once the address space is spent the loader cannot map it: Python raises that
    as an :class:`ImportError`, not a :class:`MemoryError`.
    """
    if isinstance(exc, MemoryError):
        return exc
    if isinstance(exc, ImportError) and any(s in str(exc).lower() for s in _NO_MEMORY_TO_LOAD):
        return MemoryError(f"cannot load {exc.name or 'a compiled module'}: {' '.join(str(exc).split())}")
    return None


@contextmanager
def lack_of_memory_as(error: Callable[[MemoryError], Exception]) -> Iterator[None]:
    """Memory running out in the block (an allocation, or loading a compiled module) raised as ``error(it)``.

    Any other failed import escapes as it is: a bug.
    """
    try:
        yield
    except (MemoryError, ImportError) as exc:
        lack = _lack_of_memory(exc)
        if lack is None:
            raise
        raise error(lack) from None


__all__ = [
    "ConfigError",
    "ImuPropError",
    "InputError",
    "OutputError",
    "ReferenceDataError",
    "TimingError",
    "UnitsError",
    "lack_of_memory_as",
]
