"""The package's shape: short functions, every module in a layer, a cheap import, flags named by the CLI only."""

from __future__ import annotations

import ast
import re
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "imuprop"
MAX_FUNCTION_LINES = 80


def _is_compiled(node: ast.FunctionDef) -> bool:
    """A numba-compiled loop (``@numba.njit``/``@njit``), which is kept whole on purpose."""
    for dec in node.decorator_list:
        target = dec.func if isinstance(dec, ast.Call) else dec
        name = target.attr if isinstance(target, ast.Attribute) else getattr(target, "id", "")
        if name.endswith("jit") or name == "_inline":
            return True
    return False


def long_functions(root: Path, limit: int = MAX_FUNCTION_LINES) -> list[str]:
    """``path:name (lines)`` of every function longer than ``limit`` lines, compiled loops apart."""
    out = []
    for path in sorted(root.rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef) and node.end_lineno is not None:
                length = node.end_lineno - node.lineno + 1
                if length > limit and not (isinstance(node, ast.FunctionDef) and _is_compiled(node)):
                    out.append(f"{path.relative_to(root.parent)}:{node.name} ({length} lines)")
    return out


def test_the_length_check_finds_a_long_function(tmp_path: Path) -> None:
    body = "\n".join(f"    x{i} = {i}" for i in range(MAX_FUNCTION_LINES))
    (tmp_path / "m.py").write_text(f"def long():\n{body}\n\n\ndef short():\n    return 1\n")
    assert long_functions(tmp_path) == [f"{tmp_path.name}/m.py:long ({MAX_FUNCTION_LINES + 1} lines)"]


def test_no_function_is_longer_than_80_lines() -> None:
    assert long_functions(PACKAGE) == []


def _layered_modules() -> set[str]:
    config = tomllib.loads((PACKAGE.parent / "pyproject.toml").read_text(encoding="utf-8"))
    (contract,) = config["tool"]["importlinter"]["contracts"]
    return {name.strip() for layer in contract["layers"] for name in layer.split("|")}


def test_every_module_of_the_package_is_in_a_layer() -> None:
    top = {f"imuprop.{p.stem}" for p in PACKAGE.glob("*.py") if p.stem != "__init__"}
    top |= {f"imuprop.{p.parent.name}" for p in PACKAGE.glob("*/__init__.py")}
    assert top - _layered_modules() == set()


def test_importing_the_package_and_the_cli_loads_no_numerical_library() -> None:
    code = (
        "import sys, imuprop, imuprop.cli, imuprop.errors, imuprop.options; "
        "print(sorted(m for m in ('numpy', 'numba', 'rosbags', 'mcap', 'rerun') if m in sys.modules))"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert done.stdout.strip() == "[]"


@pytest.mark.parametrize(
    ("message", "param", "expected"),
    [
        ("on_gap 'error': expected one of bridge, split, error", "on_gap", "--on-gap error: expected one of"),
        ("bias 0.1,0.2: expected none", "bias", "--bias 0.1,0.2: expected none"),
        ("log.csv: gap of 2 s; expected no gaps (on_gap='bridge|split')", None, "(--on-gap bridge|split)"),
        ("columns, time_unit: expected together", "columns", "--reference-cols, --reference-time-unit: expected"),
        ("unknown_thing=3 stays as it is", None, "unknown_thing=3 stays as it is"),
    ],
)
def test_the_cli_spells_library_parameters_as_its_flags(message: str, param: str | None, expected: str) -> None:
    from imuprop.cli import flag_message
    from imuprop.errors import ConfigError

    flags = {
        "on_gap": "--on-gap",
        "bias": "--bias",
        "columns": "--reference-cols",
        "time_unit": "--reference-time-unit",
    }
    assert expected in flag_message(ConfigError(message, param=param), flags)


def test_an_error_about_a_parameter_starts_with_its_name() -> None:
    from imuprop.errors import ConfigError

    with pytest.raises(ValueError, match="must start with its name"):
        ConfigError("expected a number", param="gap_factor")


def _message_start(message: ast.expr) -> str | None:
    """The literal text a message begins with, or ``None`` when it begins with a computed value."""
    if isinstance(message, ast.Constant) and isinstance(message.value, str):
        return message.value
    if isinstance(message, ast.JoinedStr) and message.values and isinstance(message.values[0], ast.Constant):
        return str(message.values[0].value)
    return None


def test_every_error_named_after_a_parameter_begins_with_it_in_its_text() -> None:
    """``ConfigError(f"{path}: …", param="fit")`` raises ValueError where it is raised: a traceback.

    Each error whose ``param=`` is a literal and whose message is a literal or
    an f-string must begin with that literal (a message held in a variable is
    left to the tests that raise it).
    """
    found = []
    for path in sorted(PACKAGE.rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if not (isinstance(node, ast.Call) and node.args and getattr(node.func, "id", "").endswith("Error")):
                continue
            param = next((k.value for k in node.keywords if k.arg == "param"), None)
            if not (isinstance(param, ast.Constant) and isinstance(param.value, str)):
                continue
            message = node.args[0]
            start = _message_start(message)
            literal = isinstance(message, ast.JoinedStr | ast.Constant)
            if literal and (start is None or not start.startswith(param.value)):
                found.append(f"{path.relative_to(PACKAGE.parent)}:{node.lineno}: {ast.unparse(message)[:60]}")
    assert found == []


def test_library_messages_name_no_flags() -> None:
    """Library texts say ``on_gap='split'``, never ``--on-gap split``: the CLI names flags.

    Error messages everywhere, and every string of the modules whose text the
    CLI prints (the summary, ``info``), are checked.
    """
    found = []
    for path in sorted(PACKAGE.rglob("*.py")):
        if path.name == "cli.py":
            continue
        printed = path.name in ("textreport.py", "info.py")
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            error = isinstance(node, ast.Call) and getattr(node.func, "id", "").endswith("Error")
            text = isinstance(node, ast.Constant) and isinstance(node.value, str) and printed
            if (error or text) and re.search(r"(^|[\s'\"(])--[a-z]", ast.unparse(node)):
                found.append(f"{path.relative_to(PACKAGE.parent)}:{getattr(node, 'lineno', '?')}")
    assert found == []
