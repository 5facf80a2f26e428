"""A function over a sequence of pieces on a few threads, the results in the pieces' order; how many threads.

For work that releases the GIL (Arrow parsing or formatting a block of a
table): a piece is taken only when the one ``threads`` places before it is
done, so memory holds a fixed number of pieces, however long the sequence.
"""

from __future__ import annotations

import os
from collections import deque
from collections.abc import Callable, Generator, Iterable, Sized
from typing import TYPE_CHECKING, TypeVar

if TYPE_CHECKING:
    from concurrent.futures import Future

T = TypeVar("T")
R = TypeVar("R")


def threads() -> int:
    """The threads this process may use: the cores it may run on, no more than ``OMP_NUM_THREADS`` when set.

    One process per core (a Dask worker) sets ``OMP_NUM_THREADS=1``, and then works on one thread.
    """
    n = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1
    limit = os.environ.get("OMP_NUM_THREADS", "")
    return max(1, min(n, int(limit))) if limit.isdigit() and int(limit) > 0 else max(1, n)


def in_order(fn: Callable[[T], R], pieces: Iterable[T], threads: int, name: str) -> Generator[R, None, None]:
    """``fn(piece)`` for each piece, yielded in order, up to ``threads`` at once on threads called ``name``.

    With ``threads`` below 2, or fewer than two pieces (of a sequence whose
    length is known), each piece is done in the calling thread when its result
    is asked for. Otherwise ``threads + 1`` pieces are in hand at most:
    one more than the threads, so that no thread waits while the caller takes a
    result. Closing the iterator (or an exception from ``fn``, raised where its
    result is yielded) cancels the pieces not started and waits for the others.
    """
    if threads < 2 or (isinstance(pieces, Sized) and len(pieces) < 2):
        yield from map(fn, pieces)
        return
    from concurrent.futures import ThreadPoolExecutor

    pool = ThreadPoolExecutor(threads, thread_name_prefix=name)
    pending: deque[Future[R]] = deque()
    try:
        for piece in pieces:
            pending.append(pool.submit(fn, piece))
            if len(pending) > threads:
                yield pending.popleft().result()
        while pending:
            yield pending.popleft().result()
    finally:
        pool.shutdown(wait=True, cancel_futures=True)


__all__ = ["in_order", "threads"]
