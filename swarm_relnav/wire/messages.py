"""The four wire message classes (DESIGN.md section 5.4); constructors validate."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, fields
from math import isfinite
from types import MappingProxyType

import numpy as np

from .checks import (
    HEALTH_STATUSES,
    MAX_HEALTH_SUBSYSTEMS,
    MAX_SCAN_RAYS,
    QUAT_NORM_TOL,
    UINT64_MAX,
    check_cov,
    check_float,
    check_id,
    check_kind,
    check_uint,
    floats_of,
    frozen_base,
)
from .errors import ArrayLengthError, CovarianceError, FieldTypeError, FieldValueError

__all__ = ["RelativeFix", "NavState", "Scan", "Health", "Message", "new_fix", "new_state"]


def _frozen_array_eq(self, other) -> bool:
    if type(other) is not type(self):
        return NotImplemented
    for f in fields(self):
        x, y = getattr(self, f.name), getattr(other, f.name)
        if isinstance(x, np.ndarray):
            if not np.array_equal(x, y):
                return False
        elif x != y:
            return False
    return True


@dataclass(frozen=True, eq=False)
class RelativeFix:
    """A position fix of ``target`` in the shared n frame, from any positioning subsystem.

    Attributes
    ----------
    src : sender id (the UGV, anchor set or other subsystem instance).
    seq : per sender and key sequence number, uint64.
    t : swarm time of the fix, s.
    kind : subsystem kind as in the key (``"laser"``, ``"radio"``, ...).
    target : associated UAV id, or ``"unknown"``.
    p_n : (3,) fix position in n (NED), m.
    cov_n : (3, 3) covariance of p_n, m², symmetric PSD.
    rel_g : (3,) fix relative to the observer in the observer's local level g (NED), m.
    obs_p_n : (3,) observer position in n, m.
    n_rays : number of scan rays (or ranges) that produced the fix.
    n_scans : number of scans (or epochs) combined.
    quality : 0..1, subsystem's own confidence.
    method : optional estimator name (``"centroid"``, ``"model"``, ...), an id.
    bias_cov_n : optional (3, 3) covariance, m², of the part of the error that every fix of
        this sender shares (an anchor survey error, a rover's own position error); a part of
        ``cov_n`` (``cov_n - bias_cov_n`` PSD). None: the fix's error is independent of the
        sender's other fixes.
    bias_tau_s : correlation time of that shared part, s (first-order Gauss-Markov); given
        exactly when ``bias_cov_n`` is.
    """

    src: str
    seq: int
    t: float
    kind: str
    target: str
    p_n: np.ndarray
    cov_n: np.ndarray
    rel_g: np.ndarray
    obs_p_n: np.ndarray
    n_rays: int
    n_scans: int
    quality: float
    method: str | None = None
    bias_cov_n: np.ndarray | None = None
    bias_tau_s: float | None = None

    def __post_init__(self) -> None:
        bias = None if self.bias_cov_n is None else floats_of("bias_cov_n", self.bias_cov_n,
                                                              (3, 3))
        _set_fix(self, self.src, self.seq, self.t, self.kind, self.target,
                 floats_of("p_n", self.p_n, (3,)), floats_of("cov_n", self.cov_n, (3, 3)),
                 floats_of("rel_g", self.rel_g, (3,)), floats_of("obs_p_n", self.obs_p_n, (3,)),
                 self.n_rays, self.n_scans, self.quality, self.method, bias, self.bias_tau_s)

    __eq__ = _frozen_array_eq
    __hash__ = None


def _shared_part(cov: list, bias: list | None, tau) -> tuple[np.ndarray | None, float | None]:
    """The checked ``(bias_cov_n, bias_tau_s)`` of a fix with covariance ``cov``."""
    if bias is None:
        if tau is not None:
            raise FieldValueError("bias_tau_s: given without bias_cov_n")
        return None, None
    if tau is None:
        raise FieldValueError("bias_cov_n: given without bias_tau_s")
    tau = check_float("bias_tau_s", tau)
    if not tau > 0.0:
        raise FieldValueError(f"bias_tau_s: {tau} must be > 0")
    check_cov("bias_cov_n", bias)
    try:
        check_cov("cov_n - bias_cov_n", [c - b for c, b in zip(cov, bias, strict=True)])
    except CovarianceError:
        raise FieldValueError("bias_cov_n: exceeds cov_n (cov_n - bias_cov_n is not PSD; "
                              "the shared part is a part of cov_n)") from None
    arr = np.array(bias, dtype=np.float64).reshape(3, 3)
    arr.setflags(write=False)
    return arr, tau


def _set_fix(obj: RelativeFix, src, seq, t, kind, target, p: list, cov: list, rel: list,
             obs: list, n_rays, n_scans, quality, method, bias: list | None = None,
             tau=None) -> None:
    """Validate and set every field; arrays come as finite row-major Python floats.

    Shared by the constructor and the decoder, so both accept exactly the same messages.
    """
    if not (type(seq) is int and type(n_rays) is int and type(n_scans) is int
            and 0 <= seq <= UINT64_MAX and 0 <= n_rays <= UINT64_MAX
            and 0 <= n_scans <= UINT64_MAX):
        seq = check_uint("seq", seq)
        n_rays = check_uint("n_rays", n_rays)
        n_scans = check_uint("n_scans", n_scans)
    if not (type(t) is float and type(quality) is float and isfinite(t)
            and isfinite(quality)):
        t = check_float("t", t)
        quality = check_float("quality", quality)
    if not 0.0 <= quality <= 1.0:
        raise FieldValueError(f"quality: {quality} is outside 0..1")
    check_cov("cov_n", cov)
    base = frozen_base(p + cov + rel + obs)
    # Frozen: the fields are written once, here, straight into the instance dict.
    obj.__dict__.update(
        src=check_id("src", src), seq=seq, t=t, kind=check_kind("kind", kind),
        target=check_id("target", target), p_n=base[0:3], cov_n=base[3:12].reshape(3, 3),
        rel_g=base[12:15], obs_p_n=base[15:18], n_rays=n_rays, n_scans=n_scans,
        quality=quality, method=None if method is None else check_id("method", method))
    if bias is not None or tau is not None:
        obj.__dict__["bias_cov_n"], obj.__dict__["bias_tau_s"] = _shared_part(cov, bias, tau)
    else:
        obj.__dict__.update(bias_cov_n=None, bias_tau_s=None)


@dataclass(frozen=True, eq=False)
class NavState:
    """An agent's navigation state, published at >= 10 Hz.

    Attributes
    ----------
    src, seq, t : as in RelativeFix.
    role : agent role (``"uav"``, ``"ugv"``, ``"beacon"``), a kind.
    p_n : (3,) position in n (NED), m.
    v_n : (3,) velocity in n, m/s.
    q_nb : (4,) attitude quaternion [w, x, y, z] taking b to n, unit norm.
    pos_std_m : (3,) one-sigma position uncertainty per n axis, m, >= 0.
    aiding : kind of the aiding source in use, or ``"none"``.
    """

    src: str
    seq: int
    t: float
    role: str
    p_n: np.ndarray
    v_n: np.ndarray
    q_nb: np.ndarray
    pos_std_m: np.ndarray
    aiding: str

    def __post_init__(self) -> None:
        _set_state(self, self.src, self.seq, self.t, self.role,
                   floats_of("p_n", self.p_n, (3,)), floats_of("v_n", self.v_n, (3,)),
                   floats_of("q_nb", self.q_nb, (4,)),
                   floats_of("pos_std_m", self.pos_std_m, (3,)), self.aiding)

    __eq__ = _frozen_array_eq
    __hash__ = None


def _set_state(obj: NavState, src, seq, t, role, p: list, v: list, q: list, std: list,
               aiding) -> None:
    """Validate and set every field (see `_set_fix`)."""
    norm = math.hypot(*q)
    if abs(norm - 1.0) > QUAT_NORM_TOL:
        raise FieldValueError(f"q_nb: norm {norm} is not 1")
    if min(std) < 0.0:
        raise FieldValueError("pos_std_m: negative standard deviation")
    base = frozen_base(p + v + q + std)
    obj.__dict__.update(
        src=check_id("src", src), seq=check_uint("seq", seq), t=check_float("t", t),
        role=check_kind("role", role), p_n=base[0:3], v_n=base[3:6], q_nb=base[6:10],
        pos_std_m=base[10:13], aiding=check_kind("aiding", aiding))


@dataclass(frozen=True)
class Scan:
    """One laser scan as raw ranges, for logging, replay and plots.

    Attributes
    ----------
    src, seq, t : as in RelativeFix (t = scan start).
    ranges_mm : little-endian uint16 per ray, mm, 0 = no return; even length.
    theta1_rad : angle of ray 0 in the scan plane (paper Eq. 1), rad.
    dtheta_rad : angular step between rays, rad.
    phi_s_rad : turret encoder angle phi_s during the scan, rad.
    """

    src: str
    seq: int
    t: float
    ranges_mm: bytes
    theta1_rad: float
    dtheta_rad: float
    phi_s_rad: float

    def __post_init__(self) -> None:
        s = object.__setattr__
        check_id("src", self.src)
        s(self, "seq", check_uint("seq", self.seq))
        s(self, "t", check_float("t", self.t))
        if not isinstance(self.ranges_mm, (bytes, bytearray, memoryview)):
            raise FieldTypeError(f"ranges_mm: expected bytes, got {type(self.ranges_mm).__name__}")
        r = bytes(self.ranges_mm)
        if len(r) % 2 or len(r) > 2 * MAX_SCAN_RAYS:
            raise ArrayLengthError(f"ranges_mm: {len(r)} bytes is odd or over {MAX_SCAN_RAYS} rays")
        s(self, "ranges_mm", r)
        for name in ("theta1_rad", "dtheta_rad", "phi_s_rad"):
            s(self, name, check_float(name, getattr(self, name)))

    @classmethod
    def from_ranges_m(cls, src: str, seq: int, t: float, ranges_m: np.ndarray,
                      theta1_rad: float, dtheta_rad: float, phi_s_rad: float) -> Scan:
        """Build from ranges in m, NaN = no return; rounds to mm, saturates at 65.535 m."""
        r = np.asarray(ranges_m, dtype=np.float64)
        mm = np.where(np.isfinite(r), np.clip(np.rint(r * 1e3), 1, 65535), 0)
        return cls(src, seq, t, mm.astype("<u2").tobytes(), theta1_rad, dtheta_rad, phi_s_rad)

    @property
    def ranges_m(self) -> np.ndarray:
        """(n_rays,) ranges in m, NaN where the ray had no return."""
        mm = np.frombuffer(self.ranges_mm, dtype="<u2").astype(np.float64)
        return np.where(mm > 0, mm * 1e-3, np.nan)


@dataclass(frozen=True)
class Health:
    """Per-subsystem health of an agent, published at 1 Hz and on change.

    Attributes
    ----------
    src, seq, t : as in RelativeFix.
    subsystems : read-only mapping subsystem name (an id) -> ``"ok"|"degraded"|"failed"``.
    """

    src: str
    seq: int
    t: float
    subsystems: Mapping[str, str]

    def __post_init__(self) -> None:
        s = object.__setattr__
        check_id("src", self.src)
        s(self, "seq", check_uint("seq", self.seq))
        s(self, "t", check_float("t", self.t))
        if not isinstance(self.subsystems, Mapping):
            raise FieldTypeError("subsystems: expected a map")
        if len(self.subsystems) > MAX_HEALTH_SUBSYSTEMS:
            raise ArrayLengthError(f"subsystems: more than {MAX_HEALTH_SUBSYSTEMS} entries")
        for name, status in self.subsystems.items():
            check_id("subsystems name", name)
            if type(status) is not str or status not in HEALTH_STATUSES:
                raise FieldValueError(f"subsystems[{name!r}]: {status!r} is not ok|degraded|failed")
        s(self, "subsystems", MappingProxyType(dict(self.subsystems)))

    __hash__ = None


Message = RelativeFix | NavState | Scan | Health


def new_fix(*fields) -> RelativeFix:
    """Decoder's constructor: fields in declaration order, arrays as finite flat float lists."""
    obj = object.__new__(RelativeFix)
    _set_fix(obj, *fields)
    return obj


def new_state(*fields) -> NavState:
    """Decoder's constructor for NavState (see `new_fix`)."""
    obj = object.__new__(NavState)
    _set_state(obj, *fields)
    return obj
