"""A run of one segment makes each block's ω kernel and increments on a thread of its own: the same run as in turn."""

from __future__ import annotations

import threading
from typing import Any

import numpy as np
import pytest
import slow_reference

from imuprop import integrate, propagate
from imuprop.errors import TimingError
from imuprop.model import GyroStream, Trajectory

COMBOS = [
    ("matrix", "rk4", "cubic", "every"),
    ("matrix", "rk4", "zoh", "never"),
    ("matrix", "exp", "linear", 5),
    ("matrix", "forward", "zoh", "every"),
    ("euler", "rk4", "cubic", "every"),
    ("quat", "rk4", "linear", "every"),
    ("quat", "exp", "cubic", 3),
]
ARRAYS = ("quat_wxyz", "norm_error", "orthogonality_error", "det_error", "euler_rpy_rad")


@pytest.fixture
def small_blocks(monkeypatch: pytest.MonkeyPatch) -> list[str]:
    """Blocks of 7 intervals in one segment; the names of the threads each block's ω kernel ran on, in order."""
    monkeypatch.setattr(propagate, "BLOCK", 7)
    monkeypatch.setattr(propagate, "SEGMENT_BLOCKS", 10**6)
    names: list[str] = []
    produce = propagate._produce

    def recorded(*args: Any) -> bool:
        names.append(threading.current_thread().name)
        return produce(*args)

    monkeypatch.setattr(propagate, "_produce", recorded)
    return names


def _run(stream: GyroStream, combo: tuple[str, str, str, str | int], frame: str) -> Trajectory:
    method, solver, omega, renormalize = combo
    return integrate(stream, method=method, solver=solver, omega=omega, renormalize=renormalize, omega_frame=frame)


@pytest.mark.parametrize("frame", ["body", "world"])
@pytest.mark.parametrize("combo", COMBOS, ids=lambda c: "/".join(map(str, c)))
def test_blocks_made_ahead_give_the_run_made_in_turn_to_the_bit(
    combo: tuple[str, str, str, str | int], frame: str, small_blocks: list[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    stream = slow_reference.random_stream(300, seed=21)
    ahead = _run(stream, combo, frame)
    made_ahead = small_blocks[:]
    small_blocks.clear()
    monkeypatch.setattr(propagate, "threads", lambda: 1)
    in_turn = _run(stream, combo, frame)
    # The first call of each run is its compile on the first interval, in the calling thread.
    main = threading.current_thread().name
    assert len(made_ahead) == 1 + -(-299 // 7)
    assert made_ahead[0] == main
    assert set(made_ahead[1:]) == {"imuprop-ahead_0"}
    assert set(small_blocks) == {main}
    for name in ARRAYS:
        a, b = getattr(ahead, name), getattr(in_turn, name)
        assert (a is None) == (b is None), name
        if a is not None:
            np.testing.assert_array_equal(a, b, err_msg=name)
    assert ahead.events == in_turn.events


@pytest.mark.usefixtures("small_blocks")
@pytest.mark.parametrize("bad_at", [[3], [8], [40, 41], [150, 250], [299]])
@pytest.mark.parametrize("method", ["matrix", "euler"])
def test_the_first_bad_sample_is_named_when_blocks_are_made_ahead(bad_at: list[int], method: str) -> None:
    """A bad sample in the block being made, or past it: the run stops at the first, as in turn."""
    n = 300
    t = np.arange(n, dtype=np.int64) * 5_000_000
    w = np.full((n, 3), 0.1)
    w[bad_at, 1] = np.nan
    with pytest.raises(TimingError, match=f"at sample {bad_at[0]}$"):
        integrate(GyroStream(t, w, "bad.csv", "csv"), method=method, solver="rk4", omega="cubic")


def test_a_run_of_one_block_makes_it_in_the_calling_thread(small_blocks: list[str]) -> None:
    integrate(slow_reference.random_stream(8, seed=3), method="matrix", solver="rk4", omega="cubic")
    assert small_blocks == [threading.current_thread().name] * 2


@pytest.mark.parametrize(
    "combo", [("matrix", "rk4", "cubic", "every"), ("euler", "rk4", "linear", "every")], ids="/".join
)
def test_blocks_of_full_size_made_ahead_give_the_run_made_in_turn(
    combo: tuple[str, str, str, str], monkeypatch: pytest.MonkeyPatch
) -> None:
    """Blocks long enough that each is made while the one before is stepped, in two buffers taken in turn."""
    stream = slow_reference.random_stream(6 * propagate.BLOCK + 5, seed=22)
    ahead = _run(stream, combo, "body")
    monkeypatch.setattr(propagate, "threads", lambda: 1)
    in_turn = _run(stream, combo, "body")
    np.testing.assert_array_equal(ahead.quat_wxyz, in_turn.quat_wxyz)
