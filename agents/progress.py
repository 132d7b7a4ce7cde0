"""One-line progress on stderr: a bar for simulation runs (sim time, percent, speed, ETA)
and, for work of unknown length after the run (drawing the plots), its name and the
seconds it has taken so far."""

from __future__ import annotations

import sys
import threading
import time
from typing import TextIO

from swarm_relnav.errors import InputError

__all__ = ["Progress", "Activity", "MIN_REDRAW_S", "SHOW_AFTER_S"]

#: Minimum wall time between two redraws, s (at most 10 Hz).
MIN_REDRAW_S = 0.1
#: Default wall time before the bar first appears, s: runs shorter than this stay silent.
SHOW_AFTER_S = 2.0
_BAR_WIDTH = 24


def _clock(seconds: float) -> str:
    s = max(0, round(seconds))
    return f"{s // 3600:d}:{s // 60 % 60:02d}:{s % 60:02d}"


class Progress:
    """Progress of a run of ``total_s`` simulated seconds.

    Parameters
    ----------
    total_s : simulated duration of the run, s (> 0).
    enabled : True or False to force; None (default) draws only when ``stream`` is a terminal.
    stream : where to draw (default ``sys.stderr``).
    show_after_s : wall time before the first draw, s, so runs shorter than this print nothing.
    clock : wall clock in s (default ``time.monotonic``; injectable for tests).
    """

    def __init__(self, total_s: float, enabled: bool | None = None,
                 stream: TextIO | None = None, show_after_s: float = SHOW_AFTER_S,
                 clock=time.monotonic) -> None:
        if not total_s > 0.0:
            raise InputError(f"total_s: {total_s} must be > 0")
        self.total_s = float(total_s)
        self._stream = sys.stderr if stream is None else stream
        self.enabled = self._stream.isatty() if enabled is None else bool(enabled)
        self._clock = clock
        self._show_after_s = float(show_after_s)
        self._t0 = clock()
        self._last_draw = -float("inf")
        self._t_sim = 0.0
        self._drawn = False

    def line(self, t_sim: float, wall_s: float) -> str:
        """The text of the bar at sim time ``t_sim`` (s) after ``wall_s`` wall seconds."""
        frac = min(max(t_sim / self.total_s, 0.0), 1.0)
        filled = round(frac * _BAR_WIDTH)
        bar = "#" * filled + "-" * (_BAR_WIDTH - filled)
        if wall_s > 0.0 and t_sim > 0.0:
            speed = t_sim / wall_s
            eta = _clock((self.total_s - t_sim) / speed)
            rate = f"{speed:7.1f}x real time"
        else:
            eta, rate = "-:--:--", "      -x real time"
        return (f"[{bar}] {t_sim:8.1f}/{self.total_s:.1f} s sim {100.0 * frac:5.1f} %"
                f" {rate}  ETA {eta}")

    def update(self, t_sim: float) -> None:
        """Report sim time ``t_sim`` (s); redraws at most every `MIN_REDRAW_S` of wall time."""
        self._t_sim = float(t_sim)
        if not self.enabled:
            return
        now = self._clock()
        if now - self._last_draw < MIN_REDRAW_S or now - self._t0 < self._show_after_s:
            return
        self._last_draw = now
        self._stream.write("\r" + self.line(self._t_sim, now - self._t0))
        self._stream.flush()
        self._drawn = True

    def close(self) -> None:
        """Draw the final state and end the line (nothing if disabled or never drawn)."""
        if self.enabled and self._drawn:
            now = self._clock()
            self._stream.write("\r" + self.line(self._t_sim, now - self._t0) + "\n")
            self._stream.flush()
            self._drawn = False

    @staticmethod
    def activity(label: str, enabled: bool | None = None,
                 stream: TextIO | None = None) -> Activity:
        """An `Activity` line for ``label`` (e.g. ``"drawing the plots"``)."""
        return Activity(label, enabled, stream)

    def __enter__(self) -> Progress:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class Activity:
    """``LABEL ... N s`` on one line, redrawn each second while the work runs, then
    ``LABEL: done in N.N s``.

    Parameters
    ----------
    label : what is being done.
    enabled : True or False to force; None (default) draws only when ``stream`` is a terminal.
    stream : where to draw (default ``sys.stderr``).
    clock : wall clock in s (default ``time.monotonic``).
    """

    def __init__(self, label: str, enabled: bool | None = None, stream: TextIO | None = None,
                 clock=time.monotonic) -> None:
        self.label = label
        self._stream = sys.stderr if stream is None else stream
        self.enabled = self._stream.isatty() if enabled is None else bool(enabled)
        self._clock = clock
        self._done = threading.Event()
        self._thread: threading.Thread | None = None
        self._t0 = 0.0

    def _draw(self, text: str) -> None:
        self._stream.write("\r" + text)
        self._stream.flush()

    def _redraw(self) -> None:
        while not self._done.wait(1.0):
            self._draw(f"{self.label} ... {self._clock() - self._t0:.0f} s")

    def __enter__(self) -> Activity:
        self._t0 = self._clock()
        if self.enabled:
            self._draw(f"{self.label} ...")
            self._thread = threading.Thread(target=self._redraw, name="progress", daemon=True)
            self._thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self._done.set()
        if self._thread is not None:
            self._thread.join()
        if self.enabled:
            self._draw(f"{self.label}: done in {self._clock() - self._t0:.1f} s\n")
