"""Reset on continuous rejection: when a source's rejected fixes move the filter to them.

PX4 EKF2 resets its position to an aiding source whose innovations have failed
the gate for a while (``EKF2_*_GATE``, reset after a timeout): the filter, not
the source, is then taken to be wrong. The decision lives here; the filter
only offers the operations (`InsEkf.fuse_position`, `InsEkf.reset_position`).
`ResetOnRejection` keeps the rejection streak of one source, by fix time.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from swarm_relnav.ekf import FusionResult, InsEkf
from swarm_relnav.errors import ConfigError

__all__ = ["ResetConfig", "ResetOnRejection"]


@dataclass(frozen=True)
class ResetConfig:
    """When a source's continuous rejection resets the position, and how wide.

    Attributes
    ----------
    after_s : its fixes have all been rejected for this long (fix time, s; PX4: 1 s),
    min_rejects : and at least this many in a row.
    vel_std_floor_m_s : lower bound of the velocity standard deviation after the reset,
        m/s; the innovation over the coasting time (at least 1 s) when larger.
    """

    after_s: float = 1.0
    min_rejects: int = 3
    vel_std_floor_m_s: float = 1.0

    def __post_init__(self) -> None:
        for name in ("after_s", "vel_std_floor_m_s"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not (
                    math.isfinite(v) and v > 0):
                raise ConfigError(f"ResetConfig.{name} must be finite and > 0, got {v!r}")
        if isinstance(self.min_rejects, bool) or not isinstance(self.min_rejects, int) \
                or self.min_rejects < 1:
            raise ConfigError(f"ResetConfig.min_rejects must be an int >= 1, "
                              f"got {self.min_rejects!r}")


class ResetOnRejection:
    """Fuses the position fixes of one source and resets the filter to them after
    `ResetConfig` worth of continuous rejection.

    Parameters
    ----------
    ekf : the `InsEkf` it fuses into.
    config : `ResetConfig` (default: 1 s and 3 fixes, velocity std at least 1 m/s).

    Examples
    --------
    >>> src = ResetOnRejection(ekf)                      # doctest: +SKIP
    >>> res = src.fuse(t, p_n, cov_n)                    # doctest: +SKIP
    >>> res.accepted, res.reset                          # doctest: +SKIP
    """

    __slots__ = ("ekf", "config", "_first_t", "_count", "_last_fused_t")

    def __init__(self, ekf: InsEkf, config: ResetConfig | None = None) -> None:
        self.ekf = ekf
        self.config = config or ResetConfig()
        self._first_t: float | None = None      # fix time of the streak's first rejection
        self._count = 0                         # rejections in the streak
        self._last_fused_t: float | None = None

    def fuse(self, t: float, p_n, cov_n, lever_arm_b=None, allow_reset: bool = True,
             bias: str | None = None, reset_cov_n=None) -> FusionResult:
        """`InsEkf.fuse_position`; a rejected fix that ends a long enough streak resets the
        position to it when ``allow_reset`` (the result then has ``reset`` set). ``bias``:
        the fix's source-bias block (`InsEkf.fuse_position`); the caller restarts it after
        a reset. ``reset_cov_n``: the position covariance a reset sets (default ``cov_n``;
        a fix fused with a bias block resets with its whole covariance).

        Rejections count towards the streak whether or not a reset is allowed;
        fixes outside the filter's history and singular ones do not.
        """
        res = self.ekf.fuse_position(t, p_n, cov_n, lever_arm_b, bias)
        if res.reason in ("too_old", "future", "singular"):
            return res
        t = float(t)
        if res.accepted:
            self._first_t, self._count, self._last_fused_t = None, 0, t
            return res
        if self._first_t is None:
            self._first_t = t
        self._count += 1
        cfg = self.config
        if not (allow_reset and self._count >= cfg.min_rejects
                and t - self._first_t >= cfg.after_s):
            return res
        coast_s = t - (self._last_fused_t if self._last_fused_t is not None else self._first_t)
        vel_std = max(cfg.vel_std_floor_m_s,
                      float(np.linalg.norm(res.innovation)) / max(coast_s, 1.0))
        if not self.ekf.reset_position(t, p_n, cov_n if reset_cov_n is None else reset_cov_n,
                                       lever_arm_b, vel_std_m_s=vel_std):
            return res
        self._first_t, self._count, self._last_fused_t = None, 0, t
        return dataclasses.replace(res, reset=True)
