"""The delayed-fusion history: recent IMU steps, the measurements applied at each, and replay.

A fix measured at ``t`` in the past is applied to the state stored at the
newest IMU step not after ``t``; the later steps are then propagated again
from their stored IMU samples and their own measurements re-applied, so the
result is the one the fix would have given on time (measurements of one step
in time order, ties in arrival order). What "apply", "restore" and "step" do
is the filter's business: the history only keeps records and replays.
"""

from __future__ import annotations

import bisect
from collections import deque
from collections.abc import Callable

import numpy as np

from ..ins import NominalState

__all__ = ["Record", "History"]


class Record:
    """One IMU step: the filter state right after propagating to ``t`` (s).

    ``nominal`` (`NominalState`), ``P`` (error covariance, shared with the filter,
    never written in place), ``level`` (the levelling anchor, or None), the raw IMU
    sample ``w``, ``f`` at ``t`` (None before the first), and ``meas``: the
    measurements applied at this step, ``(t, seq, record)`` in time order.
    """

    __slots__ = ("t", "nominal", "P", "level", "w", "f", "meas")

    def __init__(self, t: float, nominal: NominalState, P: np.ndarray, level, w, f) -> None:
        self.t, self.nominal, self.P, self.level, self.w, self.f = t, nominal, P, level, w, f
        self.meas: list = []


class History:
    """The records of the last ``span_s`` seconds (at least two kept), oldest first.

    Parameters
    ----------
    first : the record of the initial state.
    span_s : how far back a measurement may lie and still be applied at its own time.
    """

    __slots__ = ("_records", "_times", "_span_s", "_seq")

    def __init__(self, first: Record, span_s: float) -> None:
        self._records: deque[Record] = deque([first])
        self._times: deque[float] = deque([first.t])
        self._span_s = span_s
        self._seq = 0

    @property
    def oldest_t(self) -> float:
        """Time of the oldest record, s: a measurement before it is too old."""
        return self._times[0]

    @property
    def newest(self) -> Record:
        return self._records[-1]

    def push(self, rec: Record) -> None:
        """Append the record of a new IMU step; forget records older than the span."""
        records, times = self._records, self._times
        records.append(rec)
        times.append(rec.t)
        horizon = rec.t - self._span_s
        while len(times) > 2 and times[1] <= horizon:
            records.popleft()
            times.popleft()

    def at(self, t: float) -> Record:
        """The newest record not after ``t`` (``t`` >= `oldest_t`)."""
        return self._records[bisect.bisect_right(self._times, t) - 1]

    def insert(self, meas, apply: Callable, restore: Callable[[Record], None],
               step: Callable[[Record, Record], None]):
        """Apply ``meas`` (a record with a time ``t``) at its own time; returns what
        ``apply(meas)`` returned.

        On time (at the newest step, after its other measurements) it is applied
        at once. Otherwise the step it falls in is restored (``restore(rec)``), its
        measurements applied in time order, and every later step re-propagated
        (``step(previous, rec)``, which also stores the new state into ``rec``)
        with its own measurements applied after it.
        """
        records = self._records
        t = meas.t
        i = bisect.bisect_right(self._times, t) - 1
        self._seq += 1
        entry = (t, self._seq, meas)
        rec = records[i]
        rec.meas.append(entry)
        late = any(m[0] > t for m in rec.meas[:-1])
        if i == len(records) - 1 and not late:
            return apply(meas)
        rec.meas.sort(key=lambda m: (m[0], m[1]))
        restore(rec)
        result = None
        for m in rec.meas:
            r = apply(m[2])
            if m is entry:
                result = r
        for j in range(i + 1, len(records)):
            rj = records[j]
            step(records[j - 1], rj)
            for m in rj.meas:
                apply(m[2])
        return result
