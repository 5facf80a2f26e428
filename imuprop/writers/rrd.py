"""``.rrd``: the whole result as one Rerun recording (see :mod:`imuprop.rerun`)."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

from imuprop.rerun.recording import save

if TYPE_CHECKING:
    from imuprop.pipeline import PipelineResult
    from imuprop.progress import Progress


def write(path: Path, result: PipelineResult, bar: Progress) -> list[Path]:
    """Write ``result`` to ``path`` as a Rerun recording, blueprint included; returns ``[path]``."""
    save(path, result, bar=bar)
    return [Path(path)]
