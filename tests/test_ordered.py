"""in_order: results in the pieces' order, a bounded number of pieces in hand, errors and closing."""

from __future__ import annotations

import threading
import time
from collections.abc import Iterator

import pytest

from imuprop.ordered import in_order


def same(k: int) -> int:
    return k


def counted(n: int, taken: list[int]) -> Iterator[int]:
    """0 .. n − 1, each noted in ``taken`` as it is taken."""
    for k in range(n):
        taken.append(k)
        yield k


@pytest.mark.parametrize("threads", [1, 2, 3])
def test_results_come_in_the_pieces_order_whatever_order_they_finish_in(threads: int) -> None:
    def slow_first(k: int) -> tuple[int, str]:
        time.sleep(0.002 * (k % 4 == 0))  # every fourth piece finishes after those behind it
        return k * k, threading.current_thread().name

    got = list(in_order(slow_first, range(40), threads, "probe"))
    assert [r for r, _ in got] == [k * k for k in range(40)]
    names = {name for _, name in got}
    if threads == 1:
        assert names == {threading.current_thread().name}
    else:
        assert all(name.startswith("probe") for name in names)


def test_no_more_than_threads_plus_one_pieces_are_taken_ahead() -> None:
    taken: list[int] = []
    results = in_order(same, counted(100, taken), 2, "probe")
    for k, r in enumerate(results):
        assert r == k
        assert len(taken) - (k + 1) <= 2  # the piece yielded and at most two behind it in hand
    assert len(taken) == 100


def test_an_error_is_raised_in_order_and_closing_stops_taking_pieces() -> None:
    taken: list[int] = []

    def fails_at_5(k: int) -> int:
        if k == 5:
            raise ValueError(f"piece {k}")
        return k

    results = in_order(fails_at_5, counted(1000, taken), 2, "probe")
    assert [next(results) for _ in range(5)] == [0, 1, 2, 3, 4]
    with pytest.raises(ValueError, match="piece 5"):
        next(results)
    assert len(taken) <= 8
    early = in_order(same, counted(1000, []), 2, "probe")
    assert next(early) == 0
    early.close()
    assert not any(t.name.startswith("probe") and t.is_alive() for t in threading.enumerate())


def test_fewer_than_two_pieces_of_a_sequence_are_done_in_the_calling_thread() -> None:
    def where(k: int) -> str:
        return f"{k} {threading.current_thread().name}"

    here = threading.current_thread().name
    assert list(in_order(where, [7], 4, "imuprop-test")) == [f"7 {here}"]
    assert list(in_order(where, [], 4, "imuprop-test")) == []
    assert all("imuprop-test" in r for r in in_order(where, [1, 2], 2, "imuprop-test"))
