"""The static scene in n, for a rover that moves: voxels and how long each has been hit.

The per-ray static-scene model (`swarm_relnav.laser.background`) lives in the
scanner frame and holds only while the rover stands still. A rover whose pose
in n is known to centimetres (a recording registered by scan matching,
`swarm_relnav.laser.scanmatch`) can keep the scene in n instead. Every return
of every scan, placed in n by the scanner's pose, marks its voxel (edge
``voxel_m``) with the time of the hit; a voxel keeps the time its current run
of hits began, the time of its latest hit and how many scans hit it. A run
survives gaps of up to ``gap_s`` without a hit (a scan that missed it, a leg
in front); a longer gap starts a new one.

A voxel becomes *static* when its run has lasted ``static_s`` (something has
been there, in n, that long), or, sooner, when its run has ``min_hits`` hits
over at least ``parallax_s`` and its latest hit lies ``parallax_m`` from where
its first hit lay in the scanner's frame: something stayed in one voxel of n
while it moved that much as the rover saw it, by the rover's driving or
turning; not a thing that moves with the rover (it stays put in the scanner's
frame), and not one that moves on its own (it leaves the voxel). Once static,
a voxel stays static until ``forget_s`` after its last hit, also while the
rover looks away. A wall, a parked rover or a chair is static within
``static_s`` of being seen, sooner from a rover that drives past it, and
whatever piece of it a segmentation later cuts out; a walking leg, or a UAV
crossing the plane, hits a voxel for a fraction of a second and moves on. A
return counts as static where any voxel within one voxel of it (its 3×3×3
block) is static, which absorbs the pose error of the registration and the
voxel quantisation. A UAV that hovers is, to this model, part of the scene:
within ``static_s`` from a rover standing still (as in the per-ray model),
sooner from one driving past it.

Nothing here sees background leave: a voxel not hit is not known to be empty (a
ray passing through it would say so; this model does not trace rays). A voxel
is forgotten ``forget_s`` after its last hit; until then something that moves
into it is taken for the static scene, which can hide a UAV close to a wall but
never make a fix.
"""

from __future__ import annotations

import math

import numpy as np

from swarm_relnav.errors import InputError

__all__ = ["SceneMap"]

_OFFSET = 1 << 20                       # voxel indices within ±2^20 (±100 km at 0.1 m)
_NEIGHBOURS = np.array([(i << 42) + (j << 21) + k for i in (-1, 0, 1) for j in (-1, 0, 1)
                        for k in (-1, 0, 1)], dtype=np.int64)


class SceneMap:
    """Voxels of n, their current run of hits and whether they are static.

    Parameters
    ----------
    voxel_m : voxel edge (m).
    static_s : a voxel whose run has lasted this long (s) is static.
    parallax_m, parallax_s, min_hits : a voxel whose run has ``min_hits`` hits over
        ``parallax_s`` (s) and whose latest hit has moved ``parallax_m`` (m) in the
        scanner's frame since its first is static.
    gap_s : a run survives this long (s) without a hit.
    forget_s : a voxel is forgotten this long (s) after its last hit.
    """

    def __init__(self, voxel_m: float = 0.1, static_s: float = 2.0, parallax_m: float = 0.3,
                 parallax_s: float = 0.25, min_hits: int = 3, gap_s: float = 0.5,
                 forget_s: float = 30.0) -> None:
        if not (voxel_m > 0.0 and static_s > 0.0 and parallax_m > 0.0 and parallax_s >= 0.0
                and min_hits >= 1 and gap_s > 0.0 and forget_s > 0.0):
            raise InputError(f"SceneMap: need voxel_m, static_s, parallax_m, gap_s, forget_s "
                             f"> 0, parallax_s >= 0 and min_hits >= 1, got voxel_m={voxel_m}, "
                             f"static_s={static_s}, parallax_m={parallax_m}, "
                             f"parallax_s={parallax_s}, min_hits={min_hits}, gap_s={gap_s}, "
                             f"forget_s={forget_s}")
        self.voxel_m, self.static_s, self.forget_s, self.gap_s = voxel_m, static_s, forget_s, gap_s
        self.parallax_m, self.parallax_s, self.min_hits = parallax_m, parallax_s, min_hits
        # voxel key -> [run's first hit t_s, last hit t_s, hits, static (0/1), x, y, z (m):
        # the run's first hit in the scanner frame s of its scan]
        self._voxels: dict[int, list[float]] = {}
        self._pruned_t_s = -np.inf

    def __len__(self) -> int:
        return len(self._voxels)

    def _keys(self, p_n: np.ndarray) -> np.ndarray:
        idx = np.floor(np.asarray(p_n, dtype=float).reshape(-1, 3) / self.voxel_m)
        idx = idx.astype(np.int64) + _OFFSET
        if np.any((idx < 0) | (idx >= 2 * _OFFSET)):
            raise InputError("SceneMap: a point lies beyond the map's reach (±2^20 voxels)")
        return (idx[:, 0] << 42) + (idx[:, 1] << 21) + idx[:, 2]

    def add(self, p_n: np.ndarray, t_s: float, C_ns: np.ndarray, p_s_n: np.ndarray) -> None:
        """Record the hits ``p_n`` (P, 3) of one scan at time ``t_s`` (s), made by the
        scanner at ``p_s_n`` (3,) m in n with attitude ``C_ns`` (3, 3)."""
        voxels = self._voxels
        p_n = np.asarray(p_n, dtype=float).reshape(-1, 3)
        keys, first = np.unique(self._keys(p_n), return_index=True)
        p_s = ((p_n[first] - p_s_n) @ C_ns).tolist()
        for key, here in zip(keys.tolist(), p_s, strict=True):
            v = voxels.get(key)
            if v is None or t_s - v[1] > self.forget_s:
                voxels[key] = [t_s, t_s, 1, 0, *here]
                continue
            if t_s - v[1] > self.gap_s:                    # a new run; static stays known
                v[0], v[2], v[4:7] = t_s, 0, here
            v[1] = t_s
            v[2] += 1
            if not v[3]:
                span = t_s - v[0]
                v[3] = int(span >= self.static_s or (
                    span >= self.parallax_s and v[2] >= self.min_hits
                    and math.dist(here, v[4:7]) >= self.parallax_m))
        if t_s - self._pruned_t_s > self.forget_s:       # drop what is forgotten
            self._voxels = {k: v for k, v in voxels.items() if t_s - v[1] <= self.forget_s}
            self._pruned_t_s = t_s

    def static_share(self, p_n: np.ndarray, t_s: float) -> float:
        """Share of the points ``p_n`` (P, 3) that lie in the static scene at ``t_s`` (s);
        0 for no points."""
        keys = self._keys(p_n)
        if keys.size == 0:
            return 0.0
        voxels, forget_s = self._voxels, self.forget_s
        static = 0
        for key in keys.tolist():
            for near in (key + _NEIGHBOURS).tolist():
                v = voxels.get(near)
                if v is not None and v[3] and t_s - v[1] <= forget_s:
                    static += 1
                    break
        return static / keys.size
