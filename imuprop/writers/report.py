"""The JSON report (schema_version 1, ``docs/design.md``). NaN and infinities are written as null."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import TYPE_CHECKING, Any

from imuprop.outputs import atomic_write_text

if TYPE_CHECKING:
    from imuprop.model import Report
    from imuprop.pipeline import PipelineResult
    from imuprop.progress import Progress


def json_safe(value: Any) -> Any:
    """``value`` with NaN and infinities as ``None``, numpy scalars as Python ones and keys as text."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {str(k): json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_safe(v) for v in value]
    if hasattr(value, "item"):  # numpy scalar
        return json_safe(value.item())
    return value


def dumps(report: Report) -> str:
    """The report as strict JSON text."""
    return json.dumps(json_safe(report.to_dict()), indent=2, allow_nan=False) + "\n"


def write(path: Path, result: PipelineResult, bar: Progress) -> list[Path]:
    """Write ``result.report`` (``bar`` is not advanced: one short write)."""
    atomic_write_text(path, dumps(result.report))
    return [path]
