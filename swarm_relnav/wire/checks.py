"""Limits, patterns and the validation helpers shared by the message classes and the decoder."""

from __future__ import annotations

import math
import re

import numpy as np

from .errors import (
    ArrayLengthError,
    CovarianceError,
    FieldTypeError,
    FieldValueError,
    IdError,
    NonFiniteError,
)

WIRE_VERSION = 1
#: A payload longer than this is rejected before it is unpacked (bytes).
MAX_PAYLOAD_BYTES = 65536
#: Scan ray limit; with it every valid message encodes well below MAX_PAYLOAD_BYTES.
MAX_SCAN_RAYS = 16384
MAX_HEALTH_SUBSYSTEMS = 64
#: cov_n is symmetric if |C_ij - C_ji| <= COV_SYMMETRY_RTOL * max|C|.
COV_SYMMETRY_RTOL = 1e-9
#: cov_n is PSD if every principal minor of C / max|C| is >= -COV_PSD_RTOL.
COV_PSD_RTOL = 1e-9
#: q_nb must satisfy | |q| - 1 | <= QUAT_NORM_TOL.
QUAT_NORM_TOL = 1e-6
HEALTH_STATUSES = frozenset({"ok", "degraded", "failed"})
ID_PATTERN = r"[A-Za-z0-9_-]{1,32}"
KIND_PATTERN = r"[a-z0-9_]{1,16}"
UINT64_MAX = 2**64 - 1

_ID_RE = re.compile(ID_PATTERN)
_KIND_RE = re.compile(KIND_PATTERN)


_ID_FULL = _ID_RE.fullmatch
_KIND_FULL = _KIND_RE.fullmatch


def valid_id(s: object) -> bool:
    """True if ``s`` is a str matching ``[A-Za-z0-9_-]{1,32}``."""
    return type(s) is str and _ID_FULL(s) is not None


def valid_kind(s: object) -> bool:
    """True if ``s`` is a str matching ``[a-z0-9_]{1,16}``."""
    return type(s) is str and _KIND_FULL(s) is not None


def check_id(name: str, s: object) -> str:
    if type(s) is str and _ID_FULL(s) is not None:
        return s
    raise IdError(f"{name}: {s!r} does not match {ID_PATTERN}")


def check_kind(name: str, s: object) -> str:
    if type(s) is str and _KIND_FULL(s) is not None:
        return s
    raise IdError(f"{name}: {s!r} does not match {KIND_PATTERN}")


def check_uint(name: str, x: object) -> int:
    if type(x) is not int:
        if isinstance(x, bool) or not isinstance(x, (int, np.integer)):
            raise FieldTypeError(f"{name}: expected an unsigned int, got {type(x).__name__}")
        x = int(x)
    if 0 <= x <= UINT64_MAX:
        return x
    raise FieldValueError(f"{name}: {x} is outside 0..2**64-1")


def check_float(name: str, x: object) -> float:
    if type(x) is not float:
        if isinstance(x, bool) or not isinstance(x, (float, int, np.floating, np.integer)):
            raise FieldTypeError(f"{name}: expected a number, got {type(x).__name__}")
        x = float(x)
    if math.isfinite(x):
        return x
    raise NonFiniteError(f"{name}: {x} is not finite")


_F64 = np.dtype(np.float64)
_ISFINITE = math.isfinite


def floats_of(name: str, x: object, shape: tuple[int, ...]) -> list[float]:
    """Row-major Python floats of array-like ``x`` of exactly ``shape``, all finite."""
    if type(x) is not np.ndarray:
        try:
            x = np.asarray(x, dtype=_F64)
        except (TypeError, ValueError) as exc:
            raise FieldTypeError(f"{name}: not an array of numbers ({exc})") from None
    if x.shape != shape:
        raise ArrayLengthError(f"{name}: expected shape {shape}, got {x.shape}")
    if x.dtype != _F64:
        if x.dtype.kind not in "iuf":
            raise FieldTypeError(f"{name}: array of {x.dtype} is not real numbers")
        x = x.astype(_F64)
    flat = x.ravel().tolist()
    # Python floats: far cheaper than numpy ufuncs on arrays this small.
    if not all(map(_ISFINITE, flat)):
        raise NonFiniteError(f"{name}: contains NaN or infinity")
    return flat


def frozen_base(flat: list[float]) -> np.ndarray:
    """One read-only float64 array; the message's arrays are views into it (one allocation)."""
    base = np.array(flat, dtype=_F64)
    base.setflags(write=False)
    return base


def check_cov(name: str, c: list[float]) -> None:
    """Symmetric PSD test of a row-major 3x3 matrix by all its principal minors (Sylvester)."""
    c00, c01, c02, c10, c11, c12, c20, c21, c22 = c
    scale = max(max(c), -min(c))
    if max(abs(c01 - c10), abs(c02 - c20), abs(c12 - c21)) > COV_SYMMETRY_RTOL * scale:
        raise CovarianceError(f"{name}: not symmetric")
    if scale == 0.0:
        return
    # Normalised by the largest entry so the minors neither overflow nor need scaled tolerances.
    a, e, g = c00 / scale, c11 / scale, c22 / scale
    h = 0.5 / scale
    b, d, f = c01 * h + c10 * h, c02 * h + c20 * h, c12 * h + c21 * h
    minor1 = min(a, e, g)
    minor2 = min(a * e - b * b, a * g - d * d, e * g - f * f)
    det = a * (e * g - f * f) - b * (b * g - f * d) + d * (b * f - e * d)
    if min(minor1, minor2, det) < -COV_PSD_RTOL:
        raise CovarianceError(f"{name}: not positive semi-definite")
