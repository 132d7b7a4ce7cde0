"""The one configuration reader (swarm_relnav.config) and the resolved scenario it writes.

Every unit suffix, aliases, unknown keys and wrong types in every table of every built-in
scenario (the library's tables included), and `scenario.resolved.toml` loading back to an
identical Scenario and an identical run.
"""

import copy
import json
import math
import tomllib
from dataclasses import dataclass, replace

import pytest

from agents.cli import main
from agents.scenario import (
    BUILTIN,
    RESOLVED_NAME,
    load_scenario,
    scenario_from_table,
    scenario_table,
    write_resolved_scenario,
)
from swarm_relnav.config import Where, dumps, param, read_config, to_table
from swarm_relnav.errors import ConfigError

DEG = math.pi / 180.0


@dataclass(frozen=True)
class Units:
    angle_rad: float = 0.0
    rate_rad_s: float = 0.0
    length_m: float = param(0.0)
    delay_s: float = 0.0
    angles_rad: tuple[float, float] = (0.0, 0.0)
    lat_deg: float = 0.0          # a field named in degrees stays in degrees
    count: int = param(1, min_value=1)
    mode: str = param("a", choices=("a", "b"))
    on: bool = False


def test_every_unit_suffix_converts_to_si():
    u = read_config(Units, {"angle_deg": 90.0, "rate_deg_s": 180, "length_mm": 250.0,
                            "delay_ms": 20, "angles_deg": [45.0, -30], "lat_deg": 52.0}, "u.toml")
    assert u.angle_rad == 90.0 * DEG and u.rate_rad_s == 180 * DEG
    assert u.length_m == 250.0 * 1e-3 and u.delay_s == 20 * 1e-3
    assert u.angles_rad == (45.0 * DEG, -30 * DEG) and u.lat_deg == 52.0
    assert read_config(Units, {"angle_rad": 1.5}, "u.toml").angle_rad == 1.5


@pytest.mark.parametrize("table, message", [
    ({"angle_deg": 1.0, "angle_rad": 1.0}, "u.toml: t.angle_rad: given twice, also as angle_deg"),
    ({"angle_deg": "north"}, "u.toml: t.angle_deg: expected a number, got 'north'"),
    ({"angle_rad": True}, "u.toml: t.angle_rad: expected a number, got True"),
    ({"angle_rad": math.nan}, "u.toml: t.angle_rad: expected a number"),
    ({"angles_deg": [1.0]}, "u.toml: t.angles_deg: expected a list of 2 numbers"),
    ({"angles_rad": 1.0}, "u.toml: t.angles_rad: expected a list"),
    ({"count": 2.0}, "u.toml: t.count: expected an integer, got 2.0"),
    ({"count": 0}, "u.toml: t.count: expected a number >= 1"),
    ({"length_m": math.inf}, "u.toml: t.length_m: expected a finite number, got inf"),
    ({"mode": "c"}, "u.toml: t.mode: expected one of a, b; got 'c'"),
    ({"mode": 3}, "u.toml: t.mode: expected a string, got 3"),
    ({"on": "yes"}, "u.toml: t.on: expected true or false, got 'yes'"),
    ({"speed_kmh": 3.0}, "u.toml: t.speed_kmh: unknown key (known: "),
    ({"lat_rad": 0.9}, "u.toml: t.lat_rad: unknown key"),
])
def test_bad_values_name_file_and_key(table, message):
    with pytest.raises(ConfigError) as exc:
        read_config(Units, table, Where("u.toml", "t"))
    assert str(exc.value).startswith(message), str(exc.value)


def test_a_field_the_class_rejects_is_named_by_its_key():
    from swarm_relnav.radio import RangingConfig

    with pytest.raises(ConfigError, match=r"^s.toml: radio.ranging.rate_hz: must be"):
        read_config(RangingConfig, {"rate_hz": -1.0}, Where("s.toml", "radio.ranging"))


MAVLINK = """
[uav.mavlink]
url = "udpout:127.0.0.1:14540"
odometry_frame = "local_frd"
rate_hz = 40.0
origin_lla = [52.2, 10.5, 80.0]
raw_imu_scale = { accel_m_s2_per_lsb = 0.0047884, gyro_rad_s_per_lsb = 0.0010653 }
"""


def _tables():
    """(file name, full table) of every built-in and of a scenario with every optional table."""
    out = [(f"{n}.toml", scenario_table(load_scenario(n))) for n in BUILTIN]
    extra = copy.deepcopy(out[BUILTIN.index("leapfrog_fallback")][1])
    extra["uav"][0]["mavlink"] = tomllib.loads(MAVLINK)["uav"]["mavlink"]
    extra["radio"]["faults"].append({"t_start_s": 5.0, "member": "*", "mode": "biased",
                                     "bias_m": 0.3})
    extra["radio"]["schedule"]["period_s"] = 20.0
    extra["ugv"][0]["scanner"]["beam"] = {"exact": True}
    extra["world"]["clutter"] = [{"centre_n_m": [5.0, 5.0, -0.5], "size_m": [1.0, 1.0, 1.0],
                                  "yaw_deg": 30.0}]
    extra["imu"] = {"model": "adis16488", "rate_hz": 200.0}
    out.append(("full.toml", extra))
    return out


TABLES = _tables()


#: A value of another TOML type, by the type of the value it replaces.
_WRONG = {bool: "yes", int: "twelve", float: "twelve", str: 12.5, list: "a list", dict: 3}


def _mutations(table, make, dotted="", entries=False):
    """(dotted key, a copy of ``table`` with ``make(value)`` there) for every key (``make``
    returning None: leave the key out), through every sub-table and the first entry of each
    array of tables (with ``entries``, that entry itself is a key too)."""
    for key, value in table.items():
        here = f"{dotted}.{key}" if dotted else key
        changed = make(value)
        if changed is not None:
            yield here, {**table, key: changed}
        if isinstance(value, dict):
            for d, t in _mutations(value, make, here, entries):
                yield d, {**table, key: t}
        elif isinstance(value, list) and value and all(isinstance(x, dict) for x in value):
            first = [(f"{here}[0]", make(value[0]))] if entries else []
            first += list(_mutations(value[0], make, f"{here}[0]", entries))
            for d, t in first:
                if t is not None:
                    yield d, {**table, key: [t, *value[1:]]}


FULL = dict(TABLES)["full.toml"]
_UNKNOWN = [(f, "bogus_m", {**t, "bogus_m": 1.0}) for f, t in TABLES] + [
    ("full.toml", f"{d}.bogus_m", t) for d, t in _mutations(
        FULL, lambda v: {**v, "bogus_m": 1.0} if isinstance(v, dict) else None, entries=True)]


@pytest.mark.parametrize("file, dotted, table", _UNKNOWN,
                         ids=[f"{f}:{d}" for f, d, _ in _UNKNOWN])
def test_an_unknown_key_in_any_table_names_file_and_key(file, dotted, table):
    with pytest.raises(ConfigError) as exc:
        scenario_from_table(table, file)
    assert str(exc.value).startswith(f"{file}: {dotted}: unknown key"), str(exc.value)


_KEYS = list(_mutations(FULL, lambda v: _WRONG[type(v)]))


@pytest.mark.parametrize("dotted, table", _KEYS, ids=[d for d, _ in _KEYS])
def test_a_wrong_type_at_any_key_names_file_and_key(dotted, table):
    with pytest.raises(ConfigError) as exc:
        scenario_from_table(table, "full.toml")
    msg = str(exc.value)
    assert msg.startswith("full.toml: ") and dotted in msg, msg


@pytest.mark.parametrize("file, table", TABLES, ids=[f for f, _ in TABLES])
def test_the_resolved_table_loads_back_to_an_identical_scenario(file, table):
    sc = scenario_from_table(table, file)
    text = dumps(scenario_table(sc), comment="a\nb")
    assert text.startswith("# a\n# b\n")
    assert tomllib.loads(text) == scenario_table(sc)
    assert scenario_from_table(tomllib.loads(text), file) == sc


def test_angles_are_written_in_degrees_when_they_read_back_exactly():
    assert to_table(Units(angle_rad=90.0 * DEG, rate_rad_s=0.1))["angle_deg"] == 90.0
    table = to_table(Units(rate_rad_s=0.1, angles_rad=(0.1, 30 * DEG)))
    assert read_config(Units, table, "u.toml") == Units(rate_rad_s=0.1, angles_rad=(0.1, 30 * DEG))
    odd = math.nextafter(90.0 * DEG, 4.0)       # no short decimal in degrees reads back to it
    table = to_table(Units(angle_rad=odd))
    assert read_config(Units, table, "u.toml").angle_rad == odd


def test_a_run_from_its_resolved_scenario_is_the_same_run(tmp_path):
    first, second = tmp_path / "first", tmp_path / "second"
    assert main(["sim", "paper_circle", "--seed", "3", "--duration", "12", "--no-plots",
                 "--no-trace", "--out", str(first)]) == 0
    resolved = first / RESOLVED_NAME
    sc = load_scenario(str(resolved))
    assert sc == replace(load_scenario("paper_circle").with_duration(12.0), seed=3)
    assert main(["sim", str(resolved), "--no-plots", "--no-trace", "--out", str(second)]) == 0
    assert (second / RESOLVED_NAME).read_text() == resolved.read_text()
    a, b = (_timeless(json.loads((d / "metrics.json").read_text())) for d in (first, second))
    assert a == b and a["uavs"]["uav1"]["fixes_fused"]["laser"] > 0


#: Wall-clock figures: they differ between any two runs.
_WALL_CLOCK = {"wall_s", "realtime_factor", "setup_s", "latency_p50_ms", "latency_p99_ms",
               "physics_wall_s", "rss_mb", "peak_rss_mb"}


def _timeless(doc):
    if isinstance(doc, dict):
        return {k: _timeless(v) for k, v in doc.items() if k not in _WALL_CLOCK}
    return doc


def test_the_resolved_file_is_replaced_whole(tmp_path):
    sc = load_scenario("leapfrog_fallback")
    path = write_resolved_scenario(sc, tmp_path)
    write_resolved_scenario(sc, tmp_path)
    assert sorted(p.name for p in tmp_path.iterdir()) == [RESOLVED_NAME]
    assert load_scenario(str(path)) == sc
