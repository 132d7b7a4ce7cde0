"""msgpack encoding and strict decoding of the wire messages."""

from __future__ import annotations

import math
from collections.abc import Mapping
from itertools import chain
from operator import itemgetter

import msgpack

from .checks import MAX_PAYLOAD_BYTES, WIRE_VERSION
from .errors import (
    ArrayLengthError,
    FieldTypeError,
    MalformedError,
    MessageTypeError,
    MissingFieldError,
    NonFiniteError,
    OversizeError,
    VersionError,
)
from .messages import Health, Message, NavState, RelativeFix, Scan, new_fix, new_state

__all__ = ["to_dict", "encode", "decode", "from_dict"]


def to_dict(msg: Message) -> dict:
    """The wire map of ``msg``: plain str/int/float/bytes/list/dict values, ready for msgpack."""
    if type(msg) is RelativeFix:
        d = {"v": 1, "type": "fix", "src": msg.src, "seq": msg.seq, "t": msg.t,
             "kind": msg.kind, "target": msg.target, "p_n": msg.p_n.tolist(),
             "cov_n": msg.cov_n.ravel().tolist(), "rel_g": msg.rel_g.tolist(),
             "obs_p_n": msg.obs_p_n.tolist(), "n_rays": msg.n_rays,
             "n_scans": msg.n_scans, "quality": msg.quality}
        if msg.method is not None:
            d["method"] = msg.method
        if msg.bias_cov_n is not None:
            d["bias_cov_n"] = msg.bias_cov_n.ravel().tolist()
            d["bias_tau_s"] = msg.bias_tau_s
        return d
    if type(msg) is NavState:
        return {"v": 1, "type": "state", "src": msg.src, "seq": msg.seq, "t": msg.t,
                "role": msg.role, "p_n": msg.p_n.tolist(), "v_n": msg.v_n.tolist(),
                "q_nb": msg.q_nb.tolist(), "pos_std_m": msg.pos_std_m.tolist(),
                "aiding": msg.aiding}
    if type(msg) is Scan:
        return {"v": 1, "type": "scan", "src": msg.src, "seq": msg.seq, "t": msg.t,
                "ranges_mm": msg.ranges_mm, "theta1_rad": msg.theta1_rad,
                "dtheta_rad": msg.dtheta_rad, "phi_s_rad": msg.phi_s_rad}
    if type(msg) is Health:
        return {"v": 1, "type": "health", "src": msg.src, "seq": msg.seq, "t": msg.t,
                "subsystems": dict(msg.subsystems)}
    raise TypeError(f"msg: not a wire message: {type(msg).__name__}")


def encode(msg: Message) -> bytes:
    """msgpack bytes of ``msg`` (float64 floats, bin for bytes, str for text)."""
    return msgpack.packb(to_dict(msg), use_bin_type=True)


def _get(d: dict, key: str):
    try:
        return d[key]
    except KeyError:
        raise MissingFieldError(f"missing field {key!r}") from None


def _float(d: dict, key: str) -> float:
    """A float64 field; a msgpack integer is taken as its float value (encoders such as
    JavaScript's write integral doubles like ``0.0`` as integers), a bool never is."""
    x = _get(d, key)
    if type(x) is float:
        return x
    if type(x) is int:
        return float(x)
    raise FieldTypeError(f"{key}: expected a float64, got {type(x).__name__}")


def _int(d: dict, key: str) -> int:
    x = _get(d, key)
    if type(x) is not int:
        raise FieldTypeError(f"{key}: expected an int, got {type(x).__name__}")
    return x


def _str(d: dict, key: str) -> str:
    x = _get(d, key)
    if type(x) is not str:
        raise FieldTypeError(f"{key}: expected a str, got {type(x).__name__}")
    return x


_FLOAT_ONLY = {float}
_NUMBER_TYPES = frozenset((float, int))


def _floats(d: dict, key: str, n: int) -> list:
    """An array of ``n`` finite float64; integer elements become floats (see `_float`)."""
    x = _get(d, key)
    if type(x) is not list:
        raise FieldTypeError(f"{key}: expected an array, got {type(x).__name__}")
    if len(x) != n:
        raise ArrayLengthError(f"{key}: expected {n} elements, got {len(x)}")
    types = set(map(type, x))
    if types != _FLOAT_ONLY:
        if not types <= _NUMBER_TYPES:
            raise FieldTypeError(f"{key}: elements must be numbers (float64 or integer)")
        x = list(map(float, x))
    if not all(map(math.isfinite, x)):
        raise NonFiniteError(f"{key}: contains NaN or infinity")
    return x


_FIX_WIRE = (("src", str, 0), ("seq", int, 0), ("t", float, 0), ("kind", str, 0),
             ("target", str, 0), ("p_n", list, 3), ("cov_n", list, 9), ("rel_g", list, 3),
             ("obs_p_n", list, 3), ("n_rays", int, 0), ("n_scans", int, 0),
             ("quality", float, 0))
_STATE_WIRE = (("src", str, 0), ("seq", int, 0), ("t", float, 0), ("role", str, 0),
               ("p_n", list, 3), ("v_n", list, 3), ("q_nb", list, 4), ("pos_std_m", list, 3),
               ("aiding", str, 0))
_CHECK = {str: _str, int: _int, float: _float}


def _wire_fields(d: dict, spec: tuple, keys: tuple, types: tuple, arrays, lengths: tuple) -> list:
    """Values of ``spec``'s keys in order, each of its exact wire type; arrays of n finite
    float64. Valid maps (the common case) pass in a few C-level passes over all fields;
    otherwise the per-field checkers run to raise the error that names the field."""
    try:
        vals = list(map(d.__getitem__, keys))
    except KeyError:
        vals = None
    if vals is not None and tuple(map(type, vals)) == types:
        arrs = arrays(vals)
        if tuple(map(len, arrs)) == lengths:
            flat = list(chain.from_iterable(arrs))
            if set(map(type, flat)) == _FLOAT_ONLY and all(map(math.isfinite, flat)):
                return vals
    return [_floats(d, k, n) if n else _CHECK[t](d, k) for k, t, n in spec]


def _compile(spec: tuple) -> tuple:
    index = [i for i, (_, _, n) in enumerate(spec) if n]
    return (spec, tuple(k for k, _, _ in spec), tuple(t for _, t, _ in spec),
            itemgetter(*index), tuple(spec[i][2] for i in index))


_FIX_FAST = _compile(_FIX_WIRE)
_STATE_FAST = _compile(_STATE_WIRE)


def _fix(d: dict) -> RelativeFix:
    method = d.get("method")
    if method is not None and type(method) is not str:
        raise FieldTypeError(f"method: expected a str, got {type(method).__name__}")
    if "bias_cov_n" in d or "bias_tau_s" in d:
        bias = _floats(d, "bias_cov_n", 9) if "bias_cov_n" in d else None
        tau = _float(d, "bias_tau_s") if "bias_tau_s" in d else None
        return new_fix(*_wire_fields(d, *_FIX_FAST), method, bias, tau)
    return new_fix(*_wire_fields(d, *_FIX_FAST), method)


def _state(d: dict) -> NavState:
    return new_state(*_wire_fields(d, *_STATE_FAST))


def _scan(d: dict) -> Scan:
    r = _get(d, "ranges_mm")
    if type(r) is not bytes:
        raise FieldTypeError(f"ranges_mm: expected bin, got {type(r).__name__}")
    return Scan(_str(d, "src"), _int(d, "seq"), _float(d, "t"), r, _float(d, "theta1_rad"),
                _float(d, "dtheta_rad"), _float(d, "phi_s_rad"))


def _health(d: dict) -> Health:
    sub = _get(d, "subsystems")
    if type(sub) is not dict:
        raise FieldTypeError(f"subsystems: expected a map, got {type(sub).__name__}")
    return Health(_str(d, "src"), _int(d, "seq"), _float(d, "t"), sub)


_FROM_DICT = {"fix": _fix, "state": _state, "scan": _scan, "health": _health}


def from_dict(d: Mapping) -> Message:
    """The message of a wire map (as produced by `to_dict` or unpacked from msgpack).

    Raises
    ------
    DecodeError
        A typed subclass naming the offending field.
    """
    if not isinstance(d, dict):
        raise MalformedError(f"message: expected a map, got {type(d).__name__}")
    v = _get(d, "v")
    if type(v) is not int or v != WIRE_VERSION:
        raise VersionError(f"v: {v!r} is not wire version {WIRE_VERSION}")
    kind = _get(d, "type")
    build = _FROM_DICT.get(kind) if type(kind) is str else None
    if build is None:
        raise MessageTypeError(f"type: {kind!r} is not fix|state|scan|health")
    return build(d)


def decode(data: bytes, expected: type | None = None) -> Message:
    """Decode and validate one payload.

    Parameters
    ----------
    data : msgpack bytes (bytes, bytearray or memoryview), at most MAX_PAYLOAD_BYTES.
    expected : message class the caller requires, or None for any.

    Raises
    ------
    DecodeError
        A typed subclass; no other exception for any input bytes.
    """
    if len(data) > MAX_PAYLOAD_BYTES:
        raise OversizeError(f"payload: {len(data)} bytes exceeds {MAX_PAYLOAD_BYTES}")
    try:
        d = msgpack.unpackb(data, raw=False, strict_map_key=True, use_list=True)
    except (ValueError, TypeError, msgpack.UnpackException) as exc:
        raise MalformedError(f"payload: not msgpack ({exc.__class__.__name__}: {exc})") from None
    msg = from_dict(d)
    if expected is not None and type(msg) is not expected:
        raise MessageTypeError(f"type: expected {expected.__name__}, got {type(msg).__name__}")
    return msg
