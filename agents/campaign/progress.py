"""Campaign progress on stderr: runs done of total, failures, ETA.

On a terminal one line redrawn in place (at most every 0.2 s); otherwise a
plain line per finished run, at most one every 5 s, and always the last.
"""

from __future__ import annotations

import sys
import time
from datetime import timedelta

__all__ = ["CampaignProgress"]

_BAR = 24


def _clock(s: float) -> str:
    return str(timedelta(seconds=round(s)))


class CampaignProgress:
    """``[#####---] 12/50 runs, 1 failed, 2.1 s/run, ETA 0:01:20`` (module docstring).

    ``total``: runs to do now (resumed runs excluded); ``enabled=None``: draw only if
    stderr is a terminal, else print plain lines; False: nothing.
    """

    def __init__(self, total: int, enabled: bool | None = None, stream=None) -> None:
        self.stream = stream or sys.stderr
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.enabled = True if enabled is None else enabled
        self.total = total
        self.done = 0
        self.failed = 0
        self._t0 = time.monotonic()
        self._last = -1e9

    def line(self) -> str:
        elapsed = time.monotonic() - self._t0
        rate = f", {elapsed / self.done:.1f} s/run" if self.done else ""
        eta = _clock(elapsed / self.done * (self.total - self.done)) if self.done else "?"
        fill = int(_BAR * self.done / self.total) if self.total else _BAR
        return (f"[{'#' * fill}{'-' * (_BAR - fill)}] {self.done}/{self.total} runs, "
                f"{self.failed} failed{rate}, ETA {eta}")

    def update(self, ok: bool) -> None:
        """Count one finished run (``ok`` False: it failed) and draw."""
        self.done += 1
        self.failed += not ok
        if not self.enabled:
            return
        now = time.monotonic()
        last = self.done == self.total
        if self.tty and (now - self._last >= 0.2 or last):
            self.stream.write("\r" + self.line())
        elif not self.tty and (now - self._last >= 5.0 or last):
            self.stream.write("campaign: " + self.line() + "\n")
        else:
            return
        self.stream.flush()
        self._last = now

    def close(self) -> None:
        if self.enabled and self.tty and self._last > 0:
            self.stream.write("\n")
            self.stream.flush()
