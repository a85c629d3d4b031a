"""A small progress bar for long runs (stderr; redrawn in place on a terminal, a line per 10 % otherwise)."""

from __future__ import annotations

import sys
import time
from typing import TextIO

__all__ = ["ProgressBar"]


class ProgressBar:
    """``bar = ProgressBar("scans", total)``; call ``bar(done, total)`` after each step, ``bar.close()``."""

    def __init__(self, label: str, total: int, *, stream: TextIO | None = None, width: int = 30) -> None:
        self.label = label
        self.total = max(int(total), 1)
        self.stream = stream or sys.stderr
        self.width = width
        self.start = time.monotonic()
        self._tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self._last_decile = -1
        self._closed = False

    def __call__(self, done: int, total: int | None = None) -> None:
        if total:
            self.total = max(int(total), 1)
        frac = min(max(done / self.total, 0.0), 1.0)
        elapsed = time.monotonic() - self.start
        text = f"{self.label}: {done}/{self.total} ({100 * frac:3.0f} %) {elapsed:6.1f} s"
        if self._tty:
            filled = round(frac * self.width)
            self.stream.write(f"\r[{'#' * filled}{'.' * (self.width - filled)}] {text}")
            self.stream.flush()
        else:
            decile = int(frac * 10)
            if decile != self._last_decile:
                self._last_decile = decile
                self.stream.write(text + "\n")
                self.stream.flush()

    def close(self) -> None:
        if self._tty and not self._closed:
            self.stream.write("\n")
            self.stream.flush()
        self._closed = True
