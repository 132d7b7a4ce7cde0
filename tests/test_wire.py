"""Wire codec: exact round trips and one typed rejection per contract rule (DESIGN 5.4)."""

from __future__ import annotations

import math

import msgpack
import numpy as np
import pytest

from swarm_relnav.errors import RelnavError
from swarm_relnav.wire import (
    COV_PSD_RTOL,
    MAX_PAYLOAD_BYTES,
    MAX_SCAN_RAYS,
    ArrayLengthError,
    CovarianceError,
    DecodeError,
    FieldTypeError,
    FieldValueError,
    IdError,
    MalformedError,
    MessageTypeError,
    MissingFieldError,
    NonFiniteError,
    OversizeError,
    RelativeFix,
    Scan,
    VersionError,
    decode,
    encode,
    from_dict,
    to_dict,
)
from tests.conftest import make_fix, make_health, make_scan, make_state

MAKERS = [make_fix, make_state, make_scan, make_health]


@pytest.mark.parametrize("make", MAKERS)
def test_round_trip_is_exact(make):
    msg = make()
    back = decode(encode(msg), type(msg))
    assert back == msg
    assert encode(back) == encode(msg)
    assert from_dict(to_dict(msg)) == msg


def test_round_trip_keeps_every_float64_bit():
    x = np.array([1 / 3, -0.0, 1e-300])
    fix = make_fix(p_n=x, t=np.nextafter(1.0, 2.0))
    back = decode(encode(fix))
    assert back.p_n.tobytes() == x.tobytes()
    assert back.t == np.nextafter(1.0, 2.0)


def test_wire_dict_layout_matches_contract():
    d = msgpack.unpackb(encode(make_fix()))
    assert d["v"] == 1 and d["type"] == "fix"
    assert d["cov_n"] == [0.01, 0.0, 0.0, 0.0, 0.02, 0.0, 0.0, 0.0, 0.03]
    assert set(d) == {"v", "type", "src", "seq", "t", "kind", "target", "p_n", "cov_n", "rel_g",
                      "obs_p_n", "n_rays", "n_scans", "quality", "method"}
    assert "method" not in to_dict(make_fix(method=None))
    types = [msgpack.unpackb(encode(m()))["type"] for m in MAKERS]
    assert types == ["fix", "state", "scan", "health"]


def test_floats_are_packed_as_float64():
    raw = encode(make_fix(quality=0.5))
    assert b"\xcb" + np.float64(0.5).byteswap().tobytes() in raw


def test_cov_row_major_order():
    cov = np.array([[2.0, 0.5, 0.1], [0.5, 3.0, 0.2], [0.1, 0.2, 4.0]])
    d = msgpack.unpackb(encode(make_fix(cov_n=cov)))
    assert d["cov_n"] == cov.ravel().tolist()


def test_unknown_keys_are_ignored():
    d = to_dict(make_state())
    d["future_key"] = {"anything": [1, 2]}
    assert decode(msgpack.packb(d)) == make_state()


def test_arrays_are_read_only_copies():
    p = np.array([1.0, 2.0, 3.0])
    fix = make_fix(p_n=p)
    p[0] = 99.0
    assert fix.p_n[0] == 1.0
    with pytest.raises(ValueError):
        fix.p_n[0] = 5.0


def test_decode_error_is_a_relnav_error():
    assert issubclass(DecodeError, RelnavError)


def wire(make=make_fix, **changes) -> bytes:
    d = to_dict(make())
    for k, v in changes.items():
        if v is ...:
            del d[k]
        else:
            d[k] = v
    return msgpack.packb(d, use_bin_type=True)


@pytest.mark.parametrize(
    "data, error",
    [
        (wire(v=2), VersionError),
        (wire(v=...), MissingFieldError),
        (wire(v="1"), VersionError),
        (wire(type="pose"), MessageTypeError),
        (wire(type=...), MissingFieldError),
        (wire(src=...), MissingFieldError),
        (wire(p_n=...), MissingFieldError),
        (wire(seq=-1), FieldValueError),
        (wire(seq=1.0), FieldTypeError),
        (wire(seq=True), FieldTypeError),
        (wire(t=True), FieldTypeError),
        (wire(t="3.0"), FieldTypeError),
        (wire(t=math.nan), NonFiniteError),
        (wire(t=math.inf), NonFiniteError),
        (wire(p_n=[1.0, 2.0]), ArrayLengthError),
        (wire(p_n=[1.0, 2.0, 3.0, 4.0]), ArrayLengthError),
        (wire(p_n=[1.0, False, 3.0]), FieldTypeError),
        (wire(p_n=[1.0, math.inf, 3.0]), NonFiniteError),
        (wire(p_n={"x": 1.0}), FieldTypeError),
        (wire(cov_n=[1.0] * 8), ArrayLengthError),
        (wire(cov_n=[1.0, 0.5, "0", 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]), FieldTypeError),
        (wire(cov_n=[1.0, 0.5, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]), CovarianceError),
        (wire(cov_n=[1.0, 2.0, 0.0, 2.0, 1.0, 0.0, 0.0, 0.0, 1.0]), CovarianceError),
        (wire(cov_n=[-1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]), CovarianceError),
        (wire(src="ugv 1"), IdError),
        (wire(src=""), IdError),
        (wire(src="u" * 33), IdError),
        (wire(src=b"ugv1"), FieldTypeError),
        (wire(target="uav/1"), IdError),
        (wire(kind="Laser"), IdError),
        (wire(kind="k" * 17), IdError),
        (wire(method=5), FieldTypeError),
        (wire(method="a b"), IdError),
        (wire(quality=1.5), FieldValueError),
        (wire(n_rays=-3), FieldValueError),
        (wire(n_scans=2.0), FieldTypeError),
        (wire(make_state, q_nb=[1.0, 1.0, 0.0, 0.0]), FieldValueError),
        (wire(make_state, q_nb=[1.0, 0.0, 0.0]), ArrayLengthError),
        (wire(make_state, pos_std_m=[0.1, -0.1, 0.1]), FieldValueError),
        (wire(make_state, role="UAV"), IdError),
        (wire(make_state, aiding=...), MissingFieldError),
        (wire(make_scan, ranges_mm=b"\x01\x02\x03"), ArrayLengthError),
        (wire(make_scan, ranges_mm="abcd"), FieldTypeError),
        (wire(make_scan, ranges_mm=[1, 2]), FieldTypeError),
        (wire(make_scan, dtheta_rad=-math.inf), NonFiniteError),
        (wire(make_health, subsystems={"imu": "bad"}), FieldValueError),
        (wire(make_health, subsystems={"i mu": "ok"}), IdError),
        (wire(make_health, subsystems=["ok"]), FieldTypeError),
        (wire(make_health, subsystems={f"s{i}": "ok" for i in range(65)}), ArrayLengthError),
        (b"", MalformedError),
        (b"\xc1", MalformedError),
        (msgpack.packb([1, 2, 3]), MalformedError),
        (msgpack.packb({1: 2}), MalformedError),
        (encode(make_fix()) + b"\x00", MalformedError),
        (encode(make_fix())[:-1], MalformedError),
        (b"\x00" * (MAX_PAYLOAD_BYTES + 1), OversizeError),
    ],
)
def test_decode_rejects_with_typed_error(data, error):
    with pytest.raises(error):
        decode(data)


def test_expected_type_mismatch():
    with pytest.raises(MessageTypeError):
        decode(encode(make_state()), RelativeFix)


@pytest.mark.parametrize(
    "make, kw, error",
    [
        (make_fix, {"p_n": [1.0, 2.0]}, ArrayLengthError),
        (make_fix, {"p_n": ["a", "b", "c"]}, FieldTypeError),
        (make_fix, {"cov_n": np.ones(9)}, ArrayLengthError),
        (make_fix, {"cov_n": np.diag([1.0, np.nan, 1.0])}, NonFiniteError),
        (make_fix, {"seq": -1}, FieldValueError),
        (make_fix, {"seq": 1.5}, FieldTypeError),
        (make_fix, {"t": None}, FieldTypeError),
        (make_fix, {"target": "unknown!"}, IdError),
        (make_state, {"q_nb": [0.0, 0.0, 0.0, 0.0]}, FieldValueError),
        (make_scan, {"ranges_mm": b"\x00" * (2 * MAX_SCAN_RAYS + 2)}, ArrayLengthError),
        (make_scan, {"ranges_mm": [0, 1]}, FieldTypeError),
        (make_health, {"subsystems": {"imu": "OK"}}, FieldValueError),
    ],
)
def test_constructors_validate(make, kw, error):
    with pytest.raises(error):
        make(**kw)


def test_constructors_normalise_numbers():
    fix = make_fix(seq=np.uint32(4), t=np.float32(0.5), n_rays=np.int64(3), quality=1)
    assert type(fix.seq) is int and type(fix.t) is float and type(fix.quality) is float
    assert decode(encode(fix)) == fix


def test_unknown_target_and_psd_singular_cov_accepted():
    singular = np.outer([1.0, 2.0, 3.0], [1.0, 2.0, 3.0]) * 0.01
    fix = make_fix(target="unknown", cov_n=singular)
    assert decode(encode(fix)).target == "unknown"
    assert decode(encode(make_fix(cov_n=np.zeros((3, 3))))).cov_n.sum() == 0.0


def test_psd_tolerance_is_relative():
    cov = np.diag([1.0, 1.0, -0.5 * COV_PSD_RTOL])
    make_fix(cov_n=cov)
    with pytest.raises(CovarianceError):
        make_fix(cov_n=np.diag([1.0, 1.0, -2 * COV_PSD_RTOL]))


def test_largest_valid_messages_fit_the_payload_limit():
    big_scan = make_scan(ranges_mm=b"\xff\xff" * MAX_SCAN_RAYS)
    big_health = make_health(subsystems={f"{i:032d}": "degraded" for i in range(64)})
    assert len(encode(big_scan)) < MAX_PAYLOAD_BYTES
    assert len(encode(big_health)) < MAX_PAYLOAD_BYTES
    assert decode(encode(big_scan)) == big_scan


def test_scan_ranges_m_conversion():
    scan = Scan.from_ranges_m("ugv1", 0, 0.0, np.array([1.2344, np.nan, 99.0, 0.0001]),
                              -0.7, 0.004, 0.0)
    np.testing.assert_array_equal(np.frombuffer(scan.ranges_mm, "<u2"), [1234, 0, 65535, 1])
    r = scan.ranges_m
    assert r[0] == pytest.approx(1.234) and math.isnan(r[1]) and r[2] == pytest.approx(65.535)


def test_health_subsystems_are_immutable():
    h = make_health()
    with pytest.raises(TypeError):
        h.subsystems["imu"] = "failed"


def test_encode_rejects_non_messages():
    with pytest.raises(TypeError):
        encode({"v": 1})
