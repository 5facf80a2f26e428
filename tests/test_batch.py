"""``imuprop batch``: many logs on a Dask cluster (embedded, or a real scheduler and worker), one Parquet table."""

from __future__ import annotations

import io
import json
import math
import os
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from click.testing import CliRunner
from conftest import Terminal

from imuprop import batch
from imuprop.cli import cli
from imuprop.logrun import LogOptions, run_log
from imuprop.options import parse_runs
from imuprop.progress import Progress

ROOT = Path(__file__).resolve().parents[1]
SAMPLE_DATA = ROOT / "sample_data"
SAMPLE_LOGS = sorted([*SAMPLE_DATA.glob("*.csv"), SAMPLE_DATA / "coning.bag", SAMPLE_DATA / "coning.mcap"])


def invoke(*args: str) -> tuple[int, str, str]:
    result = CliRunner().invoke(cli, list(args), catch_exceptions=False)
    return result.exit_code, result.stdout, result.stderr


def rows_by_log(table: Path) -> dict[str, list[dict[str, Any]]]:
    out: dict[str, list[dict[str, Any]]] = {}
    for row in pq.read_table(table).to_pylist():
        out.setdefault(row["path"], []).append(row)
    return out


@pytest.fixture
def damaged(tmp_path: Path) -> Path:
    """A CSV whose second row is short: refused with its line number."""
    path = tmp_path / "damaged.csv"
    path.write_text("t [s],gx [rad/s],gy [rad/s],gz [rad/s]\n0.0,0,0,0\n0.01,1\n0.02,0,0,0\n", encoding="utf-8")
    return path


def test_find_logs_walks_folders_and_patterns(tmp_path: Path) -> None:
    (tmp_path / "sub").mkdir()
    (tmp_path / "sub" / "b.csv").write_text("x")
    (tmp_path / "a.mcap").write_text("x")
    (tmp_path / "notes.md").write_text("x")
    bag = tmp_path / "bag_dir"
    bag.mkdir()
    (bag / "metadata.yaml").write_text("x")
    (bag / "bag_dir_0.db3").write_text("x")
    found = batch.find_logs([tmp_path, str(tmp_path / "*.mcap")])
    assert found == [bag, tmp_path / "a.mcap", tmp_path / "sub" / "b.csv"]


def test_local_cluster_over_sample_data_and_a_damaged_log(tmp_path: Path, damaged: Path) -> None:
    table, out_dir = tmp_path / "results.parquet", tmp_path / "reports"
    code, stdout, err = invoke(
        "batch",
        str(SAMPLE_DATA),
        str(damaged),
        "--table",
        str(table),
        "--workers",
        "2",
        "--out-dir",
        str(out_dir),
        "--out-name",
        "{name}",
        "--bias",
        "fit",
    )
    assert code == 0, err
    assert f"{len(SAMPLE_LOGS) + 1} logs: {len(SAMPLE_LOGS)} done, 1 failed" in stdout
    rows = rows_by_log(table)
    assert set(rows) == {str(p) for p in [*SAMPLE_LOGS, damaged]}
    runs = [s.label for s in parse_runs("default")]
    options = LogOptions(bias="fit")
    for log in SAMPLE_LOGS:
        got = rows[str(log)]
        assert [r["run"] for r in got] == runs
        expected = run_log(log, options, parse_runs("default")).report.to_dict()
        for row, run in zip(got, expected["runs"], strict=True):
            assert row["error"] is None
            assert row["drift_max_deg"] == run["drift"]["max_deg"]
            assert row["drift_final_deg"] == run["drift"]["final_deg"]
            assert row["samples"] == expected["stream"]["samples"]
            assert row["bias_x_rad_s"] == expected["bias"]["rad_s"][0]
            assert row["format"] == expected["input"]["format"]
            assert row["bias_fit_iterations"] == expected["bias"]["iterations"] > 0
            assert (row["calibration_model"] is None) == ("calibration" not in expected)
            assert math.isfinite(row["wall_s"])
            assert row["events_gimbal_lock"] == sum(e["kind"] == "gimbal_lock" for e in run["events"])
        written = json.loads((out_dir / f"{log.name}.json").read_text())
        assert [r["drift"]["max_deg"] for r in written["runs"]] == [r["drift"]["max_deg"] for r in expected["runs"]]
    assert all(r["events_gimbal_lock"] > 0 for r in rows[str(SAMPLE_DATA / "gimbal_pass.csv")])
    (bad,) = rows[str(damaged)]
    assert bad["run"] is None
    assert bad["samples"] is None
    assert str(damaged) in bad["error"]
    assert "line 3" in bad["error"]
    assert f"failed: {bad['error']}" in err
    assert not batch.parts_folder(table).exists()


def test_a_calibration_fit_and_a_time_offset_are_columns_of_the_rows() -> None:
    log = SAMPLE_DATA / "biased_still_start.csv"
    options = LogOptions(bias="fit", fit="bias+scale", time_offset="auto")
    outcome = batch.process_log(str(log), options, parse_runs("quat"))
    assert outcome.error is None
    (row,) = outcome.rows
    report = run_log(log, options, parse_runs("quat")).report.to_dict()
    fitted = {p["name"]: p["value"] for p in report["calibration"]["parameters"]}
    assert json.loads(row["calibration_parameters"]) == fitted
    assert {"scale_x", "time_offset"} <= {name.split("@")[0] for name in fitted}
    assert row["calibration_model"] == "bias+scale"
    assert row["time_offset_mode"] == "auto"
    assert row["time_offset_ns"] == report["reference"]["time_offset_ns"]
    assert row["time_offset_standard_error_ns"] == report["reference"]["time_offset"]["standard_error_ns"]


def test_every_log_failing_exits_1_with_the_table_written(tmp_path: Path, damaged: Path) -> None:
    table = tmp_path / "results.parquet"
    code, _, err = invoke("batch", str(damaged), "--table", str(table), "--workers", "1")
    assert code == 1
    assert "every one of 1 logs failed" in err
    (row,) = pq.read_table(table).to_pylist()
    assert row["path"] == str(damaged)
    assert row["error"]


def test_an_error_in_the_table_names_the_commands_flags(tmp_path: Path) -> None:
    log = tmp_path / "plain.csv"
    log.write_text("t,gx,gy,gz\n0,0,0,0\n1,0,0,0\n2,0,0,0\n", encoding="utf-8")
    table = tmp_path / "results.parquet"
    code, _, _ = invoke("batch", str(log), "--table", str(table), "--workers", "1")
    assert code == 1
    (row,) = pq.read_table(table).to_pylist()
    assert "--time-unit" in row["error"]


def test_resume_after_an_interrupted_run_keeps_what_was_done(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, damaged: Path
) -> None:
    logs = [SAMPLE_DATA / "coning.csv", SAMPLE_DATA / "constant.csv", SAMPLE_DATA / "coning.mcap", damaged]
    table = tmp_path / "results.parquet"
    args = ["batch", *map(str, logs), "--table", str(table), "--workers", "2", "--runs", "quat"]
    added = 0
    add = batch.TableSink.add

    def interrupted(self: batch.TableSink, rows: Any) -> None:
        nonlocal added
        if added == 2:
            raise KeyboardInterrupt
        added += 1
        add(self, rows)

    monkeypatch.setattr(batch.TableSink, "add", interrupted)
    assert CliRunner().invoke(cli, args).exit_code != 0
    monkeypatch.setattr(batch.TableSink, "add", add)
    parts = batch.parts_folder(table)
    kept = pq.read_table(parts).to_pylist()
    assert len({r["path"] for r in kept}) == 2
    assert not table.exists()

    code, _, err = invoke(*args)
    assert code == 1
    assert "--resume not set" in err
    assert err.rstrip().endswith("set it to keep them, or remove the folder")

    code, stdout, err = invoke(*args, "--resume")
    assert code == 0, err
    assert "4 logs: 2 done, 0 failed, 2 already in the table" in stdout or "1 failed, 2 already" in stdout
    rows = rows_by_log(table)
    assert set(rows) == set(map(str, logs))
    assert all(len(r) == 1 for r in rows.values())
    for row in kept:  # the interrupted run's rows, as they were written
        assert rows[row["path"]][0]["wall_s"] == row["wall_s"]
    assert not parts.exists()

    code, stdout, _ = invoke(*args, "--resume")
    assert code == 0
    assert "0 done, 0 failed, 4 already in the table" in stdout
    assert pq.read_table(table).num_rows == 4


def test_rows_finishing_together_share_one_part_and_a_flush_keeps_them(tmp_path: Path) -> None:
    table = tmp_path / "results.parquet"
    rows = [{"path": f"log_{i}.csv", "wall_s": float(i), "error": "x"} for i in range(5)]
    sink = batch.TableSink(table, resume=False, flush_s=3600.0)
    for row in rows[:3]:
        sink.add([row])
    parts = batch.parts_folder(table)
    assert not parts.exists()  # held: a process killed now loses only these
    sink.flush()
    assert len(list(parts.glob("*.parquet"))) == 1
    assert [r["path"] for r in pq.read_table(parts).to_pylist()] == ["log_0.csv", "log_1.csv", "log_2.csv"]
    every = batch.TableSink(table, resume=True, flush_s=0.0)
    for row in rows[3:]:
        every.add([row])
    assert len(list(parts.glob("*.parquet"))) == 3
    assert every.consolidate() == 5
    assert sorted(pq.read_table(table).column("path").to_pylist()) == [r["path"] for r in rows]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@pytest.fixture
def dask_cluster(tmp_path: Path) -> Iterator[str]:
    """A real ``dask scheduler`` and one ``dask worker`` on 127.0.0.1, stopped afterwards."""
    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])}
    dask = [sys.executable, "-m", "dask"]
    log = (tmp_path / "dask.log").open("w")
    scheduler = subprocess.Popen(
        [*dask, "scheduler", "--host", "127.0.0.1", "--port", str(port), "--no-dashboard", "--no-show"],
        env=env,
        stdout=log,
        stderr=subprocess.STDOUT,
    )
    worker = subprocess.Popen(
        [*dask, "worker", address, "--nworkers", "1", "--nthreads", "1", "--no-dashboard", "--host", "127.0.0.1"],
        env=env,
        stdout=log,
        stderr=subprocess.STDOUT,
    )
    try:
        _wait_for_a_worker(address)
        yield address
    finally:
        for proc in (worker, scheduler):
            proc.terminate()
        for proc in (worker, scheduler):
            try:
                proc.wait(timeout=30)
            except subprocess.TimeoutExpired:
                proc.kill()
        log.close()


def _wait_for_a_worker(address: str) -> None:
    from distributed import Client

    deadline = time.monotonic() + 60
    while True:
        try:
            with Client(address, timeout=5) as client:  # type: ignore[no-untyped-call]
                client.wait_for_workers(1, timeout=max(deadline - time.monotonic(), 1))
                return
        except OSError:
            if time.monotonic() > deadline:
                raise
            time.sleep(0.5)


def test_batch_on_an_existing_scheduler(tmp_path: Path, dask_cluster: str, damaged: Path) -> None:
    logs = [SAMPLE_DATA / "coning.csv", SAMPLE_DATA / "coning.bag", damaged]
    table = tmp_path / "results.parquet"
    code, stdout, err = invoke("batch", *map(str, logs), "--table", str(table), "--scheduler", dask_cluster)
    assert code == 0, err
    assert "3 logs: 2 done, 1 failed" in stdout
    rows = rows_by_log(table)
    assert [len(rows[str(p)]) for p in logs] == [3, 3, 1]
    csv_drift = [r["drift_max_deg"] for r in rows[str(logs[0])]]
    bag_drift = [r["drift_max_deg"] for r in rows[str(logs[1])]]
    assert csv_drift == bag_drift  # the same motion, recorded two ways
    code, _, err = invoke(
        "batch", str(logs[0]), "--table", str(tmp_path / "t.parquet"), "--scheduler", dask_cluster, "--workers", "2"
    )
    assert code == 1
    assert "--workers" in err


def _worker_settings() -> tuple[str | None, bool, str]:
    import dask

    profile = bool(dask.config.get("distributed.worker.profile.enabled"))
    return os.environ.get("MALLOC_ARENA_MAX"), profile, str(dask.config.get("distributed.admin.tick.interval"))


def test_the_embedded_clusters_workers_run_one_arena_and_no_profiler() -> None:
    before = dict(os.environ)
    with batch.dask_client(workers=1) as client:
        (settings,) = client.run(_worker_settings).values()
    assert settings == ("1", False, "1s")
    assert dict(os.environ) == before  # the nannies' variables are not left in the caller's environment


def test_an_unreachable_scheduler_is_one_line(tmp_path: Path) -> None:
    address = f"tcp://127.0.0.1:{_free_port()}"
    code, _, err = invoke(
        "batch", str(SAMPLE_DATA / "coning.csv"), "--table", str(tmp_path / "t.parquet"), "--scheduler", address
    )
    assert code == 1
    assert err.startswith(f"Error: --scheduler {address}")
    assert err.count("\n") == 1
    assert not (tmp_path / "t.parquet").exists()
    assert not batch.parts_folder(tmp_path / "t.parquet").exists()


@pytest.mark.parametrize("address", ["garbage", "foo://127.0.0.1:1"])
def test_a_scheduler_that_is_not_an_address_is_one_line(tmp_path: Path, address: str) -> None:
    code, _, err = invoke(
        "batch", str(SAMPLE_DATA / "coning.csv"), "--table", str(tmp_path / "t.parquet"), "--scheduler", address
    )
    assert code == 1
    assert err.startswith(f"Error: --scheduler {address}: cannot connect: ")
    assert err.count("\n") == 1


@pytest.mark.parametrize("earlier", ["not parquet", "another table"])
def test_resume_refuses_a_table_that_is_not_a_batchs_rows_and_keeps_it(tmp_path: Path, earlier: str) -> None:
    table = tmp_path / "results.parquet"
    if earlier == "not parquet":
        table.write_bytes(b"PAR1 but not a footer")
    else:
        pq.write_table(pa.table({"path": [str(SAMPLE_DATA / "coning.csv")], "score": [1.0]}), table)
    before = table.read_bytes()
    code, _, err = invoke("batch", str(SAMPLE_DATA / "coning.csv"), "--table", str(table), "--resume")
    assert code == 1
    assert err.startswith(f"Error: {table}: expected the rows of an earlier batch's table to resume, found: ")
    assert err.count("\n") == 1
    assert table.read_bytes() == before
    assert not batch.parts_folder(table).exists()


@pytest.mark.parametrize(
    ("extra", "expected"),
    [
        (["--out-name", "{parent}"], "Error: --out-name: expected together with --out-dir DIR, which is not given"),
        (["--out-dir", "OUT", "--out-name", ""], "Error: --out-name: expected a file name, found none"),
        (["--out-dir", "OUT", "--out-name", "sub/"], "Error: --out-name sub/: expected a file name, such as {stem}"),
    ],
)
def test_output_names_that_name_nothing_are_refused_before_any_work(
    tmp_path: Path, extra: list[str], expected: str
) -> None:
    table = tmp_path / "t.parquet"
    extra = [str(tmp_path / "out") if a == "OUT" else a for a in extra]
    code, _, err = invoke("batch", str(SAMPLE_DATA / "coning.csv"), "--table", str(table), *extra)
    assert (code, err) == (1, expected + "\n")
    assert not table.exists()
    assert not (tmp_path / "out" / ".json").exists()


def test_the_progress_bar_counts_logs_done_failed_and_left() -> None:
    screen = Terminal()
    summary = batch.BatchSummary(logs=4)
    with Progress(4, "batch", stream=screen, delay_s=0.0) as bar:
        summary.succeeded = 2
        summary.failed.append(("x.csv", "bad"))
        batch._note(bar, summary, 4)
    assert "2 done, 1 failed, 1 left" in screen.getvalue()
    piped = io.StringIO()
    with Progress(4, "batch", stream=piped, delay_s=0.0) as bar:
        batch._note(bar, summary, 4)
    assert piped.getvalue() == ""
