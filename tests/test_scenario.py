"""Scenario files: every built-in loads; bad files fail with one line naming file and key."""

import argparse
import logging
import math

import pytest

from agents.commands.agent import uav_link
from agents.scenario import BUILTIN, ScannerSpec, load_scenario
from swarm_relnav.errors import ConfigError
from swarm_relnav.laser import BeamModel
from swarm_relnav.laser.crossing import CrossingConfig
from swarm_relnav.laser.detect import DetectorConfig
from swarm_relnav.mavlink import RawImuScale

DEG = math.pi / 180.0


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
        ("[world]\nground_d_m = 'low'\n", r"bad.toml: world.ground_d_m: expected a number"),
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


def test_one_default_per_key():
    """The dataclass defaults are the values a scenario that leaves the keys out runs with."""
    s = ScannerSpec()
    assert s.slew_rad_s == 180.0 * DEG and s.encoder_std_rad == 0.03 * DEG
    assert s.beam == BeamModel() and s.crossing == CrossingConfig()
    assert s.detector == DetectorConfig() and s.detector.state_min_std_m == 0.5


def test_sub_tables_are_validated_when_the_scenario_loads(tmp_path):
    ugv = "[[ugv]]\nid = 'ugv1'\nposition_n_m = [0, 0, 0]\n[ugv.scanner.detector]\n"
    with pytest.raises(ConfigError, match=r"bad.toml: ugv\[0\].scanner.detector.centre: "
                                          r"expected a string"):
        load_scenario(_write(tmp_path, BASE + ugv + "centre = 1\n"))
    with pytest.raises(ConfigError, match=r"bad.toml: uav\[0\].aiding.laser.stale_after_s: "
                                          r"must be"):
        load_scenario(_write(tmp_path, BASE + "[uav.aiding]\nlaser = { stale_after_s = -1 }\n"))
    with pytest.raises(ConfigError, match=r"bad.toml: radio.faults\[0\].mode: must be one of"):
        load_scenario(_write(tmp_path, BASE + "[radio]\nfaults = [{ t_start_s = 1.0, "
                                              "member = 'uav1', mode = 'loud' }]\n"))
    with pytest.raises(ConfigError, match=r"radio.faults\[0\].when: unknown key \(known: bias_m, "):
        load_scenario(_write(tmp_path, BASE + "[radio]\nfaults = [{ when = 1.0 }]\n"))
    with pytest.raises(ConfigError, match=r"bad.toml: radio.faults\[0\].mode: missing"):
        load_scenario(_write(tmp_path, BASE + "[radio]\nfaults = [{ t_start_s = 1.0, "
                                              "member = 'uav1' }]\n"))
    with pytest.raises(ConfigError, match=r"bad.toml: radio.schedule.period: unknown key"):
        load_scenario(_write(tmp_path, BASE + "[[beacon]]\nid = 'b1'\nposition_n_m = [0, 0, 0]\n"
                                              "[radio]\nenabled = true\n"
                                              "[radio.schedule]\ngroups = [['b1']]\n"
                                              "period = 1.0\n"))
    with pytest.raises(ConfigError, match=r"bad.toml: radio.schedule: missing"):
        load_scenario(_write(tmp_path, BASE + "[[beacon]]\nid = 'b1'\nposition_n_m = [0, 0, 0]\n"
                                              "[radio]\nenabled = true\n"))


def test_scanner_ground_and_beam_forms(tmp_path):
    text = BASE + ("[world]\nground_d_m = false\n[[ugv]]\nid = 'ugv1'\n"
                   "position_n_m = [0, 0, 0]\n[ugv.scanner]\nbeam = { exact = true }\n")
    sc = load_scenario(_write(tmp_path, text))
    assert sc.ground_d_m is None and sc.ugvs[0].scanner.beam is None
    assert sc.ugvs[0].scanner.detector.ground_d_m is None
    sc = load_scenario(_write(tmp_path, BASE + "[[ugv]]\nid = 'ugv1'\nposition_n_m = [0, 0, 0]\n"
                                              "[ugv.scanner]\nbeam = { z_hit = 0.9, "
                                              "z_rand = 0.08 }\n"))
    assert sc.ground_d_m == 0.0 and sc.ugvs[0].scanner.detector.ground_d_m == 0.0
    assert sc.ugvs[0].scanner.beam == BeamModel(z_hit=0.9, z_rand=0.08)
    with pytest.raises(ConfigError, match=r"scanner.beam.z_hit: unknown key \(exact = true"):
        load_scenario(_write(tmp_path, BASE + "[[ugv]]\nid = 'ugv1'\nposition_n_m = [0, 0, 0]\n"
                                              "[ugv.scanner]\nbeam = { exact = true, "
                                              "z_hit = 1 }\n"))


MAVLINK = """[uav.mavlink]
url = "udpout:127.0.0.1:14540"
system_id = 7
rate_hz = 40.0
raw_imu_scale = { gyro_rad_s_per_lsb = 0.0010653 }
"""


def _args(mavlink=None, system_id=None, imu="sim"):
    return argparse.Namespace(mavlink=mavlink, mavlink_system_id=system_id, imu=imu)


def test_the_uav_mavlink_table_loads_and_the_command_line_wins(tmp_path):
    spec = load_scenario(_write(tmp_path, BASE + MAVLINK)).uavs[0]
    cfg = spec.mavlink
    assert (cfg.url, cfg.system_id, cfg.rate_hz) == ("udpout:127.0.0.1:14540", 7, 40.0)
    assert cfg.raw_imu_scale == RawImuScale(gyro_rad_s_per_lsb=0.0010653)
    assert uav_link(_args(), spec) == cfg
    over = uav_link(_args("udpin:0.0.0.0:14550", 3), spec)
    assert (over.url, over.system_id, over.rate_hz) == ("udpin:0.0.0.0:14550", 3, 40.0)
    plain = load_scenario(_write(tmp_path, BASE)).uavs[0]
    assert plain.mavlink is None and uav_link(_args(), plain) is None
    assert uav_link(_args("udpout:127.0.0.1:1"), plain).system_id == 1
    with pytest.raises(ConfigError, match="--imu mavlink needs --mavlink URL or a"):
        uav_link(_args(imu="mavlink"), plain)
    with pytest.raises(ConfigError, match=r"bad.toml: uav\[0\].mavlink.rate: unknown key"):
        load_scenario(_write(tmp_path, BASE + MAVLINK + "rate = 3\n"))
    with pytest.raises(ConfigError, match=r"bad.toml: uav\[0\].mavlink.url: missing"):
        load_scenario(_write(tmp_path, BASE + "[uav.mavlink]\nrate_hz = 3.0\n"))


SCANNER = "[[ugv]]\nid = 'ugv1'\nposition_n_m = [0, 0, -0.3]\n[ugv.scanner]\n"


def test_library_tables_follow_the_same_unit_rule(tmp_path):
    sc = load_scenario(_write(tmp_path, BASE + SCANNER + "phi0_deg = 90.0\n"
                                               "[ugv.scanner.detector]\nlambda_deg = 5.0\n"))
    s = sc.ugvs[0].scanner
    assert s.phi0_rad == 90.0 * DEG and s.detector.lambda_rad == 5.0 * DEG
    sc = load_scenario(_write(tmp_path, BASE + SCANNER + "[ugv.scanner.detector]\n"
                                                         "lambda_rad = 0.1\n"))
    assert sc.ugvs[0].scanner.detector.lambda_rad == 0.1


def test_a_renamed_key_still_loads_with_a_one_line_warning(tmp_path, caplog):
    with caplog.at_level(logging.WARNING, logger="swarm_relnav.config"):
        sc = load_scenario(_write(tmp_path, BASE + SCANNER + "assoc_min_std_m = 0.7\n"))
    assert sc.ugvs[0].scanner.detector.state_min_std_m == 0.7
    (rec,) = caplog.records
    assert rec.getMessage() == ("bad.toml: ugv[0].scanner.assoc_min_std_m: deprecated key, now "
                                "ugv[0].scanner.detector.state_min_std_m; read as that")
    with pytest.raises(ConfigError, match=r"bad.toml: ugv\[0\].scanner.assoc_min_std_m: given "
                                          r"twice, also as detector.state_min_std_m"):
        load_scenario(_write(tmp_path, BASE + SCANNER + "assoc_min_std_m = 0.7\n"
                             "[ugv.scanner.detector]\nstate_min_std_m = 0.7\n"))
