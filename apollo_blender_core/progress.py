"""Progress of a longer job on stderr: a live bar on a terminal, plain lines anywhere else.

Every progress display of apollo_blender goes through :class:`Progress`. On a terminal it is a tqdm bar (redrawn
in place, with a rate and an ETA). Written to a file, a pipe or a CI log it prints a few whole lines instead,
without carriage returns or escape codes: one at each tenth of a known total (at most every few seconds for an
unknown one), one when the description changes, and a last one with the count and the time taken.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Iterable, Iterator
from types import TracebackType
from typing import TYPE_CHECKING, TextIO, TypeVar

if TYPE_CHECKING:
    from tqdm import tqdm

T = TypeVar("T")

#: seconds between the plain lines of a count without a known total
PLAIN_INTERVAL_S = 5.0


def _is_terminal(stream: TextIO) -> bool:
    isatty = getattr(stream, "isatty", None)
    try:
        return bool(isatty is not None and isatty())
    except ValueError:  # a closed stream
        return False


def _amount(n: float, unit: str, scale: bool) -> str:
    """``n`` with its unit, in k/M/G steps when ``scale`` (bytes: ``12.3 MB``)."""
    if not scale:
        return f"{int(n)} {unit}"
    for prefix in ("", "k", "M", "G", "T"):
        if abs(n) < 1000 or prefix == "T":
            return f"{n:.0f} {unit}" if prefix == "" else f"{n:.1f} {prefix}{unit}"
        n /= 1000
    raise AssertionError("unreachable")


class Progress:
    """A count towards ``total`` (None: unknown) of ``unit``; ``enabled=False`` shows nothing.

    Args:
        total: how many ``unit`` the job has, None when not known.
        desc: what is counted (a file name, ``"robot: meshes"``).
        unit: the thing counted (``"msg"``, ``"link"``, ``"B"``).
        initial: the count already done (a resumed job).
        unit_scale: show large counts in k/M/G steps (for bytes).
        leave: keep the terminal bar on screen when closed.
        stream: where it goes (default: ``sys.stderr`` when the progress starts).
    """

    def __init__(self, total: int | None = None, *, desc: str = "", unit: str = "it", enabled: bool = True,
                 initial: int = 0, unit_scale: bool = False, leave: bool = False,
                 stream: TextIO | None = None) -> None:
        self.total = total
        self.n = initial
        self.desc = desc
        self.unit = unit
        self.enabled = enabled
        self._scale = unit_scale
        self._stream = stream if stream is not None else sys.stderr
        self._postfix = ""
        self._staged = False  # the description names stages: they make the plain lines, not the tenths
        self._bar: tqdm[None] | None = None
        self._started = time.perf_counter()
        self._last_line = self._started
        self._tenths = self._tenth(initial)
        self._closed = not enabled
        if enabled and _is_terminal(self._stream):
            from tqdm import tqdm

            self._bar = tqdm(total=total, initial=initial, desc=desc or None, unit=unit, unit_scale=unit_scale,
                             leave=leave, file=self._stream, dynamic_ncols=True)

    @property
    def is_terminal_bar(self) -> bool:
        """Whether this progress is drawn as a live bar (on a terminal)."""
        return self._bar is not None

    def update(self, n: int = 1) -> None:
        """``n`` more done."""
        self.set_count(self.n + n)

    def set_count(self, n: int) -> None:
        """The count is now ``n`` (e.g. the bytes read so far)."""
        step, self.n = n - self.n, n
        if self._closed:
            return
        if self._bar is not None:
            self._bar.update(step)
            return
        tenth = self._tenth(n)
        now = time.perf_counter()
        if self._staged:
            return
        if self.total:
            if tenth > self._tenths and tenth < 10:
                self._tenths = tenth
                self._line(f"{self._count()} ({100 * n // self.total}%)")
        elif now - self._last_line >= PLAIN_INTERVAL_S:
            self._line(self._count())

    def iterate(self, items: Iterable[T]) -> Iterator[T]:
        """Each of ``items``, counting one as the next is asked for; closes at the end."""
        try:
            for item in items:
                yield item
                self.update()
        finally:
            self.close()

    def set_description(self, desc: str) -> None:
        """What is being done now (a stage name); printed as a line of its own when not on a terminal."""
        self.desc = desc
        self._staged = True
        if self._closed:
            return
        if self._bar is not None:
            self._bar.set_description(desc)
        else:
            self._line(f"{self._count()} done" if self.total else "")

    def set_postfix(self, text: str) -> None:
        """Extra figures after the bar (e.g. rates per worker); on a terminal only, and in the last plain line."""
        self._postfix = text
        if self._bar is not None and not self._closed:
            self._bar.set_postfix_str(text, refresh=False)

    def close(self) -> None:
        """The end: the bar goes (or stays, with ``leave``); a plain last line says what was done and how long it
        took."""
        if self._closed:
            return
        self._closed = True
        if self._bar is not None:
            self._bar.close()
            return
        elapsed = time.perf_counter() - self._started
        postfix = f" ({self._postfix})" if self._postfix else ""
        self._line(f"done, {self._count()} in {elapsed:.1f} s{postfix}")

    def __enter__(self) -> Progress:
        return self

    def __exit__(self, kind: type[BaseException] | None, value: BaseException | None,
                 traceback: TracebackType | None) -> None:
        self.close()

    def _tenth(self, n: int) -> int:
        return int(10 * n // self.total) if self.total else 0

    def _count(self) -> str:
        done = _amount(self.n, self.unit, self._scale)
        if not self.total:
            return done
        total = _amount(self.total, self.unit, self._scale)
        return f"{done}/{total}" if self._scale else f"{self.n}/{total}"

    def _line(self, text: str) -> None:
        self._last_line = time.perf_counter()
        head = self.desc or "progress"
        self._stream.write(f"{head}: {text}\n" if text else f"{head}\n")
        self._stream.flush()
