"""Frame chain and covariance of a relative fix: s → t → l → b → g → n (DESIGN §3).

A point ``x_s`` measured in the scanner frame reaches n through

    x_t = C_ts x_s                      scanner mount on the turret
    x_l = Rz(φs) x_t                    turret encoder angle about l's z
    x_b = r_l_b + C_bl x_l              mount on the UGV body, lever arm r_l_b
    rel_g = C_gb x_b                    UGV attitude (g: NED axes at the UGV)
    p_n = p_b_n + C_ng rel_g            UGV position, C_ng = I (tangent plane)

First-order propagation (Groves 2013, §14.2.5 style error budget):

    ∂p/∂x_s = C_ns = C_nb C_bl Rz(φs) C_ts
    ∂p/∂φs  = C_nb C_bl Rz(φs) [e_z ×] x_t
    ∂p/∂ψ   = −[rel_g ×]      (attitude error ψ: C_nb,true = (I + [ψ×]) C_nb)
    ∂p/∂p_b = I

so ``cov_n = C_ns P_s C_ns^T + σφ² j_φ j_φ^T + [rel×] P_ψ [rel×]^T + P_pos``,
with ``P_s`` the covariance of the centre in s (range noise, ray-angle
quantisation and centre-estimate spread, `swarm_relnav.laser.centre`).

The chain runs in two compiled kernels. They multiply with Numba's ``@`` and take
the turret rotation ``C_lt = Rz(φs)`` as an argument, computed once per
`ObserverPose` by `swarm_relnav.rotation.rot_z`: a kernel calls no function of
another module (`swarm_relnav.jit`), so ``rot_z`` keeps its one implementation there.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from swarm_relnav.errors import InputError
from swarm_relnav.jit import kernel
from swarm_relnav.rotation import rot_z

__all__ = ["FixGeometry", "ObserverPose", "MountLike", "propagate_fix", "scanner_pose"]

class MountLike(Protocol):
    """What the chain needs of a scanner mount (`swarm_relnav.laser.TurretMount` fits)."""

    r_l_b: np.ndarray
    C_bl: np.ndarray
    C_ts: np.ndarray


def _cov(name: str, value: object) -> np.ndarray:
    P = np.array(value, dtype=float)
    if P.shape == (3,):
        P = np.diag(P)
    if P.shape != (3, 3) or not np.all(np.isfinite(P)) or not np.allclose(P, P.T) \
            or np.linalg.eigvalsh(P).min() < -1e-12:
        raise InputError(f"ObserverPose.{name} must be a symmetric PSD 3x3 matrix "
                         f"(or 3 variances)")
    P.setflags(write=False)
    return P


@kernel
def _scanner_pose(C_nb: np.ndarray, p_b_n: np.ndarray, C_bl: np.ndarray, r_l_b: np.ndarray,
                  C_lt: np.ndarray, C_ts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(C_ns, p_s_n)``: ``C_nb C_bl C_lt C_ts`` and ``p_b_n + C_nb r_l_b``."""
    return C_nb @ C_bl @ C_lt @ C_ts, p_b_n + C_nb @ r_l_b


def scanner_pose(mount: MountLike, p_b_n: np.ndarray, C_nb: np.ndarray,
                 C_lt: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Scanner pose in n from the UGV pose: the module docstring's chain for ``x_s = 0``.

    Parameters
    ----------
    mount : the scanner mount (``r_l_b`` m in b, ``C_bl``, ``C_ts``).
    p_b_n : (3,) UGV body origin in n (m).
    C_nb : (3, 3) UGV body-to-n rotation.
    C_lt : (3, 3) turret-to-mount rotation ``Rz(φs)`` (`swarm_relnav.rotation.rot_z`).

    Returns
    -------
    C_ns : (3, 3) ``C_nb C_bl Rz(φs) C_ts``.
    p_s_n : (3,) ``p_b_n + C_nb r_l_b`` (m).
    """
    return _scanner_pose(np.ascontiguousarray(C_nb, dtype=float),
                         np.ascontiguousarray(p_b_n, dtype=float),
                         np.asarray(mount.C_bl, dtype=float), np.asarray(mount.r_l_b, dtype=float),
                         C_lt, np.asarray(mount.C_ts, dtype=float))


@dataclass(frozen=True)
class ObserverPose:
    """UGV pose at the scan and its uncertainty.

    Parameters
    ----------
    p_b_n : (3,) UGV body origin in n (m).
    C_nb : (3, 3) UGV body-to-n rotation (= C_gb, g and n axes coincide).
    phi_s_rad : turret encoder angle (rad).
    cov_pos_n : (3, 3) or (3,) position covariance in n (m²).
    cov_att_n : (3, 3) or (3,) attitude error covariance, small angles about n axes (rad²).
    sigma_phi_rad : encoder angle standard deviation (rad).

    Derived: ``C_lt`` (3, 3), the turret-to-mount rotation ``Rz(φs)``.
    """

    p_b_n: np.ndarray
    C_nb: np.ndarray
    phi_s_rad: float = 0.0
    cov_pos_n: np.ndarray = field(default_factory=lambda: np.zeros((3, 3)))
    cov_att_n: np.ndarray = field(default_factory=lambda: np.zeros((3, 3)))
    sigma_phi_rad: float = 0.0
    C_lt: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        p = np.array(self.p_b_n, dtype=float)
        C = np.array(self.C_nb, dtype=float)
        if p.shape != (3,) or not np.all(np.isfinite(p)):
            raise InputError(f"ObserverPose.p_b_n must be 3 finite numbers, got {self.p_b_n!r}")
        if C.shape != (3, 3) or not np.allclose(C.T @ C, np.eye(3), atol=1e-6):
            raise InputError("ObserverPose.C_nb must be a 3x3 rotation matrix")
        if not (np.isfinite(self.phi_s_rad) and np.isfinite(self.sigma_phi_rad)
                and self.sigma_phi_rad >= 0.0):
            raise InputError("ObserverPose.phi_s_rad must be finite and sigma_phi_rad >= 0")
        for name, arr in (("p_b_n", p), ("C_nb", C)):
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)
        object.__setattr__(self, "cov_pos_n", _cov("cov_pos_n", self.cov_pos_n))
        object.__setattr__(self, "cov_att_n", _cov("cov_att_n", self.cov_att_n))
        C_lt = rot_z(float(self.phi_s_rad))
        C_lt.setflags(write=False)
        object.__setattr__(self, "C_lt", C_lt)

    def scanner_pose(self, mount: MountLike) -> tuple[np.ndarray, np.ndarray]:
        """``(C_ns, p_s_n)`` on ``mount``: ``C_nb C_bl Rz(φs) C_ts`` and ``p_b_n + C_nb r_l_b``."""
        return scanner_pose(mount, self.p_b_n, self.C_nb, self.C_lt)


@dataclass(frozen=True)
class FixGeometry:
    """A point carried through the chain: ``p_n`` (3,), ``cov_n`` (3, 3) m²,
    ``rel_g`` (3,) from the UGV body origin in g, ``obs_p_n`` (3,) the UGV position."""

    p_n: np.ndarray
    cov_n: np.ndarray
    rel_g: np.ndarray
    obs_p_n: np.ndarray


@kernel
def _chain(x_s: np.ndarray, cov_x_s: np.ndarray, C_ts: np.ndarray, C_bl: np.ndarray,
           r_l_b: np.ndarray, C_nb: np.ndarray, C_lt: np.ndarray, sigma_phi_rad: float,
           cov_att_n: np.ndarray, cov_pos_n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``rel_g`` (3,) and ``cov_n`` (3, 3) of the chain in the module docstring."""
    x_t = C_ts @ x_s
    C_nl = C_nb @ C_bl
    rel_g = C_nb @ r_l_b + C_nl @ (C_lt @ x_t)
    C_ns = C_nl @ C_lt @ C_ts
    j_phi = C_nl @ (C_lt @ np.array([-x_t[1], x_t[0], 0.0]))        # e_z × x_t
    S = np.array([[0.0, -rel_g[2], rel_g[1]], [rel_g[2], 0.0, -rel_g[0]],
                  [-rel_g[1], rel_g[0], 0.0]])                        # [rel_g ×]
    cov = (C_ns @ cov_x_s @ C_ns.T + sigma_phi_rad**2 * np.outer(j_phi, j_phi)
           + S @ cov_att_n @ S.T + cov_pos_n)
    return rel_g, 0.5 * (cov + cov.T)


def propagate_fix(x_s: np.ndarray, cov_x_s: np.ndarray, mount: MountLike,
                  pose: ObserverPose) -> FixGeometry:
    """Carry the centre estimate ``x_s`` (3,) with covariance ``cov_x_s`` (3, 3) to n.

    See the module docstring for the chain and its Jacobians.
    """
    rel_g, cov = _chain(np.asarray(x_s, dtype=float), np.asarray(cov_x_s, dtype=float),
                        np.asarray(mount.C_ts, dtype=float), np.asarray(mount.C_bl, dtype=float),
                        np.asarray(mount.r_l_b, dtype=float), pose.C_nb,
                        pose.C_lt, float(pose.sigma_phi_rad), pose.cov_att_n,
                        pose.cov_pos_n)
    return FixGeometry(pose.p_b_n + rel_g, cov, rel_g, pose.p_b_n.copy())
