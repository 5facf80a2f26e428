"""The package's version: written here alone (``pyproject.toml`` reads it; a leaf: imports nothing).

A literal, not the installed metadata: ``importlib.metadata`` imports the
``email`` package to read it, about 90 ms of CPU, half again what
``imuprop --version`` costs without it.
"""

from __future__ import annotations

__version__ = "0.1.0"

__all__ = ["__version__"]
