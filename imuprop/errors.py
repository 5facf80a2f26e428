"""The one error family of imuprop.

Every error a user can cause (a bad file, a bad option, data that cannot be
integrated) is an :class:`ImuPropError`. Its message is a single line that
names the file or option, what was expected and what was found. The command
line prints it and exits with status 1; anything else escaping is a bug.
"""

from __future__ import annotations


class ImuPropError(Exception):
    """Base class of every error imuprop raises on purpose."""

    def __init__(self, message: str) -> None:
        # One line, always: the CLI prints the message as is.
        super().__init__(" ".join(str(message).split()))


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


__all__ = [
    "ConfigError",
    "ImuPropError",
    "InputError",
    "OutputError",
    "ReferenceDataError",
        "TimingError",
    "UnitsError",
]
