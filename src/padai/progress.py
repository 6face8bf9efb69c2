"""Progress of a long command (`padai train`, `padai eval`) on stderr: a tqdm bar on a
terminal, plain lines in a log.

On a terminal (the stream's `isatty()`) a tqdm bar redraws in place, at most every
`REFRESH_S`: count, rate, elapsed and remaining time, and the caller's `detail` text.
Elsewhere (a pipe, a file, a test's captured stream) there is no bar; with `log_every_s` given,
`update` writes one plain line when at least that long has passed since the last one (the first
`update` always writes one, and `close` writes the last state if it has not been written):

    train overtake: 2048/200000 steps (1%), 312.4 steps/s, 0:00:07 elapsed, 0:10:34 left; ...

The rate of a line is taken over the time since the line before (since the start for the
first). Without `log_every_s`, nothing is written off a terminal.
"""

from __future__ import annotations

import sys
import time
from datetime import timedelta
from typing import TextIO

from tqdm import tqdm

REFRESH_S = 0.5  # fastest redraw of the terminal bar [s]


def duration_text(seconds: float) -> str:
    """[s] -> 'H:MM:SS'."""
    return str(timedelta(seconds=round(seconds)))


class Progress:
    """Progress towards `total` units (`unit`, singular: 'step', 'episode'), from `initial`.

    `stream`: where the bar or the lines go (default: sys.stderr, looked up when built).
    `log_every_s`: off a terminal, the least time between two plain lines [s] (0: a line at
    every `update`); None: no lines.
    """

    def __init__(self, total: int, label: str, unit: str, stream: TextIO | None = None,
                 log_every_s: float | None = None, initial: int = 0):
        self.total, self.label, self.unit = total, label, unit
        self.stream = sys.stderr if stream is None else stream
        self.log_every_s = log_every_s
        self.detail = ''
        self.done = initial
        self._bar = None
        self._tty = self.stream.isatty()
        self._closed = False
        if self._tty:
            # miniters=1: redraw on any update once REFRESH_S has passed, however the rate
            # changes (tqdm's adaptive miniters can skip redraws after a fast stretch).
            self._bar = tqdm(total=total, initial=initial, desc=label, unit=unit,
                             file=self.stream, dynamic_ncols=True, mininterval=REFRESH_S,
                             miniters=1, leave=False)
        self._t0 = self._line_t = time.monotonic()  # the start; when the last line was written
        self._line_done = initial  # the count then
        self._lines = 0
        self._unwritten = False  # an update since the last line

    def tick(self, done: int) -> None:
        """Move the terminal bar to `done`; never writes a line."""
        if self._bar is not None and done > self._bar.n:
            self._bar.update(done - self._bar.n)
        self.done = done

    def update(self, done: int, detail: str | None = None) -> None:
        """`done` units so far; `detail` (kept until replaced) follows the count on the bar and
        in the lines. Off a terminal, writes a line when `log_every_s` has passed."""
        if detail is not None:
            self.detail = detail
            if self._bar is not None:
                self._bar.set_postfix_str(detail, refresh=False)
        self.tick(done)
        self._unwritten = True
        if self._logging() and (
                self._lines == 0 or time.monotonic() - self._line_t >= self.log_every_s):
            self._write_line()

    def line(self) -> str:
        """The plain line of the current state (see the module docstring)."""
        now = time.monotonic()
        rate = (self.done - self._line_done) / max(now - self._line_t, 1e-9)
        left = duration_text((self.total - self.done) / rate) if rate > 0 else '?'
        text = (f'{self.label}: {self.done}/{self.total} {self.unit}s '
                f'({self.done / max(self.total, 1):.0%}), {rate:.1f} {self.unit}s/s, '
                f'{duration_text(now - self._t0)} elapsed, {left} left')
        return f'{text}; {self.detail}' if self.detail else text

    def write(self, text: str, stream: TextIO | None = None) -> None:
        """Print a line of text (to stdout by default) without breaking the bar."""
        stream = sys.stdout if stream is None else stream
        if self._bar is not None:
            tqdm.write(text, file=stream)
        else:
            print(text, file=stream, flush=True)

    def close(self) -> None:
        """Take the bar off the terminal, or write the last line; again: nothing."""
        if self._bar is not None:
            self._bar.close()
            self._bar = None
        elif self._logging() and self._unwritten:
            self._write_line()
        self._closed = True

    def _logging(self) -> bool:
        """Plain lines: off a terminal, asked for, not closed."""
        return not (self._tty or self._closed or self.log_every_s is None)

    def _write_line(self) -> None:
        print(self.line(), file=self.stream, flush=True)
        self._line_t, self._line_done = time.monotonic(), self.done
        self._lines += 1
        self._unwritten = False
