"""Property tests: any input to the decoder gives a message or a DecodeError, quickly."""

from __future__ import annotations

import dataclasses

import msgpack
import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from swarm_relnav.wire import (
    DecodeError,
    Health,
    NavState,
    RelativeFix,
    Scan,
    decode,
    encode,
    from_dict,
    to_dict,
)
from tests.conftest import make_fix, make_health, make_scan, make_state

FUZZ = settings(max_examples=300)
VALID = [make_fix(), make_fix(method=None, target="unknown"), make_state(), make_scan(),
         make_health()]
TYPES = [None, RelativeFix, NavState, Scan, Health]

wire_values = st.recursive(
    st.none() | st.booleans() | st.integers(-(2**63), 2**64 - 1)
    | st.floats(allow_nan=True, allow_infinity=True) | st.text(max_size=40)
    | st.binary(max_size=40),
    lambda inner: st.lists(inner, max_size=10)
    | st.dictionaries(st.text(max_size=10), inner, max_size=6),
    max_leaves=20,
)


def try_decode(data: bytes, expected: type | None) -> None:
    try:
        msg = decode(data, expected)
    except DecodeError:
        return
    # Whatever decodes must be a valid message that re-encodes to an equal message, and
    # that the constructor (the other validation entry) accepts unchanged.
    assert decode(encode(msg)) == msg
    assert type(msg)(**{f.name: getattr(msg, f.name) for f in dataclasses.fields(msg)}) == msg


@FUZZ
@given(st.binary(max_size=400), st.sampled_from(TYPES))
def test_random_bytes(data, expected):
    try_decode(data, expected)


@FUZZ
@given(st.sampled_from(VALID), st.data())
def test_bit_flips_and_truncation(msg, data):
    raw = bytearray(encode(msg))
    for _ in range(data.draw(st.integers(1, 4))):
        i = data.draw(st.integers(0, len(raw) - 1))
        raw[i] ^= 1 << data.draw(st.integers(0, 7))
    cut = data.draw(st.integers(0, len(raw)))
    try_decode(bytes(raw[:cut]) if data.draw(st.booleans()) else bytes(raw), None)


@FUZZ
@given(st.sampled_from(VALID), st.data())
def test_mutated_fields(msg, data):
    d = to_dict(msg)
    for _ in range(data.draw(st.integers(1, 3))):
        key = data.draw(st.sampled_from(sorted(d)))
        if data.draw(st.booleans()):
            d[key] = data.draw(wire_values)
        else:
            del d[key]
        if not d:
            break
    try_decode(msgpack.packb(d, use_bin_type=True), data.draw(st.sampled_from(TYPES)))


@FUZZ
@given(st.sampled_from(VALID), st.data())
def test_mutated_array_elements(msg, data):
    d = to_dict(msg)
    arrays = [k for k, v in d.items() if isinstance(v, list)]
    if not arrays:
        return
    key = data.draw(st.sampled_from(arrays))
    i = data.draw(st.integers(0, len(d[key]) - 1))
    d[key][i] = data.draw(wire_values | st.floats(-1e308, 1e308))
    try_decode(msgpack.packb(d, use_bin_type=True), None)


@FUZZ
@given(wire_values)
def test_arbitrary_structures(value):
    try_decode(msgpack.packb(value, use_bin_type=True), None)
    try:
        from_dict(value)
    except DecodeError:
        pass


@settings(max_examples=100)
@given(st.lists(st.floats(-1e6, 1e6), min_size=9, max_size=9))
def test_random_covariances_accept_only_psd(values):
    cov = np.array(values).reshape(3, 3)
    cov = cov @ cov.T if values[0] > 0 else cov
    try:
        fix = make_fix(cov_n=cov)
    except DecodeError:
        eig = np.linalg.eigvalsh(0.5 * (cov + cov.T))
        asym = np.abs(cov - cov.T).max()
        assert asym > 0 or eig.min() < 0
        return
    eig = np.linalg.eigvalsh(fix.cov_n)
    assert eig.min() >= -1e-6 * max(1.0, np.abs(eig).max())


edge_floats = st.floats(allow_nan=True, allow_infinity=True) | st.sampled_from([0.0, 1.0, -0.0])
FIELD_VALUES = {
    "src": st.sampled_from(["ugv1", "u" * 33, "", "a b", "unknown"]) | st.text(max_size=4),
    "seq": st.integers(-3, 2**64 - 1),
    "t": edge_floats,
    "kind": st.sampled_from(["laser", "Laser", "radio", "k" * 17]),
    "target": st.sampled_from(["uav1", "unknown", "uav/1"]),
    "p_n": st.lists(edge_floats, min_size=2, max_size=4),
    "cov_n": st.lists(st.floats(-2.0, 2.0), min_size=9, max_size=9)
    | st.sampled_from([[1.0, 0.5, 0.0, 0.5, 1.0, 0.0, 0.0, 0.0, 1.0], [0.0] * 9]),
    "rel_g": st.lists(edge_floats, min_size=3, max_size=3),
    "obs_p_n": st.lists(st.floats(-1e3, 1e3), min_size=3, max_size=3),
    "n_rays": st.integers(-1, 3),
    "n_scans": st.integers(0, 3),
    "quality": st.floats(-0.5, 1.5),
    "method": st.none() | st.sampled_from(["centroid", "a b"]),
}


@FUZZ
@given(st.data())
def test_constructor_and_decoder_accept_the_same_fixes(data):
    f = to_dict(make_fix())
    for key in data.draw(st.lists(st.sampled_from(sorted(FIELD_VALUES)), max_size=2)):
        f[key] = data.draw(FIELD_VALUES[key])
    if f.get("method") is None:
        f.pop("method", None)
    try:
        from_wire = decode(msgpack.packb(f, use_bin_type=True))
    except DecodeError:
        from_wire = None
    fields = {k: v for k, v in f.items() if k not in ("v", "type")}
    try:
        built = RelativeFix(**{**fields, "cov_n": np.reshape(fields["cov_n"], (3, 3))})
    except DecodeError:
        built = None
    assert (from_wire is None) == (built is None)
    if built is not None:
        assert from_wire == built and decode(encode(built)) == built
