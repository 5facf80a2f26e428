"""The command line's help: defaults shown, nothing cut off, the motions listed; shell completion."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import click
import pytest
from click.testing import CliRunner

from imuprop.cli import cli
from imuprop.simulate.motions import COMMON_DEFAULTS, MOTIONS

ROOT = Path(__file__).resolve().parents[1]
COMMANDS = ["compare", "info", "integrate", "simulate", "view"]


def help_text(*args: str, columns: int) -> str:
    """``imuprop ARGS --help`` as a terminal ``columns`` wide shows it (click reads the width from COLUMNS)."""
    proc = subprocess.run(
        [sys.executable, "-m", "imuprop.cli", *args, "--help"],
        capture_output=True,
        text=True,
        check=True,
        env={**os.environ, "COLUMNS": str(columns)},
        cwd=ROOT,
    )
    return proc.stdout


@pytest.mark.parametrize("columns", [200, 72])
def test_help_fits_the_terminal_and_cuts_nothing_off(columns: int) -> None:
    width = min(columns, 100) - 2  # max_content_width 100, as click subtracts its margin
    root = help_text(columns=columns)
    for command in [None, *COMMANDS]:
        text = root if command is None else help_text(command, columns=columns)
        assert max(len(line) for line in text.splitlines()) <= width, command
        described = [line for line in text.splitlines() if not line.startswith("Usage:")]
        assert not any(line.rstrip().endswith("...") for line in described), command
    # Each command's first sentence is listed whole.
    flat = " ".join(root.split())
    for name in COMMANDS:
        listed = cli.get_command(click.Context(cli), name)
        assert listed is not None
        first = (listed.help or "").split(".")[0]
        assert " ".join(first.split()) in flat


@pytest.mark.parametrize("name", COMMANDS)
def test_every_option_with_a_default_shows_it(name: str) -> None:
    command = cli.get_command(click.Context(cli), name)
    assert command is not None
    ctx = click.Context(command, info_name=name, parent=click.Context(cli, info_name="imuprop"))
    for param in command.params:
        # Options without a default hold None or click's own unset marker: only values are shown.
        if not isinstance(param, click.Option) or param.is_flag or not isinstance(param.default, (str, int, float)):
            continue
        record = param.get_help_record(ctx)
        assert record is not None
        assert "[default: " in record[1], param.name


def test_run_options_show_their_defaults() -> None:
    text = " ".join(help_text("integrate", columns=200).split())
    assert "Kinematics ODE. [default: quat]" in text
    assert "[default: exp; rk4 for euler]" in text
    assert "[default: cubic (zoh for forward); coning for increments]" in text
    assert "[default: 5.0]" in text  # --gap-factor, a policy field


def test_simulate_help_lists_every_motion_and_its_parameters() -> None:
    text = help_text("simulate", columns=200)
    motions = text.split("Motions (--param KEY=VALUE, defaults shown):", 1)[1]
    listed = re.findall(r"^  (\S+)", motions.split("Parameters of every motion:", 1)[0], flags=re.MULTILINE)
    assert listed == list(MOTIONS)
    flat = " ".join(motions.split())
    for spec in MOTIONS.values():
        for key in spec.defaults:
            assert f"{key}=" in flat
    assert "pitch_rate_deg_s=20" in flat
    assert "amplitude_deg=20,15,290" in flat  # a vector as --param takes it
    common = flat.split("Parameters of every motion:", 1)[1]
    for key in COMMON_DEFAULTS:
        assert f"{key}=" in common
    assert "ramp_s=0.5" in common


@pytest.mark.parametrize(
    ("shell", "marker"),
    [("bash", "complete -o nosort -F _imuprop_completion imuprop"), ("zsh", "#compdef imuprop"), ("fish", "complete")],
)
def test_completion_scripts_are_produced_as_the_readme_says(shell: str, marker: str) -> None:
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    assert f"_IMUPROP_COMPLETE={shell}_source imuprop" in readme
    res = CliRunner().invoke(cli, [], env={"_IMUPROP_COMPLETE": f"{shell}_source"}, prog_name="imuprop")
    assert res.exit_code == 0
    assert marker in res.output
    assert "_IMUPROP_COMPLETE" in res.output


def test_completion_completes_commands_and_choices() -> None:
    def complete(words: str) -> list[str]:
        env = {"_IMUPROP_COMPLETE": "bash_complete", "COMP_WORDS": words, "COMP_CWORD": str(len(words.split()) - 1)}
        res = CliRunner().invoke(cli, [], env=env, prog_name="imuprop")
        assert res.exit_code == 0
        return res.output.split()

    assert complete("imuprop int") == ["plain,integrate"]
    assert complete("imuprop integrate --method e") == ["plain,euler"]
