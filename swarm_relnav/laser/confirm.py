"""M-of-N confirmation of detections across scans (paper §3: "multiple consecutive complete scans").

A candidate starts or extends a track when it lies within ``radius_m`` of
the track's last position (nearest first, one candidate per track per scan).
A track is confirmed in a scan when it was seen in at least M of the last N
scans, that one included. A group that failed a shape test (``unlike``) joins
the nearest track within ``radius_m`` not met by a candidate in that scan, after
the candidates, moves it there and stamps it with the time of that failure
(`Track.unlike_t_s`), so the detector can refuse a track that looked unlike a
UAV a moment ago (a walking leg pair passes in a few scans of many). A failure
marked a possible relapse that meets a track seen before (a failure after a
pass) stamps `Track.relapse_t_s` too. Carried along by its failures, the track
of a person who walks on while failing stays one track. Where no track is near,
an unlike group starts one. A candidate takes a track it has been seen in
before one of unlike groups alone, so without unlike groups confirmation is
what it was without them. Tracks not met by a candidate or an unlike group
for N scans are dropped.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from swarm_relnav.errors import InputError

__all__ = ["Confirmer", "Track"]


@dataclass
class Track:
    """A candidate seen in ``seen`` scan numbers, last at ``p_n`` (3,).

    ``last_scan``: the latest scan that met it (a candidate or an unlike group);
    ``unlike_t_s``: the time (s) of its latest unlike group, -inf if none;
    ``relapse_t_s``: the time (s) of its latest unlike group marked a possible relapse
    that met it after it had been seen (a shape failure after a pass), -inf if none;
    ``first_t_s``: the time (s) of the scan that started it (NaN if not given).
    """

    track_id: int
    p_n: np.ndarray
    seen: list[int] = field(default_factory=list)
    last_scan: int = -1
    unlike_t_s: float = -math.inf
    relapse_t_s: float = -math.inf
    first_t_s: float = math.nan


class Confirmer:
    """M-of-N confirmation; ``update`` once per scan, in scan order."""

    def __init__(self, m: int = 2, n: int = 3, radius_m: float = 1.0) -> None:
        if not 1 <= m <= n or radius_m <= 0.0:
            raise InputError(f"confirmation needs 1 <= M <= N and radius_m > 0, "
                             f"got M={m}, N={n}, radius_m={radius_m}")
        self.m, self.n, self.radius_m = m, n, radius_m
        self.tracks: list[Track] = []
        self._next_id = 0

    def update(self, scan_no: int, p_n: np.ndarray, unlike_p_n: np.ndarray | None = None,
               t_s: float = math.nan,
               relapse: Sequence[bool] | None = None,
               keep_p_n: np.ndarray | None = None) -> list[tuple[Track, bool]]:
        """Attach the candidates ``p_n`` (K, 3) of scan ``scan_no``, then its unlike groups
        ``unlike_p_n`` (U, 3) at time ``t_s`` (s; needed with unlike groups, and for
        `Track.first_t_s`); ``relapse`` (U,) says which of them stamp `Track.relapse_t_s`
        on a track seen before (default: all). ``keep_p_n`` (G, 3): groups seen only in
        part (too few rays, attached to something, below the least height); each keeps
        alive the tracks with an unlike stamp within ``radius_m`` of it that nothing else
        met in this scan, unmoved and unstamped, so a person seen in pieces between two
        of its shape failures stays the track that failed.

        Returns, per candidate, its track and whether the track is confirmed.
        """
        has_unlike = unlike_p_n is not None and len(unlike_p_n) > 0
        if has_unlike and not math.isfinite(t_s):
            raise InputError("Confirmer.update: unlike groups need the scan time t_s")
        self.tracks = [t for t in self.tracks if scan_no - t.last_scan < self.n]
        out = self._attach(scan_no, p_n, [t for t in self.tracks if t.seen])
        rest = [k for k, track in enumerate(out) if track is None]
        unlike_only = [t for t in self.tracks if not t.seen]
        if rest and unlike_only:
            for k, track in zip(rest, self._attach(scan_no, p_n[rest], unlike_only),
                                strict=True):
                out[k] = track
        for k in range(len(p_n)):
            track = out[k]
            if track is None:
                track = out[k] = self._new_track(p_n[k], scan_no, t_s)
            track.seen.append(scan_no)
        if has_unlike:
            for k, track in enumerate(self._attach(scan_no, unlike_p_n, self.tracks)):
                if track is None:
                    track = self._new_track(unlike_p_n[k], scan_no, t_s)
                elif track.seen and (relapse is None or relapse[k]):
                    track.relapse_t_s = t_s
                track.unlike_t_s = t_s
        if keep_p_n is not None and len(keep_p_n):
            pts = np.asarray(keep_p_n, dtype=float)
            for track in self.tracks:
                if (track.last_scan != scan_no and math.isfinite(track.unlike_t_s)
                        and np.min(np.linalg.norm(pts - track.p_n, axis=1)) <= self.radius_m):
                    track.last_scan = scan_no
        result = []
        for track in out:
            del track.seen[:-self.n]
            recent = sum(1 for s in track.seen if scan_no - s < self.n)
            result.append((track, recent >= self.m))
        return result

    def _new_track(self, p_n: np.ndarray, scan_no: int, t_s: float) -> Track:
        track = Track(self._next_id, p_n, last_scan=scan_no, first_t_s=t_s)
        self._next_id += 1
        self.tracks.append(track)
        return track

    def _attach(self, scan_no: int, p_n: np.ndarray,
                tracks: list[Track]) -> list[Track | None]:
        """Per point, the nearest of ``tracks`` within ``radius_m`` not yet met in this scan
        (greedy, nearest pairs first; a handful of points and tracks per scan), marked met
        and moved to the point; None where there is none."""
        out: list[Track | None] = [None] * len(p_n)
        if not len(p_n) or not tracks:
            return out
        pts = np.asarray(p_n, dtype=float).tolist()
        last = [t.p_n.tolist() for t in tracks]
        pairs = sorted((math.dist(p, q), k, j) for k, p in enumerate(pts)
                       for j, q in enumerate(last))
        for dist, k, j in pairs:
            if dist > self.radius_m:
                break
            track = tracks[j]
            if out[k] is not None or track.last_scan == scan_no:
                continue
            track.last_scan = scan_no
            track.p_n = p_n[k]
            out[k] = track
        return out
