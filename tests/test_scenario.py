"""Scenario files: every built-in loads; bad files fail with one line naming file and key."""

import pytest

from agents.scenario import BUILTIN, load_scenario
from swarm_relnav.errors import ConfigError


@pytest.mark.parametrize("name", BUILTIN)
def test_builtin_scenarios_load(name):
    sc = load_scenario(name)
    assert sc.name == name
    assert sc.uavs and sc.duration_s > 0
    assert len(set(sc.agent_ids)) == len(sc.agent_ids)


def _write(tmp_path, text):
    p = tmp_path / "bad.toml"
    p.write_text(text)
    return str(p)


BASE = """
duration_s = 10.0
[origin]
lat_deg = 52.0
lon_deg = 10.0
h_m = 0.0
[[uav]]
id = "uav1"
[uav.path]
type = "orbit"
"""


def test_minimal_scenario_gets_defaults(tmp_path):
    sc = load_scenario(_write(tmp_path, BASE))
    assert sc.uavs[0].imu_rate_hz == 200.0
    assert sc.step_s == 0.025


@pytest.mark.parametrize(
    "extra, match",
    [
        ("colour = 'red'\n", r"bad.toml: colour: unknown key"),
        ("[world]\nground_d_m = 'low'\n", r"bad.toml: world.ground_d_m: expected a number, got .low."),
        ("[[ugv]]\nid = 'uav1'\nposition_n_m = [0, 0, 0]\n", r"duplicate agent id"),
        ("[[ugv]]\nid = 'bad id!'\nposition_n_m = [0, 0, 0]\n", r"ugv\[0\].id: 'bad id!'"),
        ("[[beacon]]\nid = 'b1'\nposition_n_m = [0, 0]\n",
         r"beacon\[0\].position_n_m: expected a list of 3"),
    ],
)
def test_bad_scenarios_name_file_and_key(tmp_path, extra, match):
    text = BASE.replace("duration_s = 10.0\n", "duration_s = 10.0\n" + extra) \
        if not extra.startswith("[") else BASE + extra
    with pytest.raises(ConfigError, match=match):
        load_scenario(_write(tmp_path, text))


def test_unknown_path_key_and_missing_file(tmp_path):
    with pytest.raises(ConfigError, match=r"uav\[0\].path.speed_kmh: unknown key"):
        load_scenario(_write(tmp_path, BASE + "speed_kmh = 3.0\n"))
    with pytest.raises(ConfigError, match="no scenario named"):
        load_scenario(str(tmp_path / "nope.toml"))
    with pytest.raises(ConfigError, match="not valid TOML"):
        load_scenario(_write(tmp_path, "duration_s = = 1"))
