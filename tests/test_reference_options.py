"""Reference options that would be ignored or half-applied are refused."""

from __future__ import annotations

from pathlib import Path

import pytest
from click.testing import CliRunner

from imuprop.cli import cli
from imuprop.errors import ConfigError
from imuprop.reference import check_reference_options, load_reference


def log_csv(path: Path) -> Path:
    rows = ["t_ns,wx_rad_s,wy_rad_s,wz_rad_s,qw,qx,qy,qz"]
    rows += [f"{k * 5_000_000},0.1,0.2,0.3,1,0,0,0" for k in range(50)]
    path.write_text("\n".join(rows) + "\n")
    return path


@pytest.mark.parametrize(
    "option", [["--reference-cols", "a,b,c,d"], ["--reference-time-col", "nope"], ["--reference-time-unit", "ms"]]
)
def test_reference_options_without_a_reference_are_refused(tmp_path: Path, option: list[str]) -> None:
    log = log_csv(tmp_path / "log.csv")
    result = CliRunner().invoke(cli, ["integrate", str(log), "-o", str(tmp_path / "o.csv"), *option])
    assert result.exit_code == 1
    assert f"{option[0]}: expected together with --reference REF" in result.output
    assert not (tmp_path / "o.csv").exists()


def test_reference_options_with_a_reference_pass() -> None:
    check_reference_options("gt.csv", "qw,qx,qy,qz", "t", "ns")
    check_reference_options(None)
    with pytest.raises(ConfigError, match="columns, time_unit: expected together"):
        check_reference_options(None, "qw,qx,qy,qz", None, "ns")


@pytest.mark.parametrize("cols", ["qw,qx,qy", "qw,qx,qy,qz,qa", "qw,,qy,qz"])
def test_reference_cols_must_name_four_columns(tmp_path: Path, cols: str) -> None:
    log = log_csv(tmp_path / "log.csv")
    with pytest.raises(ConfigError, match="expected 4 column names"):
        load_reference(log, log=log, columns=cols)
    ref = load_reference(log, log=log, columns="qw,qx,qy,qz")
    assert len(ref) == 50
