"""What a member receives grows with the members it can see, not with the swarm."""

import math

from agents.reach import orbit_max_distance_m, orbit_min_distance_m, uavs_in_view
from agents.scenario import load_scenario
from swarm_relnav.laser import ScanGeometry


def _orbit(centre=(0.0, 0.0, 0.0), radius=8.0, h0=3.0, h1=6.0):
    return {"centre_n_m": centre, "takeoff_radius_m": 2.0, "circle_radius_m": radius,
            "height0_m": h0, "height1_m": h1, "ground_height_m": 0.125}


def test_orbit_distance_bounds_enclose_every_point_of_the_path():
    path = _orbit(centre=(10.0, -5.0, 0.0))
    p = (60.0, 30.0, -1.0)
    lo, hi = orbit_min_distance_m(path, p), orbit_max_distance_m(path, p)
    for k in range(72):
        a = 2 * math.pi * k / 72
        for r in (2.0, 8.0):
            for d in (-0.125, -3.0, -6.0):
                q = (10.0 + r * math.cos(a), -5.0 + r * math.sin(a), d)
                dist = math.dist(p, q)
                assert lo - 1e-9 <= dist <= hi + 1e-9
    assert orbit_min_distance_m(path, (10.0, -5.0, -4.0)) == 0.0


def test_every_rover_of_swarm_huge_takes_the_states_of_a_few_uavs_its_own_among_them():
    sc = load_scenario("swarm_huge")
    range_m = ScanGeometry.paper().range_max_m
    seen = {g.id: uavs_in_view(g, sc.uavs, range_m, 1.2) for g in sc.ugvs}
    assert max(len(v) for v in seen.values()) <= 6 < len(sc.uavs)
    # A UAV orbiting a rover is in that rover's set whatever its estimate does: the set
    # comes from the planned path, so a drifting UAV stays associable.
    for u in sc.uavs:
        own = next(g.id for g in sc.ugvs if g.position_n_m[:2] == u.path["centre_n_m"][:2])
        assert u.id in seen[own]


def test_a_driving_rover_sees_what_its_circle_can_reach():
    sc = load_scenario("swarm_large")
    g = sc.ugvs[0]
    still = uavs_in_view(g, sc.uavs, 30.0, 1.2)
    driving = uavs_in_view(type(g)(**{**g.__dict__, "motion": "circle", "speed_m_s": 1.0,
                                      "circle_radius_m": 20.0}), sc.uavs, 30.0, 1.2)
    assert set(still) < set(driving)


def test_grid_scenarios_of_every_size_load_with_every_mover_served(tmp_path):
    from agents.benchmarks.sim import grid_scenario

    for n in (1, 3, 4, 8, 13, 32):
        path = tmp_path / f"grid{n}.toml"
        path.write_text(grid_scenario(n, 30.0))
        sc = load_scenario(str(path))      # the load checks the radio's range to every mover
        assert len(sc.ugvs) == n and len(sc.uavs) == 2 * n
        assert [set(g) for g in sc.radio.schedule.groups] == [{u.id for u in sc.uavs}]


def test_the_physics_of_a_run_is_its_counts_times_the_unit_costs():
    from agents.benchmarks.sim import physics_s

    doc = {"sim_duration_s": 10.0,
           "uavs": {"uav1": {"fix_flow": {"radio": {"due": 50}}}, "uav2": {"fix_flow": {}}},
           "ugvs": {"ugv1": {"scans": 400}}}
    costs = {"ekf_propagate": 1e-5, "scan_simulate": 2e-4, "detect": 1e-4, "radio_fix": 1e-4}
    want = 2 * 100.0 * 10.0 * 1e-5 + 400 * 3e-4 + 50 * 1e-4
    assert math.isclose(physics_s(doc, 100.0, costs), want)
