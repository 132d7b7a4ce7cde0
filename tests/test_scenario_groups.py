"""Groups of agents in a scenario file (count, layout, step), and what the radio can serve."""

import pytest

from agents.scenario import load_scenario, scenario_from_table, scenario_table
from swarm_relnav.errors import ConfigError

HEAD = """
duration_s = 10.0
[origin]
lat_deg = 52.0
lon_deg = 10.0
h_m = 0.0
"""

ROVERS = """
[[ugv]]
id = "ugv"
count = 3
position_n_m = [0.0, 0.0, -0.3]
layout = { type = "grid", spacing_m = [40.0, 30.0], columns = 2 }
step = { "scanner.phi0_deg" = 45.0 }
[ugv.scanner]
phi0_deg = 10.0
"""

ANCHORS = """
[[beacon]]
id = "beacon"
count = 4
position_n_m = [-20.0, -20.0, -0.5]
layout = { type = "grid", spacing_m = [80.0, 70.0], columns = 2 }
"""

UAVS = """
[[uav]]
id = "uav"
count = 3
layout = { type = "around", role = "ugv" }
step = { "path.azimuth0_deg" = 90.0 }
[uav.path]
type = "orbit"
centre_n_m = [0.0, 0.0, 0.5]
azimuth0_deg = 0.0
[uav.aiding]
kinds = ["radio", "laser"]
"""

RADIO = """
[radio]
enabled = true
ranging = { max_range_m = 150.0 }
schedule = { groups = [["uav*"]], fixed_anchors = ["beacon*"] }
"""


def _load(tmp_path, text):
    p = tmp_path / "groups.toml"
    p.write_text(text)
    return load_scenario(str(p))


def test_a_group_is_its_members_written_out(tmp_path):
    sc = _load(tmp_path, HEAD + ROVERS + ANCHORS + UAVS + RADIO)
    assert [g.id for g in sc.ugvs] == ["ugv1", "ugv2", "ugv3"]
    assert [g.position_n_m for g in sc.ugvs] == [
        (0.0, 0.0, -0.3), (40.0, 0.0, -0.3), (0.0, 30.0, -0.3)]
    assert [round(g.scanner.phi0_rad * 180 / 3.141592653589793, 9) for g in sc.ugvs] == [
        10.0, 55.0, 100.0]
    # "around": each UAV orbits its rover's north and east, at the template's down
    assert [u.path["centre_n_m"] for u in sc.uavs] == [
        (0.0, 0.0, 0.5), (40.0, 0.0, 0.5), (0.0, 30.0, 0.5)]
    assert [u.id for u in sc.uavs] == ["uav1", "uav2", "uav3"]
    assert sc.radio.schedule.groups == (("uav1", "uav2", "uav3"),)
    assert sc.radio.schedule.fixed_anchors == ("beacon1", "beacon2", "beacon3", "beacon4")
    # The resolved table has every member written out and loads to the same scenario.
    again = scenario_from_table(scenario_table(sc), "groups.toml", sc.source)
    assert again == sc


def test_an_error_in_a_member_names_the_groups_table(tmp_path):
    text = (HEAD + ROVERS + ANCHORS + UAVS + RADIO).replace(
        "[uav.path]", "takeoff_s = 'soon'\n[uav.path]")
    with pytest.raises(ConfigError, match=r"groups.toml: uav\[0\].takeoff_s: expected a number"):
        _load(tmp_path, text)


def test_numbering_goes_on_over_groups_of_one_prefix(tmp_path):
    sc = load_scenario("swarm_huge")
    assert len(sc.uavs) == 64 and len(sc.ugvs) == 32
    assert [u.id for u in sc.uavs[30:34]] == ["uav31", "uav32", "uav33", "uav34"]
    assert sc.uavs[32].path["centre_n_m"] == sc.uavs[0].path["centre_n_m"]
    assert len(set(sc.agent_ids)) == len(sc.agent_ids)


@pytest.mark.parametrize("change, match", [
    (('count = 3\nposition', 'count = 0\nposition'), r"ugv\[0\].count: expected an integer >= 1"),
    (('columns = 2', 'columns = 2, rows = 1'), r"ugv\[0\].layout.rows: unknown key"),
    (('type = "grid"', 'type = "spiral"'), r"ugv\[0\].layout.type: expected \"grid\" or"),
    (('"scanner.phi0_deg"', '"scanner.phi1_deg"'),
     r"ugv\[0\].step.scanner.phi1_deg: unknown key \(the group's table sets no"),
    (('phi0_deg = 10.0', 'phi0_deg = "ten"'),
     r"ugv\[0\].scanner.phi0_deg: expected a number \(step.scanner.phi0_deg steps"),
    (('["uav*"]', '["drone*"]'), r"radio.schedule.groups\[0\]: 'drone\*' matches no agent id"),
])
def test_bad_groups_name_file_and_key(tmp_path, change, match):
    text = (HEAD + ROVERS + ANCHORS + UAVS + RADIO).replace(*change)
    with pytest.raises(ConfigError, match=match):
        _load(tmp_path, text)


def test_more_uavs_around_rovers_than_rovers_is_an_error(tmp_path):
    text = HEAD + ROVERS + ANCHORS + UAVS.replace("count = 3", "count = 4") + RADIO
    with pytest.raises(ConfigError,
                       match=r"uav\[0\].layout.type: 4 UAVs around 3 rovers \(\[\[ugv\]\]\)"):
        _load(tmp_path, text)


def test_a_uav_listing_radio_in_no_radio_group_is_a_load_error(tmp_path):
    text = HEAD + ROVERS + ANCHORS + UAVS + RADIO.replace('["uav*"]', '["uav1", "uav2"]')
    with pytest.raises(ConfigError, match=r"^groups.toml: uav uav3: its aiding lists radio "
                                          r"but it is in no radio group"):
        _load(tmp_path, text)
    with pytest.raises(ConfigError, match=r"uav uav1: .* \(the radio is not enabled\)"):
        _load(tmp_path, HEAD + ROVERS + UAVS)


def test_movers_out_of_anchor_range_are_named_at_load(tmp_path):
    # 150 m of range serves every orbit of the 40 m x 30 m grid from the 80 m x 70 m
    # anchor square; at 75 m no orbit has four anchors within range along all of it.
    _load(tmp_path, HEAD + ROVERS + ANCHORS + UAVS + RADIO)
    text = HEAD + ROVERS + ANCHORS + UAVS + RADIO.replace("150.0", "75.0")
    with pytest.raises(ConfigError, match=r"radio.schedule: the radio cannot serve 3 of its "
                                          r"movers: uav1 \(\d\), uav2 \(\d\), uav3 \(\d\)"):
        _load(tmp_path, text)


def test_a_set_names_a_groups_member_by_its_id():
    from agents.overrides import parse_set

    sc = load_scenario("swarm_huge", [parse_set("uav.uav33.takeoff_s=12.5")])
    assert [u.takeoff_s for u in sc.uavs[31:34]] == [10.0, 12.5, 10.0]
