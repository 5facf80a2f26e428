"""Progress bars and notices for long stages: drawn on a terminal only, a bar only after about a second.

Piped or redirected output (``stderr`` not a terminal) never sees it, so logs
and test output stay clean. Readers, the integrator and the other long stages use it as::

    with Progress(total_steps, "reading /imu", enabled=options.progress) as bar:
        for piece in pieces:
            bar.advance()
"""

from __future__ import annotations

import sys
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from types import TracebackType
from typing import TextIO

#: Seconds a read must have lasted before the bar appears.
DELAY_S = 1.0
_REFRESH_S = 0.1
_WIDTH = 30


class Progress:
    """Count steps of a long operation and draw a bar on a terminal.

    Args:
        total: expected number of steps (``advance`` calls); at least 1.
        label: shown before the bar.
        enabled: ``False`` makes every call a no-op.
        stream: where to draw (``sys.stderr`` by default).
        delay_s: seconds before the bar first appears (default :data:`DELAY_S`).
    """

    def __init__(
        self,
        total: int,
        label: str,
        enabled: bool = True,
        stream: TextIO | None = None,
        delay_s: float | None = None,
    ) -> None:
        self.total = max(int(total), 1)
        self.label = label
        self.stream = stream if stream is not None else sys.stderr
        self.enabled = bool(enabled) and _is_terminal(self.stream)
        self.delay_s = DELAY_S if delay_s is None else delay_s
        self.done = 0
        #: Text drawn after the bar (``3 done, 1 failed, 6 left``), set by the caller.
        self.note = ""
        self.drawn = False
        self._start = time.monotonic()
        self._last = 0.0
        self._lock = threading.Lock()

    def __enter__(self) -> Progress:
        self._start = time.monotonic()
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        if self.drawn:
            if exc_type is None:
                self.done = self.total
                self._draw(time.monotonic())
            self.stream.write("\n")
            self.stream.flush()

    def restart(self, note: str) -> None:
        """Count from 0 again, ``note`` drawn after the bar: a second pass over what was counted."""
        with self._lock:
            self.done = 0
            self.note = note

    def advance(self, steps: int = 1) -> None:
        """Count ``steps`` more and redraw at most every 0.1 s."""
        with self._lock:  # a run's segments advance it from threads of their own
            self.done += steps
            if not self.enabled:
                return
            now = time.monotonic()
            if now - self._start >= self.delay_s and now - self._last >= _REFRESH_S:
                self._draw(now)

    def advance_to(self, done: int) -> None:
        """Count up to ``done`` steps in all, as :meth:`advance` does; nothing when that many are counted already."""
        if done > self.done:
            self.advance(done - self.done)

    def _draw(self, now: float) -> None:
        self._last = now
        self.drawn = True
        frac = min(self.done / self.total, 1.0)
        fill = round(frac * _WIDTH)
        elapsed = now - self._start
        note = f" {self.note}" if self.note else ""
        self.stream.write(f"\r{self.label} [{'#' * fill}{'.' * (_WIDTH - fill)}] {frac:4.0%} {elapsed:5.1f} s{note}")
        self.stream.flush()


class Stopwatch:
    """Wall-clock seconds per stage, in the order the stages first ran (the report's ``timings_s``).

    Stages are timed one after the other, never nested, so their sum is at most
    the wall time of the whole command.
    """

    def __init__(self) -> None:
        self.seconds: dict[str, float] = {}

    @contextmanager
    def stage(self, name: str) -> Iterator[None]:
        """Time the ``with`` block as stage ``name`` (added to its earlier time when it ran before)."""
        start = time.perf_counter()
        try:
            yield
        finally:
            self.seconds[name] = self.seconds.get(name, 0.0) + time.perf_counter() - start


def notice(text: str, enabled: bool = True, stream: TextIO | None = None) -> None:
    """Write ``text`` as one line on a terminal (``sys.stderr`` by default); nothing when piped or disabled."""
    out = stream if stream is not None else sys.stderr
    if enabled and _is_terminal(out):
        out.write(text + "\n")
        out.flush()


def _is_terminal(stream: TextIO) -> bool:
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError):
        return False


__all__ = ["DELAY_S", "Progress", "Stopwatch", "notice"]
