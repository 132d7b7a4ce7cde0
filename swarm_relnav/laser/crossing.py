"""From per-scan laser detections to fixes a filter can fuse as independent measurements.

A single-layer scanner sees a UAV only while the UAV cuts the scan plane.
Two things make the per-scan fixes of `swarm_relnav.laser.detect` unfit to
be fused one by one at 40 Hz as if their errors were independent:

1. Along the plane normal the scan says only that the UAV's box cuts the
   plane (``|d| <= h``, h the box's half extent along the normal): every
   scan of one crossing reports d = 0 while the truth sweeps from -h to +h.
   Fused one by one, they claim the UAV did not move across the plane. For
   a complete crossing (the UAV entered and left within a short time) the
   centre lies on the plane at mid-crossing, known to the scan period
   times the crossing speed; for a UAV that stays in the plane (tracking
   turret, flight in the plane) only ``|d| <= h`` holds, a uniform
   distribution of variance ``h^2 / 3``.
2. The rover's own position error and the centre model's error are common
   to all its fixes: they do not average out. Fused with their per-fix
   covariance, fixes at 40 Hz drive the filter's covariance far below the
   error it really has.

`CrossingAggregator` therefore merges the scans of a track into one fix
per segment (a whole crossing, or ``max_span_s`` of a longer track) at the
mean time, with the in-plane covariance of one scan (not divided by the
number of scans: their errors are largely common) and the normal variance
from (1). The common part (2) is the fix's ``bias_cov_n`` (with ``bias_tau_s``): a
part of its ``cov_n`` that the rover's fixes share, which the UAV's filter estimates
as a bias state of this rover rather than averaging it away. It holds the rover's own
position covariance, the centre model's, and the part the rover's attitude error
causes, ``[r x] cov_att [r x]^T``: that one moves a fix across the line of sight by
the range times the angle, the same along one track (a turret following the UAV, a
UAV flying in the plane) but turning with the bearing and changing sign between
crossings on opposite sides. A first-order Gauss-Markov process with a correlation
time of a few seconds (``bias_tau_s``, 5 s) covers both: common along a track, free to
change between crossings. For the position part, which is constant, it is not
conservative: crossings more than a few seconds apart see it as a fresh error, so a
filter averages it down over many crossings while it stays. Separate blocks (a
constant one for position and centre, pose states for the attitude) would be right.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from ..errors import InputError
from ..wire import RelativeFix

__all__ = ["CrossingConfig", "CrossingAggregator", "attitude_cov_n"]


@dataclass(frozen=True)
class CrossingConfig:
    """Aggregation settings (SI).

    max_span_s : a track longer than this is cut into segments of this length.
    gap_s : a track whose target was not detected for this long has ended.
    complete_max_s : a segment that ended this short is a complete crossing.
    half_extent_m : the UAV box's half extent along the plane normal (h).
    bias_tau_s : correlation time declared for the shared error, s.
    scan_period_s : time between scans.
    """

    max_span_s: float = 0.1
    gap_s: float = 0.06
    complete_max_s: float = 0.4
    half_extent_m: float = 0.35
    bias_tau_s: float = 5.0
    scan_period_s: float = 0.025

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if not (math.isfinite(v) and v > 0):
                raise InputError(f"CrossingConfig.{f.name} must be finite and > 0, got {v}")


def attitude_cov_n(r_n: np.ndarray, cov_att_n: np.ndarray) -> np.ndarray:
    """Covariance (m^2) a rover's attitude error adds to a point ``r_n`` (m) away from it.

    ``dp = phi x r`` with ``phi`` the rover's attitude error in n:
    ``cov = [r x] cov_att [r x]^T``.
    """
    x, y, z = r_n
    S = np.array([[0.0, z, -y], [-z, 0.0, x], [y, -x, 0.0]])   # phi x r = S @ phi
    return S @ cov_att_n @ S.T


class _Segment:
    __slots__ = ("fixes", "normal_n", "shared", "t_first", "t_last")

    def __init__(self, fix: RelativeFix, normal_n: np.ndarray,
                 shared: tuple[np.ndarray, float, np.ndarray]) -> None:
        self.fixes = [fix]
        self.normal_n = normal_n
        self.shared = shared
        self.t_first = self.t_last = fix.t


class CrossingAggregator:
    """Per-target segments of per-scan fixes -> one fix per segment (module docstring)."""

    def __init__(self, config: CrossingConfig | None = None) -> None:
        self.config = config or CrossingConfig()
        self._open: dict[str, _Segment] = {}

    def add(self, fix: RelativeFix, normal_n: np.ndarray, pos_cov_n: np.ndarray,
            centre_var_m2: float, att_cov_n: np.ndarray) -> list[RelativeFix]:
        """Add one scan's fix; returns the fixes of the segments it closes.

        ``normal_n`` (3,): the scan plane's normal in n; ``pos_cov_n`` (3, 3) m^2: the
        rover's own position covariance (a part of ``fix.cov_n``); ``centre_var_m2``: the
        variance per axis of the centre model's error, common to the rover's fixes;
        ``att_cov_n`` (3, 3) m^2: the part of ``fix.cov_n`` the rover's attitude error
        causes (`attitude_cov_n`).
        """
        out = []
        seg = self._open.get(fix.target)
        if seg is not None and fix.t - seg.t_first >= self.config.max_span_s - 1e-9:
            out.append(self._close(fix.target, complete=False))
            seg = None
        if seg is None:
            self._open[fix.target] = _Segment(fix, np.asarray(normal_n, float),
                                              (np.asarray(pos_cov_n, float),
                                               float(centre_var_m2),
                                               np.asarray(att_cov_n, float)))
        else:
            seg.fixes.append(fix)
            seg.t_last = fix.t
        return out

    def flush(self, t: float) -> list[RelativeFix]:
        """Close the segments whose target has not been seen for ``gap_s`` before ``t``."""
        done = [k for k, s in self._open.items() if t - s.t_last >= self.config.gap_s - 1e-9]
        return [self._close(k, complete=True) for k in sorted(done)]

    def _close(self, target: str, complete: bool) -> RelativeFix:
        cfg = self.config
        seg = self._open.pop(target)
        fx = seg.fixes
        n_scans = len(fx)
        t = float(np.mean([f.t for f in fx]))
        p = np.mean([f.p_n for f in fx], axis=0)
        pos_cov, centre_var, att_cov = seg.shared
        # The scan's own part: its chain covariance without the rover's pose terms.
        cov = np.mean([f.cov_n for f in fx], axis=0) - pos_cov - att_cov
        nrm = seg.normal_n / np.linalg.norm(seg.normal_n)
        duration = seg.t_last - seg.t_first + cfg.scan_period_s
        if complete and duration <= cfg.complete_max_s:
            # Mid-crossing time known to about one scan period: sigma = v_perp T / sqrt(6).
            v_perp = 2.0 * cfg.half_extent_m / duration
            var_n = (v_perp * cfg.scan_period_s) ** 2 / 6.0
        else:
            var_n = cfg.half_extent_m**2 / 3.0
        # Replace the normal component of the fix's own covariance (keep the in-plane
        # part); the shared part goes on top, whole.
        Pn = np.outer(nrm, nrm)
        Q = np.eye(3) - Pn
        w, V = np.linalg.eigh(0.5 * (cov + cov.T))
        cov = (V * np.maximum(w, 0.0)) @ V.T
        shared = pos_cov + att_cov + centre_var * np.eye(3)
        shared = 0.5 * (shared + shared.T)
        cov = Q @ cov @ Q + var_n * Pn + shared
        cov = 0.5 * (cov + cov.T)
        first = fx[0]
        return dataclasses.replace(
            first, t=t, p_n=p, cov_n=cov, rel_g=np.mean([f.rel_g for f in fx], axis=0),
            obs_p_n=np.mean([f.obs_p_n for f in fx], axis=0),
            n_rays=int(sum(f.n_rays for f in fx)), n_scans=n_scans,
            quality=float(np.mean([f.quality for f in fx])), bias_cov_n=shared,
            bias_tau_s=cfg.bias_tau_s)
