"""Every writer's bar counts the samples it writes, and the long ones move while they write one file."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from conftest import Terminal

from imuprop import writers
from imuprop.outputs import FORMAT_ROWS
from imuprop.pipeline import PipelineResult, run
from imuprop.simulate import motion, to_stream
from imuprop.writers.ros import BATCH_MESSAGES

# Longer than a few text slices and a few batches of ROS messages (three topics a sample).
SAMPLES = 3 * max(FORMAT_ROWS, BATCH_MESSAGES // 3) + 17


@pytest.fixture(scope="module")
def long_result() -> PipelineResult:
    m = motion("coning", rate_hz=200.0, duration_s=(SAMPLES - 1) / 200.0)
    return run(to_stream(m, source="coning.csv"), runs="quat,euler")


def _shares(terminal: Terminal) -> list[int]:
    return [Terminal.share(d) for d in terminal.draws()]


@pytest.mark.parametrize("name", ["t.csv", "t.tum", "t.mcap", "bag"])
def test_a_long_file_moves_its_bar_while_it_is_written(
    tmp_path: Path, terminal: Terminal, long_result: PipelineResult, name: str
) -> None:
    written = writers.write(tmp_path / name, long_result, progress=True)
    assert all(p.exists() for p in written)
    shares = _shares(terminal)
    assert shares[-1] == 100
    assert shares == sorted(shares)
    # more than one step for each run (text tables: one file a run) or for the one file (ROS messages)
    inner = [s for s in shares if 0 < s < 100]
    assert len(set(inner)) >= (4 if name in ("t.csv", "t.tum") else 2), shares
    if name in ("t.csv", "t.tum"):
        assert 50 in shares  # the first run's file done: half the samples


@pytest.mark.parametrize("name", ["t.parquet", "t.rrd"])
def test_a_writer_of_a_run_at_a_time_advances_by_its_samples(
    tmp_path: Path, terminal: Terminal, long_result: PipelineResult, name: str
) -> None:
    writers.write(tmp_path / name, long_result, progress=True)
    assert sorted(set(_shares(terminal))) == [50, 100]  # the last run drawn again as the bar ends


def test_a_figure_advances_by_its_rows_of_panels_then_its_saving(
    tmp_path: Path, terminal: Terminal, long_result: PipelineResult
) -> None:
    writers.write(tmp_path / "t.png", long_result, progress=True)
    # the drift row, the Euler angles' and the rates', each a share of 3 + 2, the last two for saving
    assert sorted(set(_shares(terminal))) == [20, 40, 60, 100]


def test_the_bar_counts_every_runs_samples(long_result: PipelineResult) -> None:
    sizes = [r.trajectory.t_ns.size for r in long_result.runs]
    assert writers.samples(long_result) == sum(sizes) == 2 * SAMPLES
    assert np.all(np.diff(long_result.runs[0].trajectory.t_ns) > 0)
