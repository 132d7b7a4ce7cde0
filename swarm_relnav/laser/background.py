"""Static-scene model per turret angle, for a UGV standing still (paper §3, extended).

The paper's scans saw only the UAV and the sky; real ones see the ground,
rocks and rovers. For each turret-angle bin (``n_bins`` over a revolution)
the model learns, per ray, the background range as the nearest of the first
``learn_scans`` scans in that bin, each first passed through a 3-ray median
(no return counted as +inf) so that lone short or random readings do not
enter it. The nearest, not a typical, value keeps the model conservative: a
background too near can only hide a UAV in front of it, never make a false
fix; and a turret that turns while it learns sees each static surface at
several angles within one bin. A return is foreground when it is closer than
the background of its bin and of the two neighbouring bins by more than
``margin(r) = max(margin_m, k σ_r)``. A UAV that sits in the plane during
learning is absorbed until it leaves (see the re-seeding below).

After learning, the background follows slow changes: a return within the
margin pulls the stored range by ``alpha``; a cell that keeps reporting
farther (or no return) for ``learn_scans`` scans in a row is re-seeded with
the current value.
"""

from __future__ import annotations

import math

import numpy as np

from swarm_relnav.errors import InputError
from swarm_relnav.jit import kernel

__all__ = ["BackgroundModel"]


def _median3(r: np.ndarray) -> np.ndarray:
    """Median of each ray and its two neighbours (ends padded with +inf): drops lone readings."""
    left = np.concatenate([[np.inf], r[:-1]])
    right = np.concatenate([r[1:], [np.inf]])
    return np.maximum(np.minimum(left, r), np.minimum(np.maximum(left, r), right))


@kernel
def _classify_and_follow(ranges_m: np.ndarray, bg_m: np.ndarray, left_m: np.ndarray,
                         right_m: np.ndarray, margin_m: float, sigma_margin_m: np.ndarray,
                         alpha: float, farther: np.ndarray, learn_scans: int) -> np.ndarray:
    """Foreground mask (R,) of a learned bin, and the bin's slow update (module docstring).

    ``bg_m`` (this bin's background) and ``farther`` (scans in a row each ray
    came back farther) are updated in place; ``left_m``/``right_m`` are the
    neighbouring bins' backgrounds. NaN ranges count as no return (+inf).
    """
    fg = np.empty(ranges_m.size, dtype=np.bool_)
    for i in range(ranges_m.size):
        r = ranges_m[i]
        if math.isnan(r):
            r = math.inf
        margin = max(margin_m, sigma_margin_m[i])
        fg[i] = r < min(bg_m[i], left_m[i], right_m[i]) - margin
        d = r - bg_m[i]                                   # NaN where both are inf
        if abs(d) <= margin:
            bg_m[i] += alpha * d
        if d > margin:
            farther[i] += 1
            if farther[i] >= learn_scans:
                bg_m[i] = r
                farther[i] = 0
        else:
            farther[i] = 0
    return fg


class _Bin:
    __slots__ = ("buffer", "count", "range_m", "farther")

    def __init__(self, learn_scans: int, n_rays: int) -> None:
        self.buffer: np.ndarray | None = np.empty((learn_scans, n_rays))
        self.count = 0
        self.range_m: np.ndarray | None = None
        self.farther = np.zeros(n_rays, dtype=np.int32)


class BackgroundModel:
    """Background ranges per turret-angle bin and ray.

    Parameters
    ----------
    n_rays : int
    n_bins : int
        Turret-angle bins per revolution (1 for a fixed turret).
    learn_scans : int
        Scans per bin before the bin is used.
    alpha : float
        Slow-update gain (0..1).
    margin_m : float
        Minimum margin (m) by which a return must be in front of the background.
    """

    def __init__(self, n_rays: int, n_bins: int = 72, learn_scans: int = 20,
                 alpha: float = 0.02, margin_m: float = 0.15) -> None:
        if n_bins < 1 or learn_scans < 1 or not 0.0 <= alpha <= 1.0 or margin_m < 0.0:
            raise InputError("BackgroundModel: need n_bins >= 1, learn_scans >= 1, "
                             "0 <= alpha <= 1, margin_m >= 0")
        self.n_rays = n_rays
        self.n_bins = n_bins
        self.learn_scans = learn_scans
        self.alpha = alpha
        self.margin_m = margin_m
        self._bins: dict[int, _Bin] = {}

    def reset(self) -> None:
        """Forget everything (the UGV moved)."""
        self._bins.clear()

    def bin_of(self, phi_s_rad: float) -> int:
        return int(math.floor(phi_s_rad % math.tau / math.tau * self.n_bins)) % self.n_bins

    def ready(self, phi_s_rad: float) -> bool:
        b = self._bins.get(self.bin_of(phi_s_rad))
        return b is not None and b.range_m is not None

    def foreground(self, ranges_m: np.ndarray, phi_s_rad: float,
                   sigma_margin_m: np.ndarray) -> np.ndarray | None:
        """Mask (R,) of returns in front of the background, and learn from the scan.

        ``sigma_margin_m`` (R,) is k·σ_r per ray. Returns None while the bin is
        still learning.
        """
        ranges_m = np.asarray(ranges_m, dtype=float)
        sigma_margin_m = np.asarray(sigma_margin_m, dtype=float)
        if ranges_m.shape != (self.n_rays,) or sigma_margin_m.shape != (self.n_rays,):
            raise InputError(f"BackgroundModel.foreground: ranges_m and sigma_margin_m must "
                             f"have shape ({self.n_rays},), got {ranges_m.shape} and "
                             f"{sigma_margin_m.shape}")
        key = self.bin_of(phi_s_rad)
        b = self._bins.get(key)
        if b is None:
            b = self._bins[key] = _Bin(self.learn_scans, self.n_rays)
        if b.range_m is None:
            b.buffer[b.count] = _median3(np.where(np.isnan(ranges_m), np.inf, ranges_m))
            b.count += 1
            if b.count == self.learn_scans:
                b.range_m = b.buffer.min(axis=0)
                b.buffer = None
            return None
        # A turning turret sweeps each bin: compare with the nearest static surface of
        # the neighbouring learned bins too (a missing neighbour stands in as this bin).
        near_bins = [self._bins.get((key + k) % self.n_bins) for k in (-1, 1)]
        refs = [nb.range_m if nb is not None and nb.range_m is not None else b.range_m
                for nb in near_bins]
        return _classify_and_follow(ranges_m, b.range_m, refs[0], refs[1], self.margin_m,
                                    sigma_margin_m, self.alpha, b.farther, self.learn_scans)
