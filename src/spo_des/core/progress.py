"""Progress bars on stderr: tqdm on a terminal, plain lines anywhere else.

A bar drawn into a log file or a pipe leaves carriage returns and cursor movements
(``\\x1b[A`` for a bar below another) in it, so where stderr is not a terminal a bar
writes one plain line each time it passes a tenth of its total, and one when it closes.
A bar is made knowing its total, so it never draws unsized.
"""

from __future__ import annotations

import os
import sys
from typing import Any, Protocol, TextIO

#: A plain bar writes a line each time it passes one of this many shares of its total.
PLAIN_STEPS = 10


class Bar(Protocol):
    def update(self, n: float = 1) -> Any: ...
    def close(self) -> None: ...


def is_terminal(stream: TextIO) -> bool:
    """A terminal a bar can be drawn on: a tty that has a width (a pseudo-terminal made
    by a tool, ``script`` in a pipeline say, may report 0 columns: tqdm then draws
    nothing)."""
    try:
        if not stream.isatty():
            return False
        return os.get_terminal_size(stream.fileno()).columns > 0
    except (AttributeError, ValueError, OSError):  # no descriptor, a closed stream
        return False


class PlainBar:
    """``description: n/total unit`` lines, written as the count passes each tenth of
    the total, and on closing unless the last line already shows the count."""

    def __init__(self, description: str, total: int, unit: str, initial: int = 0,
                 stream: TextIO | None = None) -> None:  # fmt: skip
        self.description, self.total, self.unit = description, total, unit
        self.n = initial
        self.postfix = ""
        self._stream = stream
        self._shown: tuple[int, str] | None = None  # (count, postfix) of the last line
        self._closed = False
        self._write()

    def update(self, n: float = 1) -> None:
        before = self._tenth()
        self.n += int(n)
        if self._tenth() > before:
            self._write()

    def set(self, n: int, postfix: str = "") -> None:
        """The count (and a note such as ``failed=1``) set outright."""
        self.postfix = postfix
        self.update(n - self.n)

    def close(self) -> None:
        if not self._closed and self._shown != (self.n, self.postfix):
            self._write()
        self._closed = True

    def _tenth(self) -> int:
        return self.n * PLAIN_STEPS // self.total if self.total > 0 else 0

    def _write(self) -> None:
        self._shown = (self.n, self.postfix)
        note = f" ({self.postfix})" if self.postfix else ""
        stream = self._stream if self._stream is not None else sys.stderr
        stream.write(f"{self.description}: {self.n}/{self.total} {self.unit}s{note}\n")
        stream.flush()


def make_bar(description: str, total: int, unit: str, initial: int = 0) -> Any:
    """A bar over ``total`` items on stderr: tqdm on a terminal, :class:`PlainBar` else.

    ``initial`` items are done already (a resumed run's): shown, not counted in the rate.
    """
    if not is_terminal(sys.stderr):
        return PlainBar(description, total, unit, initial)
    from tqdm import tqdm

    return tqdm(total=total, initial=initial, desc=description, unit=unit, file=sys.stderr,
                dynamic_ncols=True)  # fmt: skip


class EpisodeBar:
    """The run's bar over its episodes, fed (done, failed, total) once per episode.

    It is made at the first update, when the total is known (so it never draws unsized,
    and a training before the episodes draws its own bars alone); episodes skipped on
    resume are shown as done but do not count toward the rate. It closes itself when the
    last episode is in, before the results are joined and the report is written.
    """

    def __init__(self, name: str) -> None:
        self._name = name
        self._bar: Any = None
        self._closed = False

    def update(self, done: int, failed: int, total: int) -> None:
        if self._closed:
            return
        if self._bar is None:
            self._bar = make_bar(self._name, total, "episode", initial=done)
        note = f"failed={failed}" if failed else ""
        if isinstance(self._bar, PlainBar):
            self._bar.set(done, note)
        else:
            self._bar.n = done
            self._bar.set_postfix_str(note, refresh=False)
            self._bar.refresh()
        if done >= total:
            self.close()

    def close(self) -> None:
        if self._bar is not None and not self._closed:
            self._bar.close()
        self._closed = True
