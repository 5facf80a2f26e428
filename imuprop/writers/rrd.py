"""``.rrd``: the whole result as one Rerun recording (see :mod:`imuprop.rerun`)."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

from imuprop.rerun.recording import save

if TYPE_CHECKING:
    from imuprop.pipeline import PipelineResult


def write(path: Path, result: PipelineResult) -> list[Path]:
    """Write ``result`` to ``path`` as a Rerun recording, blueprint included; returns ``[path]``."""
    save(path, result)
    return [Path(path)]
