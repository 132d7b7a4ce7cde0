"""Radio primary, laser fallback, any other kind last: the fallback scenario and a plug-in."""

import json

import msgpack
import numpy as np
import pytest
import zenoh

from agents.runner import SwarmRunner
from agents.scenario import load_scenario
from agents.uav import UavAgent
from agents.world import World
from swarm_relnav.bus import fix_key
from swarm_relnav.sim.trace import read_trace
from tests.conftest import wait_matched, wait_until


def _after(trace, uav, t0, t1=np.inf):
    """(3D RMS, 3D max) position error of ``uav`` over [t0, t1), m."""
    u = trace.uavs[uav]
    m = (u["t_s"] >= t0) & (u["t_s"] < t1)
    e = np.stack([u["p_est_n_m"] - u["p_true_n_m"], u["p_est_e_m"] - u["p_true_e_m"],
                  u["p_est_d_m"] - u["p_true_d_m"]], axis=1)[m]
    d = np.linalg.norm(e, axis=1)
    return float(np.sqrt(np.mean(d**2))), float(d.max())


@pytest.mark.slow
def test_radio_failure_switches_to_laser_and_back_and_laser_is_what_saves_it(tmp_path):
    sc = load_scenario("leapfrog_fallback")
    doc = SwarmRunner(sc, 1, tmp_path / "with").run().metrics
    u1 = doc["uavs"]["uav1"]
    timeline = u1["aiding_timeline"]
    t_laser = next(t for t, m in timeline if m == "laser" and t >= 30.0)
    t_back = next(t for t, m in timeline if m == "radio" and t >= 90.0)
    rms_fail, _ = _after(read_trace(tmp_path / "with"), "uav1", 30.0, 90.0)
    # Without the laser fallback (same seed, radio only).
    text = open(sc.source).read().replace('kinds = ["radio", "laser"]', 'kinds = ["radio"]')
    path = tmp_path / "radio_only.toml"
    path.write_text(text.replace("laser = { stale_after_s = 12.0 }\n", ""))
    alone = SwarmRunner(load_scenario(str(path)), 1, tmp_path / "without").run().metrics
    drift_rms, drift = _after(read_trace(tmp_path / "without"), "uav1", 30.0, 90.0)
    assert alone["uavs"]["uav1"]["fixes_fused"]["laser"] == 0
    print(json.dumps({"switch_to_laser_s": t_laser, "back_to_radio_s": t_back,
                      "rms_after_failure_m": rms_fail, "radio_only_rms_m": drift_rms,
                      "radio_only_max_m": drift}))
    # The silent radio is detectable when its fixes go stale (0.5 s after the last one);
    # DESIGN section 6: switch within 1 s.
    assert t_laser - 30.0 <= 1.0
    assert 90.0 <= t_back <= 92.5
    assert rms_fail <= 1.0
    # With 30 s of radio-calibrated biases the ADIS16488 model drifts metres in the 60 s
    # without the laser (README: radio-only drift): over 20x the error with the fallback.
    assert drift > 5.0 and drift > 20.0 * rms_fail
    assert doc["uavs"]["uav2"]["fixes_fused"]["radio"] > 0


@pytest.mark.slow
@pytest.mark.parametrize("seed", [2, 3])
def test_fallback_rows_hold_on_other_seeds(tmp_path, seed):
    """DESIGN section 6: RMS after the radio failure <= 1 m, switch <= 1 s."""
    doc = SwarmRunner(load_scenario("leapfrog_fallback"), seed, tmp_path).run().metrics
    timeline = doc["uavs"]["uav1"]["aiding_timeline"]
    t_laser = next(t for t, m in timeline if m == "laser" and t >= 30.0)
    rms_fail, max_fail = _after(read_trace(tmp_path), "uav1", 30.0, 90.0)
    print(seed, t_laser, rms_fail, max_fail)
    assert t_laser - 30.0 <= 1.0
    assert any(m == "radio" and t >= 90.0 for t, m in timeline)
    assert rms_fail <= 1.0
    assert doc["bus"]["dropped"] == 0


def test_a_plain_zenoh_client_publishing_camera_fixes_is_fused_as_last_fallback(
        tmp_path, relnav_router, relnav_session):
    """No project code on the publisher's side: msgpack and zenoh only, per the README; a
    client of the plugin's router, as is the UAV's session."""
    text = open(load_scenario("paper_circle").source).read()
    text = text.replace('kinds = ["laser"]', 'kinds = ["laser", "camera"]')
    text = text.replace("[[ugv]]", "[[ugv_unused]]", 1)
    head, _, rest = text.partition("[[ugv_unused]]")
    rest = rest[rest.index("[[uav]]"):]
    path = tmp_path / "camera.toml"
    path.write_text(head + rest)
    sc = load_scenario(str(path))
    world = World(sc, 1)
    bus = relnav_session.bus
    conf = zenoh.Config()
    conf.insert_json5("mode", '"client"')
    conf.insert_json5("scouting/multicast/enabled", "false")
    conf.insert_json5("connect/endpoints", f'["{relnav_router.endpoint}"]')
    cam = zenoh.open(conf)
    try:
        uav = UavAgent(sc.uavs[0], sc, world, bus, 1)
        fixes = cam.declare_publisher("relnav/default/fix/camera/cam1/uav1",
                                      encoding=zenoh.Encoding("application/msgpack"))
        wait_matched(fixes)   # the UAV's fix subscription, through the camera's session
        # A probe beside the UAV's subscription on its session: Zenoh hands each sample
        # to both on the same receiving thread, one after the other.
        probe = bus.subscribe(fix_key("camera", "cam1", "uav1"))
        traj = world.uav_traj["uav1"]
        rng = np.random.default_rng(0)
        seq = 0
        for k in range(1, int(20.0 / sc.step_s) + 1):
            t = k * sc.step_s
            if k % 8 == 0:   # 5 Hz camera fixes of the UAV, 0.1 m noise
                p = (traj.p_n(t) + rng.normal(0, 0.1, 3)).tolist()
                fix = {"v": 1, "type": "fix", "src": "cam1", "seq": seq, "t": float(t),
                       "kind": "camera", "target": "uav1", "p_n": p,
                       "cov_n": [0.01, 0.0, 0.0, 0.0, 0.01, 0.0, 0.0, 0.0, 0.01],
                       "rel_g": p, "obs_p_n": [0.0, 0.0, 0.0], "n_rays": 0, "n_scans": 1,
                       "quality": 0.9}
                fixes.put(msgpack.packb(fix))
                seq += 1
                # The step fuses what has arrived: this fix, as a live camera's would be.
                wait_until(lambda n=seq: probe.delivered >= n, 5.0,
                           f"camera fix {seq - 1} at the UAV's session")
            uav.step(t)
        assert probe.delivered == seq and probe.decode_errors == 0
        # Every fix is in before its step and passes the 5-sigma gate (0.1 m noise, a false
        # rejection ~1e-6); the first, on standby, selects the camera and the rest are fused.
        assert uav.aiding.fused["camera"] >= seq - 1
        assert uav.aiding.mode == "camera"
        assert np.linalg.norm(uav.ekf.p_n - traj.p_n(uav.ekf.t)) < 0.5
    finally:
        cam.close()
