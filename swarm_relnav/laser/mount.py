"""Scanner on a turret on the UGV: the frame chain s → t → l → b → n (DESIGN §3).

- l (laser mount) is fixed on the UGV body b: ``C_bl``, origin at the lever
  arm ``r_l_b`` from the body origin, resolved in b.
- t (turret) is l turned by the encoder angle φs about l's z axis (the turret
  axis): ``C_lt = Rz(φs)``.
- s (scanner) is fixed on the turret: ``C_ts``. The default mount stands the
  scan plane vertical: x_s = x_t (horizontal), y_s = −z_t (up), so θ = 90°
  points up and the blind sector of the paper layout (θ around 270°) looks at
  the ground. The scanner origin lies on the turret axis at the mount origin.
- g (UGV local level) has NED axes at the UGV. Over the few kilometres a swarm
  covers, the tangent-plane n and g axes coincide to well below the sensor's
  resolution, so ``C_ng = I`` and ``C_gb = C_nb`` of the UGV.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from swarm_relnav.errors import InputError
from swarm_relnav.fix import scanner_pose
from swarm_relnav.rotation import rot_z

__all__ = ["TurretMount", "TurretMotion", "C_TS_VERTICAL"]

C_TS_VERTICAL = np.array([[1.0, 0.0, 0.0],
                          [0.0, 0.0, 1.0],
                          [0.0, -1.0, 0.0]])
"""Default ``C_ts``: columns are x_s, y_s, z_s in t (x_s = x_t, y_s = −z_t, z_s = y_t)."""
C_TS_VERTICAL.setflags(write=False)


def _rotation(name: str, value: object) -> np.ndarray:
    C = np.array(value, dtype=float)
    if C.shape != (3, 3) or not np.all(np.isfinite(C)) \
            or not np.allclose(C.T @ C, np.eye(3), atol=1e-9) or np.linalg.det(C) < 0.0:
        raise InputError(f"TurretMount.{name} must be a proper 3x3 rotation matrix")
    C.setflags(write=False)
    return C


@dataclass(frozen=True)
class TurretMount:
    """Geometry of the scanner mount on the UGV.

    Parameters
    ----------
    r_l_b : array_like, shape (3,)
        Lever arm from the UGV body origin to the mount origin, in b (m).
    C_bl : array_like, shape (3, 3)
        Mount-to-body rotation.
    C_ts : array_like, shape (3, 3)
        Scanner-to-turret rotation (default: vertical scan plane).
    """

    r_l_b: np.ndarray = field(default_factory=lambda: np.zeros(3))
    C_bl: np.ndarray = field(default_factory=lambda: np.eye(3))
    C_ts: np.ndarray = field(default_factory=lambda: C_TS_VERTICAL.copy())

    def __post_init__(self) -> None:
        r = np.array(self.r_l_b, dtype=float)
        if r.shape != (3,) or not np.all(np.isfinite(r)):
            raise InputError(f"TurretMount.r_l_b must be 3 finite numbers, got {self.r_l_b!r}")
        r.setflags(write=False)
        object.__setattr__(self, "r_l_b", r)
        object.__setattr__(self, "C_bl", _rotation("C_bl", self.C_bl))
        object.__setattr__(self, "C_ts", _rotation("C_ts", self.C_ts))

    def scanner_pose(self, p_b_n: np.ndarray, C_nb: np.ndarray,
                     phi_s_rad: float) -> tuple[np.ndarray, np.ndarray]:
        """Scanner pose in n from the UGV pose (`swarm_relnav.fix.scanner_pose` on this mount).

        Parameters
        ----------
        p_b_n : ndarray, shape (3,)
            UGV body origin in n (m).
        C_nb : ndarray, shape (3, 3)
            UGV body-to-n rotation.
        phi_s_rad : float
            Turret encoder angle (rad).

        Returns
        -------
        C_ns : ndarray, shape (3, 3)
            ``C_nb C_bl Rz(φs) C_ts``.
        p_s_n : ndarray, shape (3,)
            ``p_b_n + C_nb r_l_b`` (m).
        """
        return scanner_pose(self, p_b_n, C_nb, rot_z(phi_s_rad))


@dataclass(frozen=True)
class TurretMotion:
    """Encoder angle over time: ``φs(t) = phi0_rad + rate_rad_s · t`` (0 rate = fixed turret)."""

    phi0_rad: float = 0.0
    rate_rad_s: float = 0.0

    def __post_init__(self) -> None:
        if not (np.isfinite(self.phi0_rad) and np.isfinite(self.rate_rad_s)):
            raise InputError("TurretMotion.phi0_rad and rate_rad_s must be finite")

    def angle_at(self, t_s: float | np.ndarray) -> float | np.ndarray:
        """φs (rad) at time ``t_s`` (s), wrapped to (−π, π]."""
        phi = self.phi0_rad + self.rate_rad_s * np.asarray(t_s, dtype=float)
        return np.pi - np.mod(np.pi - phi, 2.0 * np.pi)
