"""``info``, ``integrate`` and ``compare`` over several logs: outputs named per log, clashes refused first."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from click.testing import CliRunner

from imuprop.cli import cli
from imuprop.naming import expand, log_fields


def invoke(*args: str) -> tuple[int, str, str]:
    result = CliRunner().invoke(cli, list(args), catch_exceptions=False)
    return result.exit_code, result.stdout, result.stderr


def simulate(path: Path, motion: str = "constant", duration: str = "2") -> Path:
    code, _, err = invoke("simulate", motion, "-o", str(path), "--rate", "100", "--duration", duration)
    assert code == 0, err
    return path


@pytest.fixture
def two_logs(tmp_path: Path) -> tuple[Path, Path]:
    return simulate(tmp_path / "a.csv"), simulate(tmp_path / "b.csv", "coning")


def test_template_fields_of_files_and_folders(tmp_path: Path) -> None:
    assert log_fields(tmp_path / "run" / "x.bag.active") == {"stem": "x", "name": "x.bag.active", "parent": "run"}
    assert log_fields(Path("logs/x.csv.gz"))["stem"] == "x"
    (tmp_path / "bag_dir").mkdir()
    assert log_fields(tmp_path / "bag_dir")["stem"] == "bag_dir"
    assert expand("out/{parent}-{stem}.tum", tmp_path / "d" / "a.csv") == "out/d-a.tum"


def test_integrate_writes_each_logs_own_outputs_equal_to_one_log_at_a_time(
    two_logs: tuple[Path, Path], tmp_path: Path
) -> None:
    out = tmp_path / "out"
    out.mkdir()
    a, b = two_logs
    code, stdout, err = invoke(
        "integrate", str(a), str(b), "-o", str(out / "{stem}.tum"), "--report", str(out / "{stem}.json")
    )
    assert code == 0, err
    assert stdout.count("== ") == 2
    for log in (a, b):
        single = tmp_path / f"single_{log.stem}.tum"
        code, _, err = invoke("integrate", str(log), "-o", str(single))
        assert code == 0, err
        assert (out / f"{log.stem}.tum").read_text() == single.read_text()
        assert json.loads((out / f"{log.stem}.json").read_text())["input"]["path"] == str(log)


def test_compare_writes_a_report_per_log(two_logs: tuple[Path, Path], tmp_path: Path) -> None:
    a, b = two_logs
    code, stdout, err = invoke("compare", str(a), str(b), "--report", str(tmp_path / "{stem}.report.json"))
    assert code == 0, err
    assert f"== {a}" in stdout
    assert f"== {b}" in stdout
    reports = [json.loads((tmp_path / f"{p.stem}.report.json").read_text()) for p in (a, b)]
    assert [len(r["runs"]) for r in reports] == [3, 3]


def test_info_renders_and_writes_json_per_log(two_logs: tuple[Path, Path], tmp_path: Path) -> None:
    a, b = two_logs
    code, stdout, err = invoke("info", str(a), str(b))
    assert code == 0, err
    assert stdout.index(f"== {a}") < stdout.index(f"== {b}")
    code, _, err = invoke("info", str(a), str(b), "--json", str(tmp_path / "{stem}.info.json"))
    assert code == 0, err
    assert (tmp_path / "a.info.json").is_file()
    assert (tmp_path / "b.info.json").is_file()


def test_two_logs_of_one_stem_are_refused_before_any_output(tmp_path: Path) -> None:
    (tmp_path / "x").mkdir()
    (tmp_path / "y").mkdir()
    first, second = simulate(tmp_path / "x" / "run.csv"), simulate(tmp_path / "y" / "run.csv")
    out = tmp_path / "out"
    out.mkdir()
    code, _, err = invoke("integrate", str(first), str(second), "-o", str(out / "{stem}.csv"))
    assert code == 1
    assert err.count("\n") == 1
    assert "--output" in err
    assert str(first) in err
    assert str(second) in err
    assert "{parent}" in err
    assert list(out.iterdir()) == []
    code, _, err = invoke("integrate", str(first), str(second), "-o", str(out / "{parent}_{stem}.csv"))
    assert code == 0, err
    assert sorted(p.name for p in out.iterdir()) == ["x_run.csv", "y_run.csv"]


def test_one_output_for_several_logs_is_refused(two_logs: tuple[Path, Path], tmp_path: Path) -> None:
    a, b = two_logs
    code, _, err = invoke("integrate", str(a), str(b), "-o", str(tmp_path / "one.tum"))
    assert code == 1
    assert "--output" in err
    assert "one output for 2 logs" in err
    assert not (tmp_path / "one.tum").exists()
    code, _, err = invoke("compare", str(a), str(b), "--report", "-")
    assert code == 1
    assert "--report -: one output for 2 logs" in err


def test_a_report_and_a_trajectory_coming_to_one_file_are_refused(two_logs: tuple[Path, Path], tmp_path: Path) -> None:
    a, b = two_logs
    code, _, err = invoke(
        "integrate", str(a), str(b), "-o", str(tmp_path / "{stem}.json"), "--report", str(tmp_path / "{stem}.json")
    )
    assert code == 1
    assert "given twice as an output" in err


def test_an_unknown_template_field_is_refused(two_logs: tuple[Path, Path], tmp_path: Path) -> None:
    a, b = two_logs
    code, _, err = invoke("integrate", str(a), str(b), "-o", str(tmp_path / "{date}.tum"))
    assert code == 1
    assert "unknown field {date}" in err


def test_an_output_template_that_comes_to_an_input_is_refused(two_logs: tuple[Path, Path]) -> None:
    a, b = two_logs
    code, _, err = invoke("integrate", str(a), str(b), "-o", str(a.parent / "{name}"))
    assert code == 1
    assert "refusing to overwrite the input" in err
