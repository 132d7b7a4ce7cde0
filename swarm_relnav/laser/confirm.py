"""M-of-N confirmation of detections across scans (paper §3: "multiple consecutive complete scans").

A candidate starts or extends a track when it lies within ``radius_m`` of
the track's last position (nearest first, one candidate per track per scan).
A track is confirmed in a scan when it was seen in at least M of the last N
scans, that one included. Tracks unseen for N scans are dropped.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from swarm_relnav.errors import InputError

__all__ = ["Confirmer", "Track"]


@dataclass
class Track:
    """A candidate seen in ``seen`` scan numbers, last at ``p_n`` (3,)."""

    track_id: int
    p_n: np.ndarray
    seen: list[int] = field(default_factory=list)


class Confirmer:
    """M-of-N confirmation; ``update`` once per scan, in scan order."""

    def __init__(self, m: int = 2, n: int = 3, radius_m: float = 1.0) -> None:
        if not 1 <= m <= n or radius_m <= 0.0:
            raise InputError(f"confirmation needs 1 <= M <= N and radius_m > 0, "
                             f"got M={m}, N={n}, radius_m={radius_m}")
        self.m, self.n, self.radius_m = m, n, radius_m
        self.tracks: list[Track] = []
        self._next_id = 0

    def update(self, scan_no: int, p_n: np.ndarray) -> list[tuple[Track, bool]]:
        """Attach the candidates ``p_n`` (K, 3) of scan ``scan_no``.

        Returns, per candidate, its track and whether the track is confirmed.
        """
        self.tracks = [t for t in self.tracks if scan_no - t.seen[-1] < self.n]
        out: list[tuple[Track, bool] | None] = [None] * len(p_n)
        if len(p_n) and self.tracks:
            # Greedy nearest pairs first (a handful of candidates and tracks per scan).
            pts = np.asarray(p_n, dtype=float).tolist()
            last = [t.p_n.tolist() for t in self.tracks]
            pairs = sorted((math.dist(p, q), k, j) for k, p in enumerate(pts)
                           for j, q in enumerate(last))
            for dist, k, j in pairs:
                if dist > self.radius_m:
                    break
                track = self.tracks[j]
                if out[k] is not None or track.seen[-1] == scan_no:
                    continue
                track.seen.append(scan_no)
                track.p_n = p_n[k]
                out[k] = (track, False)
        for k in range(len(p_n)):
            if out[k] is None:
                track = Track(self._next_id, p_n[k], [scan_no])
                self._next_id += 1
                self.tracks.append(track)
                out[k] = (track, False)
        result = []
        for track, _ in out:
            del track.seen[:-self.n]
            recent = sum(1 for s in track.seen if scan_no - s < self.n)
            result.append((track, recent >= self.m))
        return result
