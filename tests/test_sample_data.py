"""sample_data/ is what imuprop's own commands generate, and the README's quick start runs on it."""

from __future__ import annotations

import json
import os
import re
import shlex
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import imuprop
from imuprop import so3
from imuprop.pipeline import run

ROOT = Path(__file__).resolve().parents[1]
SAMPLE = ROOT / "sample_data"
LOGS = ["constant", "coning", "euler_sine", "gimbal_pass", "biased_still_start"]
IMUPROP = f"{sys.executable} -m imuprop.cli"


@pytest.fixture(scope="module")
def regenerated(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("regenerated")
    subprocess.run(
        ["bash", str(SAMPLE / "regenerate.sh"), str(out)],
        check=True,
        capture_output=True,
        env={**os.environ, "IMUPROP": IMUPROP},
    )
    return out


@pytest.mark.parametrize("log", LOGS)
def test_logs_regenerate_byte_for_byte(regenerated: Path, log: str) -> None:
    assert (regenerated / f"{log}.csv").read_bytes() == (SAMPLE / f"{log}.csv").read_bytes()


@pytest.mark.parametrize("container", ["coning.bag", "coning.mcap"])
def test_bag_and_mcap_samples_hold_the_csv_samples(regenerated: Path, container: str) -> None:
    csv = imuprop.read(SAMPLE / "coning.csv")
    for folder in (SAMPLE, regenerated):
        stream = imuprop.read(folder / container)
        np.testing.assert_array_equal(stream.t_ns, csv.t_ns)
        np.testing.assert_array_equal(stream.omega_b, csv.omega_b)
        assert stream.reference is not None
        assert csv.reference is not None
        np.testing.assert_array_equal(stream.reference.quat_wxyz, csv.reference.quat_wxyz)


@pytest.mark.parametrize("log", LOGS)
def test_expected_reports_still_hold(regenerated: Path, log: str) -> None:
    committed = json.loads((SAMPLE / "expected" / f"{log}.json").read_text())
    fresh = json.loads((regenerated / "expected" / f"{log}.json").read_text())
    assert fresh["stream"] == committed["stream"]
    for old, new in zip(committed["runs"], fresh["runs"], strict=True):
        assert (new["method"], new["solver"], new["omega"]) == (old["method"], old["solver"], old["omega"])
        assert so3.geodesic_angle(old["final_quat_wxyz"], new["final_quat_wxyz"]) < 1e-12
        assert new["drift"]["max_deg"] == pytest.approx(old["drift"]["max_deg"], rel=1e-6, abs=1e-12)
        assert [e["kind"] for e in new["events"]] == [e["kind"] for e in old["events"]]


@pytest.mark.parametrize("log", LOGS)
def test_expected_final_orientation_is_close_to_the_truth(log: str) -> None:
    report = json.loads((SAMPLE / "expected" / f"{log}.json").read_text())
    truth_last = np.loadtxt(SAMPLE / f"{log}.csv", delimiter=",", skiprows=1)[-1, 4:8]
    error_deg = np.degrees(so3.geodesic_angle(report["runs"][0]["final_quat_wxyz"], truth_last))
    assert error_deg == pytest.approx(report["runs"][0]["drift"]["final_deg"], rel=1e-9, abs=1e-12)
    if log == "biased_still_start":
        assert error_deg > 1.0  # an uncorrected bias of ~0.014 rad/s over 12 s
    else:
        assert error_deg < 1e-5  # discretisation error of the default (fourth-order) scheme at 200 Hz


def quick_start_commands() -> list[str]:
    readme = (ROOT / "README.md").read_text()
    block = readme.split("## Quick start", 1)[1].split("```sh", 1)[1].split("```", 1)[0]
    return [ln.strip() for ln in block.splitlines() if ln.strip().startswith("imuprop ")]


def test_readme_quick_start_runs_verbatim(tmp_path: Path) -> None:
    commands = quick_start_commands()
    assert len(commands) >= 3
    for command in commands:
        args = shlex.split(re.sub(r"/tmp/", f"{tmp_path}/", command))[1:]
        proc = subprocess.run(
            [sys.executable, "-m", "imuprop.cli", *args], cwd=ROOT, capture_output=True, text=True, check=False
        )
        assert proc.returncode == 0, f"{command}: {proc.stderr}"


def test_readme_python_example_runs(monkeypatch: pytest.MonkeyPatch) -> None:
    readme = (ROOT / "README.md").read_text()
    code = readme.split("## Python API", 1)[1].split("```python", 1)[1].split("```", 1)[0]
    monkeypatch.chdir(ROOT)
    namespace: dict[str, object] = {}
    exec(compile(code, "README.md", "exec"), namespace)
    report = namespace["report"]
    assert [r.label for r in report.runs] == ["quat/exp/cubic", "euler/rk4/linear"]  # type: ignore[attr-defined]
    assert report.runs[0].drift.max_deg < 1e-5  # type: ignore[attr-defined]


def first_two_commands() -> list[str]:
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    block = readme.split("```sh\n", 1)[1].split("```", 1)[0]
    return [ln for ln in block.splitlines() if ln.strip()]


def test_ci_runs_the_readmes_first_two_commands_verbatim() -> None:
    install, test = first_two_commands()
    assert install.startswith("pip install -e '.[test]' && imuprop ")
    assert test == "python -m pytest -q"
    ci = (ROOT / ".ci" / "run").read_text(encoding="utf-8").splitlines()
    assert install in ci
    assert test in ci
    assert ci.index(install) < ci.index(test)


def test_the_first_command_runs_the_main_job_on_a_bundled_log() -> None:
    install, _ = first_two_commands()
    args = shlex.split(install.split(" && ", 1)[1])
    assert args[:2] == ["imuprop", "compare"]
    assert (ROOT / args[2]).parent == SAMPLE
    proc = subprocess.run(
        [sys.executable, "-m", "imuprop.cli", *args[1:]], cwd=ROOT, capture_output=True, text=True, check=False
    )
    assert proc.returncode == 0, proc.stderr
    for label in ("quat/exp/cubic", "matrix/exp/cubic", "euler/rk4/cubic"):
        assert label in proc.stdout
    assert "least drift:" in proc.stdout


def test_gimbal_pass_shows_the_euler_run_departing_where_the_readme_says() -> None:
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    assert "the Euler-rate run departs from the truth by 3.3°" in readme
    stream = imuprop.read(SAMPLE / "gimbal_pass.csv")
    result = run(stream, runs=["quat", "euler"])
    quat, euler = result.runs
    assert quat.result.drift is not None
    assert euler.result.drift is not None
    assert quat.result.drift.max_deg < 1e-6
    assert euler.result.drift.max_deg == pytest.approx(3.3, abs=0.05)
    (lock,) = [e for e in euler.trajectory.events if e.kind == "gimbal_lock"]
    err = euler.error_deg
    assert err is not None
    t = euler.trajectory.t_ns
    # The departure happens at the pass through pitch 90°: nothing before it, degrees after it.
    assert np.nanmax(err[t < lock.t0_ns]) < 1e-4
    assert np.nanmin(err[t > lock.t1_ns]) > 1.0
