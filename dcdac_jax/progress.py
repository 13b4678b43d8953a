"""Progress of long work on stderr: a tqdm bar on a terminal, plain dated lines elsewhere.

A log file or a CI job gets one readable line every ``every_s`` seconds (and a last one at the
end) instead of a bar redrawn with carriage returns. The rate and the time left are measured
from the first update on, so a start-up (compilation, a server starting) does not skew them.
"""

from __future__ import annotations

import sys
import time
from typing import TextIO

__all__ = ["Progress"]


class Progress:
    """``total`` units of work (trials, env steps; ``initial`` of them done before) with a
    one-line status beside the count.

    >>> with Progress(100, "trials") as p:
    ...     p.update(10, "goal rate 0.60")
    """

    def __init__(self, total: int, unit: str, desc: str = "", every_s: float = 30.0, file: TextIO | None = None,
                 enabled: bool = True, initial: int = 0):  # fmt: skip
        self.total, self.unit, self.desc, self.every_s = total, unit, desc, every_s
        self.file = file or sys.stderr
        self.enabled = enabled
        self.done = initial
        self.status = ""
        self._t0 = time.perf_counter()
        self._last_line = self._t0
        self._bar = None
        self._closed = False
        self._first: tuple[float, int] | None = None
        if enabled and getattr(self.file, "isatty", lambda: False)():
            from tqdm import tqdm

            self._bar = tqdm(total=total, unit=f" {unit}", desc=desc or None, file=self.file, dynamic_ncols=True,
                             smoothing=0.1, initial=initial, unit_scale=total > 100_000)  # fmt: skip

    def update(self, n: int, status: str = "") -> None:
        """``n`` more units done; ``status``: what to show beside the count (a running rate)."""
        if self._first is None:  # the rate is measured from the first update on (start-up apart)
            self._first = (time.perf_counter(), self.done + n)
        self.done += n
        self.status = status or self.status
        if not self.enabled:
            return
        if self._bar is not None:
            self._bar.update(n)
            if status:
                self._bar.set_postfix_str(status, refresh=False)
        elif time.perf_counter() - self._last_line >= self.every_s:
            self._line()

    def _line(self) -> None:
        now = time.perf_counter()
        self._last_line = now
        elapsed = now - self._t0
        t1, n1 = self._first or (self._t0, 0)
        rate = (self.done - n1) / (now - t1) if now > t1 and self.done > n1 else 0.0
        if rate > 0:
            pace = f"{rate:.3g} {self.unit}/s, {(self.total - self.done) / rate:.0f} s left"
        else:  # one update so far: no rate yet
            pace = "rate from the next update on"
        head = f"{self.desc}: " if self.desc else ""
        status = f"  {self.status}" if self.status else ""
        print(f"{head}{self.done}/{self.total} {self.unit} in {elapsed:.0f} s ({pace}){status}", file=self.file,
              flush=True)  # fmt: skip

    def close(self) -> None:
        """The last line (or the bar closed)."""
        if not self.enabled or self._closed:
            return
        self._closed = True
        if self._bar is not None:
            self._bar.close()
        else:
            self._line()

    def __enter__(self) -> Progress:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
