"""Garbage everywhere: scenario TOML, Zenoh config files, SCIP bytes.

Already fuzzed elsewhere: wire messages (tests/test_wire_fuzz.py: random bytes, bit
flips, truncation, mutated fields and arrays, arbitrary msgpack structures); MAVLink
input (tests/test_mavlink_bridge.py::test_random_bytes_never_stop_the_bridge: 600 random
datagrams at a live bridge; tests/test_mavlink_messages.py: hypothesis on the IMU
decoders and encoders). Here: `load_scenario` on random and mutated text and on
mutated valid tables (wrong type at every key, unknown key in every table),
`zenoh_config(config_file=...)` on garbage files, and the SCIP decoder and stream
parser on random and mutated bytes. Only the library's typed errors may come out,
naming the file (and the key).
"""

import copy
import json
import re
import tomllib
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from agents.scenario import BUILTIN, load_scenario, resolve_scenario
from swarm_relnav.bus.config import zenoh_config
from swarm_relnav.errors import ConfigError
from swarm_relnav.laser import decode_scip
from swarm_relnav.laser.scip import ScipError, ScipStreamParser, encode_data_reply

TEXTS = {name: resolve_scenario(name).read_text(encoding="utf-8") for name in BUILTIN}
TABLES = {name: tomllib.loads(text) for name, text in TEXTS.items()}
#: Tables load_scenario hands on unread to other components (see the strict xfail below).
PASS_THROUGH = {"aiding", "beam", "detector", "crossing", "ranging", "schedule", "multilat",
                "faults"}


@pytest.fixture(scope="module")
def write(tmp_path_factory) -> Callable[[str, bytes | str], Path]:
    """``write(name, data)``: a file in this module's pytest temporary directory."""
    directory = tmp_path_factory.mktemp("garbage")

    def write_file(name: str, data: bytes | str) -> Path:
        path = directory / name
        path.write_bytes(data if isinstance(data, bytes)
                         else data.encode("utf-8", "surrogatepass"))
        return path

    return write_file


# ------------------------------------------------------------------ a small TOML writer
def _key(k: str) -> str:
    return k if re.fullmatch(r"[A-Za-z0-9_-]+", k) else json.dumps(k)


def _value(x) -> str:
    if isinstance(x, bool):
        return "true" if x else "false"
    if isinstance(x, int | float):
        return repr(x)
    if isinstance(x, str):
        return json.dumps(x)
    if isinstance(x, list):
        return "[" + ", ".join(_value(v) for v in x) + "]"
    return "{" + ", ".join(f"{_key(k)} = {_value(v)}" for k, v in x.items()) + "}"


def _dump(table: dict) -> str:
    """TOML text of ``table`` (every value inline; tomllib reads it back identically)."""
    return "".join(f"{_key(k)} = {_value(v)}\n" for k, v in table.items())


def _dotted(path) -> str:
    """The key path as `agents.config_reader.Table` names it: ``uav[0].path.speed_m_s``."""
    out = ""
    for p in path:
        out += f"[{p}]" if isinstance(p, int) else (f".{p}" if out else p)
    return out


def _walk(table: dict, path=()):
    """(path, value) of every key, tables and arrays of tables entered, pass-through skipped."""
    for k, v in table.items():
        if k in PASS_THROUGH:
            continue
        yield path + (k,), v
        if isinstance(v, dict):
            yield from _walk(v, path + (k,))
        elif isinstance(v, list) and v and all(isinstance(x, dict) for x in v):
            for i, x in enumerate(v):
                yield from _walk(x, path + (k, i))


def _tables(table: dict, path=()):
    yield path, table
    for p, v in _walk(table, path):
        if isinstance(v, dict):
            yield p, v


def _set(table: dict, path, value) -> dict:
    out = copy.deepcopy(table)
    t = out
    for p in path[:-1]:
        t = t[p]
    t[path[-1]] = value
    return out


def _wrong(v):
    """A value of another TOML type than ``v``."""
    if isinstance(v, bool):
        return "yes"
    if isinstance(v, int | float):
        return "twelve"
    if isinstance(v, str):
        return 12.5
    if isinstance(v, list):
        return "a list"
    return 3


def test_the_writer_round_trips_every_builtin_scenario(write):
    for name, table in TABLES.items():
        assert tomllib.loads(_dump(table)) == table
        load_scenario(str(write(f"{name}_rt.toml", _dump(table))))


# ------------------------------------------------------------------ scenario TOML
@settings(max_examples=300, deadline=None)
@given(st.one_of(st.text(max_size=400), st.binary(max_size=400).map(bytes)))
def test_random_scenario_text_raises_only_a_config_error_naming_the_file(write, data):
    path = write("fuzz_random.toml", data)
    with pytest.raises(ConfigError, match="fuzz_random.toml"):
        load_scenario(str(path))


@st.composite
def _mutated_text(draw):
    text = TEXTS[draw(st.sampled_from(BUILTIN))]
    for _ in range(draw(st.integers(1, 4))):
        i = draw(st.integers(0, len(text)))
        op = draw(st.sampled_from(["delete", "insert", "replace", "dup_line"]))
        j = min(len(text), i + draw(st.integers(1, 12)))
        if op == "delete":
            text = text[:i] + text[j:]
        elif op == "insert":
            text = text[:i] + draw(st.text(min_size=1, max_size=8)) + text[i:]
        elif op == "replace":
            text = text[:i] + draw(st.sampled_from(list("=[]{}\"'#.,-0123456789x \n"))) + text[j:]
        else:
            a = text.rfind("\n", 0, i) + 1
            b = text.find("\n", i)
            b = len(text) if b < 0 else b
            text = text[:b] + "\n" + text[a:b] + text[b:]
    return text


@settings(max_examples=300, deadline=None)
@given(_mutated_text())
def test_mutated_scenario_text_loads_or_raises_a_config_error_naming_the_file(write, text):
    path = write("fuzz_mutated.toml", text)
    try:
        load_scenario(str(path))
    except ConfigError as exc:
        assert "fuzz_mutated.toml" in str(exc)


_KEYS = [(name, path) for name, table in TABLES.items() for path, _ in _walk(table)]


@pytest.mark.parametrize("name, path", _KEYS, ids=[f"{n}:{_dotted(p)}" for n, p in _KEYS])
def test_a_wrong_type_at_any_key_names_file_and_key(name, path, write):
    v = TABLES[name]
    for p in path:
        v = v[p]
    file = f"{name}_wrong.toml"
    with pytest.raises(ConfigError) as info:
        load_scenario(str(write(file, _dump(_set(TABLES[name], path, _wrong(v))))))
    msg = str(info.value)
    assert msg.startswith(file + ": ") and _dotted(path) in msg, msg


_TABLE_PATHS = [(name, path) for name, table in TABLES.items() for path, _ in _tables(table)]


@pytest.mark.parametrize("name, path", _TABLE_PATHS,
                         ids=[f"{n}:{_dotted(p) or 'top'}" for n, p in _TABLE_PATHS])
def test_an_unknown_key_in_any_table_names_file_and_key(name, path, write):
    file = f"{name}_unknown.toml"
    data = _set(TABLES[name], path + ("bogus_key_m",), 1.0)
    with pytest.raises(ConfigError, match=re.escape(
            f"{file}: {_dotted(path + ('bogus_key_m',))}: unknown key")):
        load_scenario(str(write(file, _dump(data))))


@pytest.mark.parametrize("key", ["duration_s", "step_s"])
@pytest.mark.parametrize("value", [-1.0, 0.0])
def test_non_positive_times_name_the_key(key, value, write):
    data = _set(TABLES["paper_circle"], (key,), value)
    with pytest.raises(ConfigError, match=f"neg.toml: {key}: expected a number > 0"):
        load_scenario(str(write("neg.toml", _dump(data))))


@pytest.mark.parametrize("table, key", [("radio", "ranging"), ("radio", "faults")])
def test_a_wrong_type_in_a_pass_through_table_names_file_and_key(table, key, write):
    data = _set(TABLES["paper_circle"], (table,), {key: 5})
    with pytest.raises(ConfigError, match=f"pass.toml: {table}.{key}"):
        load_scenario(str(write("pass.toml", _dump(data))))


# ------------------------------------------------------------------ Zenoh config files
_JSON5 = st.recursive(
    st.none() | st.booleans() | st.integers() | st.floats(allow_nan=False) | st.text(max_size=20),
    lambda c: st.lists(c, max_size=4) | st.dictionaries(
        st.sampled_from(["mode", "connect", "listen", "endpoints", "scouting", "multicast",
                         "enabled", "transport", "id", "x"]), c, max_size=4),
    max_leaves=12).map(json.dumps)


@settings(max_examples=150, deadline=None)
@given(st.one_of(st.binary(max_size=200).map(bytes), st.text(max_size=200), _JSON5))
def test_garbage_zenoh_config_files_raise_a_config_error_naming_the_file(write, data):
    path = write("fuzz_zenoh.json5", data)
    try:
        zenoh_config(config_file=path)
    except ConfigError as exc:
        assert str(path) in str(exc)


# ------------------------------------------------------------------ SCIP bytes
_REPLY = (b"MD0000000201001\n00P\n\n"
          + encode_data_reply(b"MD0000000201000", 7, np.array([100, 200, 300])))


@settings(max_examples=300, deadline=None)
@given(st.binary(max_size=600))
def test_random_bytes_give_scans_or_a_scip_error(data):
    try:
        decode_scip(data)
    except ScipError as exc:
        assert "\n" not in str(exc)


@settings(max_examples=300, deadline=None)
@given(st.data())
def test_mutated_replies_in_random_chunks_give_replies_or_a_scip_error(data):
    raw = bytearray(_REPLY * data.draw(st.integers(1, 3)))
    for _ in range(data.draw(st.integers(1, 4))):
        i = data.draw(st.integers(0, len(raw) - 1))
        raw[i] = data.draw(st.integers(0, 255))
    parser = ScipStreamParser()
    pos = 0
    while pos < len(raw):
        n = data.draw(st.integers(1, 40))
        try:
            parser.feed(bytes(raw[pos:pos + n]))
        except ScipError as exc:
            assert "\n" not in str(exc)
        pos += n


def test_a_stream_that_never_ends_a_reply_stays_bounded_and_recovers():
    parser = ScipStreamParser()
    errors = 0
    for _ in range(40):   # 160 kB of lines, never an empty one
        try:
            parser.feed(b"x" * 4095 + b"\n")
        except ScipError as exc:
            errors += 1
            assert "without the closing empty line" in str(exc)
        assert len(parser.pending) <= 65536 + 4096
    assert errors == 2
    with pytest.raises(ScipError):   # the garbage's end: the rest of it is one bad reply
        parser.feed(b"\n")
    assert [r.status for r in parser.feed(_REPLY)] == ["00", "99"]
