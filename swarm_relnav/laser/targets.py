"""Cuboid targets: UAVs and clutter boxes (DESIGN §4, paper §2).

A cuboid is the box of edge lengths ``size_m`` centred on a point mass at
``p_n`` with its edges along the axes of its own body frame b (``C_nb``
takes b-vectors to n). It has 8 corners and 6 faces.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from swarm_relnav.errors import InputError

__all__ = ["CORNER_SIGNS", "Cuboid", "UAV_SIZE_M"]

UAV_SIZE_M = (0.6, 0.6, 0.25)
"""The paper's quadrocopter as seen in its flight test (m): length, width, height."""

# Corner signs (8, 3) and, per face, its outward axis and sign.
CORNER_SIGNS = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)],
                        dtype=float)
_FACE_AXES = ((0, 1.0), (0, -1.0), (1, 1.0), (1, -1.0), (2, 1.0), (2, -1.0))


def _proper_rotation(m: list, tol: float = 1e-6) -> bool:
    """``C^T C = I`` within ``tol`` and ``det C > 0``, on a row-major list of 9 floats."""
    c00, c01, c02, c10, c11, c12, c20, c21, c22 = m
    cols = ((c00, c10, c20), (c01, c11, c21), (c02, c12, c22))
    for i in range(3):
        for j in range(i, 3):
            x, y = cols[i], cols[j]
            dot = x[0] * y[0] + x[1] * y[1] + x[2] * y[2]
            if abs(dot - (1.0 if i == j else 0.0)) > tol:
                return False
    det = (c00 * (c11 * c22 - c12 * c21) - c01 * (c10 * c22 - c12 * c20)
           + c02 * (c10 * c21 - c11 * c20))
    return det > 0.0


def _check_row(vals: list[float], p_n, C_nb, size_m) -> float:
    """Check one packed row (its first 15 entries as Python floats); return the
    bounding-sphere radius. ``p_n``, ``C_nb``, ``size_m``: the inputs, for the messages."""
    if not all(map(math.isfinite, vals[0:3])):
        raise InputError(f"Cuboid.p_n must be 3 finite numbers, got {p_n!r}")
    if not all(map(math.isfinite, vals[3:12])):
        raise InputError("Cuboid.C_nb must be a finite 3x3 matrix")
    if not _proper_rotation(vals[3:12]):
        raise InputError("Cuboid.C_nb must be a proper rotation matrix")
    hx, hy, hz = vals[12:15]
    if not (math.isfinite(hx + hy + hz) and min(hx, hy, hz) > 0.0):
        raise InputError(f"Cuboid.size_m must be 3 positive numbers, got {size_m!r}")
    return math.sqrt(hx * hx + hy * hy + hz * hz)


@dataclass(frozen=True)
class Cuboid:
    """A box target.

    Parameters
    ----------
    p_n : array_like, shape (3,)
        Centre in n (m).
    C_nb : array_like, shape (3, 3)
        Rotation from the box's body frame to n (proper, orthonormal).
    size_m : array_like, shape (3,)
        Edge lengths along body x, y, z (m), each > 0. Default: the UAV.

    ``packed`` (16,) holds ``p_n``, ``C_nb`` row-major, the half sizes and the
    bounding-sphere radius, for the ray caster to stack many targets at once.
    """

    p_n: np.ndarray
    C_nb: np.ndarray = field(default_factory=lambda: np.eye(3))
    size_m: np.ndarray = field(default_factory=lambda: np.array(UAV_SIZE_M))
    packed: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        # Checked on Python floats of one packed row: a simulator builds thousands per second.
        p = np.asarray(self.p_n, dtype=float)
        C = np.asarray(self.C_nb, dtype=float)
        size = np.array(self.size_m, dtype=float)
        if p.shape != (3,):
            raise InputError(f"Cuboid.p_n must be 3 finite numbers, got {self.p_n!r}")
        if C.shape != (3, 3):
            raise InputError("Cuboid.C_nb must be a finite 3x3 matrix")
        if size.shape != (3,):
            raise InputError(f"Cuboid.size_m must be 3 positive numbers, got {self.size_m!r}")
        row = np.empty(16)
        row[0:3] = p
        row[3:12] = C.ravel()
        row[12:15] = 0.5 * size
        row[15] = _check_row(row.tolist(), self.p_n, self.C_nb, self.size_m)
        row.setflags(write=False)
        size.setflags(write=False)
        # Frozen: set once, here; p_n and C_nb are views into the read-only packed row.
        self.__dict__.update(p_n=row[0:3], C_nb=row[3:12].reshape(3, 3), size_m=size,
                             packed=row)

    @classmethod
    def along(cls, p_n: np.ndarray, C_nb: np.ndarray, size_m=UAV_SIZE_M) -> list[Cuboid]:
        """The same box at N poses (a moving target's truth at N instants): box i is
        ``Cuboid(p_n[i], C_nb[i], size_m)``, built in one go.

        Parameters
        ----------
        p_n : array_like, shape (N, 3)
            Centres in n (m).
        C_nb : array_like, shape (N, 3, 3)
            Rotations from the box's body frame to n.
        size_m : array_like, shape (3,)
            Edge lengths (m), shared by the N boxes.
        """
        p = np.asarray(p_n, dtype=float)
        C = np.asarray(C_nb, dtype=float)
        size = np.array(size_m, dtype=float)
        n = len(p)
        if p.shape != (n, 3) or C.shape != (n, 3, 3) or size.shape != (3,):
            raise InputError(f"Cuboid.along: shapes {p.shape}, {C.shape}, {size.shape} are not "
                             f"(N, 3), (N, 3, 3), (3,)")
        rows = np.empty((n, 16))
        rows[:, 0:3] = p
        rows[:, 3:12] = C.reshape(n, 9)
        rows[:, 12:15] = 0.5 * size
        rows[:, 15] = [_check_row(vals, p_n, C_nb, size_m) for vals in rows.tolist()]
        rows.setflags(write=False)
        size.setflags(write=False)
        boxes = []
        for row in rows:      # views of the read-only rows, as in __post_init__
            box = object.__new__(cls)
            box.__dict__.update(p_n=row[0:3], C_nb=row[3:12].reshape(3, 3), size_m=size,
                                packed=row)
            boxes.append(box)
        return boxes

    @property
    def half_m(self) -> np.ndarray:
        """Half edge lengths (m), shape (3,)."""
        return 0.5 * self.size_m

    def corners_n(self) -> np.ndarray:
        """The 8 corners in n (m), shape (8, 3)."""
        return self.p_n + (CORNER_SIGNS * self.half_m) @ self.C_nb.T

    def faces_n(self) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
        """The 6 faces as ``(centre_n, outward unit normal_n, in-plane half extents (2,))``.

        The two in-plane axes of a face are the other two body axes, in
        increasing index order.
        """
        faces = []
        for axis, sign in _FACE_AXES:
            normal_n = sign * self.C_nb[:, axis]
            others = [i for i in range(3) if i != axis]
            faces.append((self.p_n + normal_n * self.half_m[axis], normal_n,
                          self.half_m[others]))
        return faces
