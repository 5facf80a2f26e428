"""Output names for several logs: templates such as ``{stem}.tum``, and clashes refused before any work.

A template names each log's output from the log's path: ``{stem}`` (its file
name without the format's suffix, or a bag folder's name), ``{name}`` (its
file or folder name) and ``{parent}`` (the name of the folder it is in). An
output without a template, or ``-`` (stdout), serves one log only; two outputs
that come to the same path are refused.
"""

from __future__ import annotations

import string
from collections.abc import Mapping, Sequence
from pathlib import Path

from imuprop.errors import ConfigError

#: The fields a template may name.
FIELDS = ("stem", "name", "parent")
# Suffixes of compressed text that come before the format's own (``log.csv.gz``).
_COMPRESSION = (".gz", ".bz2", ".xz", ".zst")


def log_fields(log: str | Path) -> dict[str, str]:
    """The template fields of one log: ``stem``, ``name`` and ``parent``."""
    path = Path(log)
    name = path.name or path.resolve().name
    stem = name
    if not path.is_dir():
        stem = Path(name[: -len(path.suffix)] if path.suffix.lower() in _COMPRESSION else name).stem
        stem = stem.removesuffix(".bag")  # ``.bag.active``
    return {"stem": stem, "name": name, "parent": path.resolve().parent.name}


def is_template(text: str) -> bool:
    """Whether ``text`` names a template field (``{stem}``)."""
    return any(field is not None for _, field, _, _ in string.Formatter().parse(text))


def expand(template: str, log: str | Path, *, param: str = "outputs") -> str:
    """``template`` filled in for ``log``.

    Raises:
        ConfigError: a field that is not one of :data:`FIELDS`, or a malformed template.
    """
    try:
        named = {f for _, f, _, _ in string.Formatter().parse(template) if f is not None}
    except ValueError as exc:
        message = f"{param} {template!r}: expected a template such as {{stem}}.json; {exc}"
        raise ConfigError(message, param=param) from None
    unknown = sorted(named - set(FIELDS))
    if unknown:
        raise ConfigError(
            f"{param} {template!r}: unknown field {{{unknown[0]}}}; expected one of "
            + ", ".join(f"{{{f}}}" for f in FIELDS),
            param=param,
        )
    return template.format_map(log_fields(log))


def plan(outputs: Mapping[str, Sequence[str]], logs: Sequence[str | Path]) -> list[dict[str, list[str]]]:
    """Every log's outputs, each template filled in; refused when two would be the same file.

    Args:
        outputs: the outputs of each parameter (``{"outputs": ["{stem}.tum"], "report_path": [...]}``).
        logs: the logs, in order.

    Returns:
        Per log (in order), each parameter's output paths.

    Raises:
        ConfigError: an output without a template (or ``-``) given for several
            logs, an unknown field, or outputs of two logs that come to one path
            (one log's outputs coming to one path are left to
            :func:`imuprop.outputs.check_outputs`).
    """
    for param, given in outputs.items():
        for text in given:
            if len(logs) > 1 and (text == "-" or not is_template(text)):
                raise ConfigError(
                    f"{param} {text!r}: one output for {len(logs)} logs; expected a template such as "
                    f"{{stem}}{Path(text).suffix or '.json'} that names each log's own",
                    param=param,
                )
    seen: dict[Path, tuple[str, str]] = {}
    out: list[dict[str, list[str]]] = []
    for log in logs:
        per_log: dict[str, list[str]] = {}
        for param, given in outputs.items():
            per_log[param] = [expand(text, log, param=param) if text != "-" else text for text in given]
            for text, path in zip(given, per_log[param], strict=True):
                if path == "-":
                    continue
                key = Path(path).resolve()
                if key in seen and seen[key][0] != str(log):  # one log's own twice: the output check says so
                    first_log, first_text = seen[key]
                    raise ConfigError(
                        f"{param} {text!r}: {first_log} ({first_text}) and {log} ({text}) both come to {path}; "
                        "expected a template that tells them apart ({stem}, {name}, {parent})",
                        param=param,
                    )
                seen[key] = (str(log), text)
        out.append(per_log)
    return out


__all__ = ["FIELDS", "expand", "is_template", "log_fields", "plan"]
