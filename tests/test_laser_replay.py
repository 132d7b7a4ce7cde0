"""``swarm-relnav replay`` on SCIP captures and bags: statistics, CSV, one-line errors."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest
from rosbags.rosbag2 import Writer
from rosbags.typesys import Stores, get_typestore

from agents.cli import main
from swarm_relnav.laser.scip import encode_data_reply

ACK = b"MD0000108001003\n00P\n\n"


def _scip_capture(n_scans: int = 3) -> bytes:
    scans = [encode_data_reply(b"MD0000108001000", 1000 + 25 * i, np.full(1081, 2000 + i))
             for i in range(n_scans)]
    return ACK + b"".join(scans)


def _bag(path, n=11, ranges_len=None):
    store = get_typestore(Stores.ROS2_HUMBLE)
    T = store.types
    msg = T["sensor_msgs/msg/LaserScan"](
        header=T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=5, nanosec=0),
                                        frame_id="laser"),
        angle_min=-0.5, angle_max=0.5, angle_increment=0.1, time_increment=0.0, scan_time=0.025,
        range_min=0.1, range_max=30.0,
        ranges=np.full(ranges_len or n, 3.0, dtype=np.float32),
        intensities=np.zeros(0, dtype=np.float32))
    with Writer(path, version=9) as w:
        conn = w.add_connection("/scan", "sensor_msgs/msg/LaserScan", typestore=store)
        w.write(conn, 5 * 10**9, store.serialize_cdr(msg, conn.msgtype))


def test_scip_statistics_and_csv(tmp_path, capsys):
    capture = tmp_path / "run.scip"
    capture.write_bytes(_scip_capture())
    assert main(["replay", str(capture), "--out", str(tmp_path / "out")]) == 0
    out = capsys.readouterr().out
    assert "3 scans from" in out
    with open(tmp_path / "out" / "scans.csv", encoding="utf-8") as fh:
        rows = list(csv.DictReader(fh))
    assert [float(r["median_m"]) for r in rows] == [2.0, 2.001, 2.002]
    assert rows[1]["returns"] == "1081" and float(rows[1]["t_s"]) == pytest.approx(1.025)
    # every ray at 2 m, a round room: the match cannot fix a turn (it leaves that direction
    # at its guess), and the scanner stays where it started
    assert {(r["pose"], r["pose_x_m"], r["pose_y_m"]) for r in rows} == {("still", "0.0", "0.0")}
    assert (tmp_path / "out" / "scene.png").is_file()


def test_a_detector_key_that_does_not_exist_is_one_line_before_any_scan(tmp_path, capsys):
    capture = tmp_path / "run.scip"
    capture.write_bytes(_scip_capture())
    assert main(["replay", str(capture), "--set", "moving_min_age=1"]) == 2
    cap = capsys.readouterr()
    assert cap.out == "" and "moving_min_age: unknown key" in cap.err
    assert cap.err.count("\n") == 1


def test_bag_statistics(tmp_path, capsys):
    _bag(tmp_path / "bag")
    assert main(["replay", str(tmp_path / "bag"), "--topic", "/scan"]) == 0
    assert "1 scans from" in capsys.readouterr().out


@pytest.mark.parametrize("make, args, words", [
    (lambda d: (d / "cut.scip").write_bytes(_scip_capture()[:-40]), ["cut.scip"],
     "stream ends inside a reply"),
    (lambda d: (d / "junk.scip").write_bytes(b"\x00\x01junk\n\n"), ["junk.scip"],
     "not a command echo"),
    (lambda d: _bag(d / "bag"), ["bag", "--topic", "/lidar"], "no LaserScan topic '/lidar'"),
    (lambda d: _bag(d / "bag", ranges_len=7), ["bag"], "LaserScan has 7 ranges"),
    (lambda d: None, ["absent.scip"], "no such file"),
    (lambda d: None, ["absent.bag", "--height", "-1"], "argument --height: must lie in"),
    (lambda d: (d / "x.scip").write_bytes(_scip_capture()), ["x.scip", "--topic", "/s"],
     "--topic applies to bags only"),
    (lambda d: _damaged_ros1_bag(d / "damaged.bag"), ["damaged.bag"],
     "damaged.bag: not a readable ROS1/ROS2 bag (AssertionError in read_index_data)"),
])
def test_bad_input_is_one_line_no_traceback(tmp_path, capsys, make, args, words):
    make(tmp_path)
    argv = ["replay", str(tmp_path / args[0]), *args[1:]]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert words in err
    assert err.count("\n") == 1 and "Traceback" not in err


def _simulated_capture(n_learn=22, n_cross=8) -> bytes:
    """SCIP capture of a level scanner: a static wall segment, then a UAV crossing at ~6 m."""
    from swarm_relnav.laser import BeamModel, Cuboid, ScanGeometry, simulate_scan

    geom = ScanGeometry.utm30lx()
    rng = np.random.default_rng(1)
    beam = BeamModel(z_hit=0.99, z_short=0.0, z_max=0.01, z_rand=0.0)
    wall = Cuboid([0.0, 8.0, 0.0], size_m=[6.0, 0.3, 2.0])
    out = [ACK]
    for k in range(n_learn + n_cross):
        targets = [wall]
        if k >= n_learn:   # the UAV sinks through the scan plane at 4 m/s
            targets.append(Cuboid([6.0, -1.0, -0.3 + 0.1 * (k - n_learn)]))
        r = simulate_scan(geom, np.eye(3), np.zeros(3), targets, beam=beam, rng=rng).ranges_m
        mm = np.where(np.isnan(r), 1, np.rint(r * 1000)).astype(int)   # 1 = error code
        out.append(encode_data_reply(b"MD0000108001000", 25 * k, mm))
    return b"".join(out)


def test_replay_reports_a_uav_as_candidates_and_fixes_it_only_when_asked(tmp_path, capsys):
    capture = tmp_path / "uav.scip"
    capture.write_bytes(_simulated_capture())
    assert main(["replay", str(capture), "--out", str(tmp_path / "plain")]) == 0
    out = capsys.readouterr().out
    assert "30 scans from" in out and "unassociated 2], 0 fixes" in out
    assert _rows(tmp_path / "plain" / "fixes.csv") == []
    assert main(["replay", str(capture), "--publish-unassociated",
                 "--out", str(tmp_path / "out")]) == 0
    assert "2 fixes (0.067 per scan)" in capsys.readouterr().out
    fixes = _rows(tmp_path / "out" / "fixes.csv")
    assert len(fixes) == 2
    for d in fixes:
        assert float(d["range_m"]) == pytest.approx(np.hypot(6.0, 1.0), abs=0.4)
        assert float(d["bearing_deg"]) == pytest.approx(np.degrees(np.arctan2(-1, 6)), abs=3)
        assert d["target"] == "unknown" and d["method"] == "centroid"
    cands = _rows(tmp_path / "out" / "candidates.csv")
    assert [c["verdict"] for c in cands] == ["unconfirmed", "fix", "fix"]
    assert [c["scan"] for c in cands] == ["24", "25", "26"]
    for c in cands:
        assert 0.3 <= float(c["size_m"]) <= 0.9 and int(c["rays"]) >= 5
        assert float(c["range_m"]) == pytest.approx(np.hypot(6.0, 1.0), abs=0.4)
    scans = _rows(tmp_path / "out" / "scans.csv")
    assert [s["candidates"] for s in scans[24:27]] == ["1", "1", "1"]
    assert sum(int(s["fixes"]) for s in scans) == 2


def _rows(path):
    with open(path, encoding="utf-8") as fh:
        return list(csv.DictReader(fh))


def test_a_bad_message_deep_in_a_bag_keeps_every_row_before_it(tmp_path, capsys):
    """Message 3 of 5 has 7 ranges for 11 angles: one line naming it, rows 0..2 kept."""
    store = get_typestore(Stores.ROS2_HUMBLE)
    T = store.types
    with Writer(tmp_path / "bag", version=9) as w:
        conn = w.add_connection("/scan", "sensor_msgs/msg/LaserScan", typestore=store)
        for k in range(5):
            msg = T["sensor_msgs/msg/LaserScan"](
                header=T["std_msgs/msg/Header"](
                    stamp=T["builtin_interfaces/msg/Time"](sec=5 + k, nanosec=0),
                    frame_id="laser"),
                angle_min=-0.5, angle_max=0.5, angle_increment=0.1, time_increment=0.0,
                scan_time=0.025, range_min=0.1, range_max=30.0,
                ranges=np.full(7 if k == 3 else 11, 3.0, dtype=np.float32),
                intensities=np.zeros(0, dtype=np.float32))
            w.write(conn, (5 + k) * 10**9, store.serialize_cdr(msg, conn.msgtype))
    assert main(["replay", str(tmp_path / "bag"), "--out", str(tmp_path / "out")]) == 2
    cap = capsys.readouterr()
    assert "message 3" in cap.err and cap.err.count("\n") == 1
    assert "3 scans from" in cap.out
    assert [r["scan"] for r in _rows(tmp_path / "out" / "scans.csv")] == ["0", "1", "2"]
    assert _rows(tmp_path / "out" / "candidates.csv") == []
    assert (tmp_path / "out" / "scene.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_a_missing_file_prints_no_table_header(tmp_path, capsys):
    assert main(["replay", str(tmp_path / "absent.bag")]) == 2
    assert capsys.readouterr().out == ""


def test_replay_rejects_a_change_of_ray_layout(tmp_path, capsys):
    mixed = _scip_capture(2) + encode_data_reply(b"MD0000000201000", 9, [100, 200, 300])
    (tmp_path / "mixed.scip").write_bytes(mixed)
    assert main(["replay", str(tmp_path / "mixed.scip")]) == 2
    assert "scan 2 changes the ray layout" in capsys.readouterr().err


DATA = Path(__file__).parent / "data"


@pytest.mark.slow
@pytest.mark.parametrize("bag, scans, moving", [
    ("leg_tracker_demo_stationary_simple_environment.bag", 1265, False),
    ("leg_tracker_negative_2_rear_scan.bag", 435, True),
])
def test_real_bags_without_a_uav_give_candidates_and_no_fix(tmp_path, capsys, bag, scans,
                                                             moving):
    """Public bags, no UAV in view (tests/data/README.md), replayed with
    --publish-unassociated so that the likeness, motion and scene tests alone stand between a
    leg or a piece of furniture and a fix: no fix with the ground unknown (docs/laser.md,
    "Real scans"), none with the scanner's height known (below min_height_m), none without
    UAV states and without --publish-unassociated. The still scanner's leg pairs look like a
    UAV's cut only now and then (``unsteady``); the driving robot, whose pose comes from
    scan matching, sees its furniture as ``young`` or ``static``, and taken as standing
    still (``--pose still``, the replay before scan matching) it makes the fixes of
    docs/laser.md."""
    assert main(["replay", str(DATA / bag), "--out", str(tmp_path / "plain")]) == 0
    assert _rows(tmp_path / "plain" / "fixes.csv") == []
    cands = _rows(tmp_path / "plain" / "candidates.csv")
    scan_rows = _rows(tmp_path / "plain" / "scans.csv")
    assert len(scan_rows) == scans
    poses = [r["pose"] for r in scan_rows]
    if moving:
        assert poses.count("moving") > 400
    else:                                       # held at the origin, exactly
        assert set(poses) <= {"still", "lost"} and {(r["pose_x_m"], r["pose_y_m"],
                                                     r["pose_yaw_deg"]) for r in scan_rows} \
            == {("0.0", "0.0", "0.0")}
    assert {c["verdict"] for c in cands} <= {"rays", "extent", "chord", "hollow", "concave",
                                             "attached", "unconfirmed", "unassociated"}
    assert sum(c["verdict"] == "chord" for c in cands) > 1000     # legs are too narrow
    assert sum(c["verdict"] == "concave" for c in cands) > 50     # a leg behind a leg
    capsys.readouterr()
    assert main(["replay", str(DATA / bag), "--publish-unassociated",
                 "--out", str(tmp_path / "on")]) == 0
    assert ", 0 fixes (0.000 per scan)" in capsys.readouterr().out
    assert _rows(tmp_path / "on" / "fixes.csv") == []
    on = [c["verdict"] for c in _rows(tmp_path / "on" / "candidates.csv")]
    assert on.count("unsteady") >= 17
    if moving:
        assert on.count("young") > 50 and on.count("static") > 100
        assert main(["replay", str(DATA / bag), "--publish-unassociated", "--pose", "still",
                     "--out", str(tmp_path / "still")]) == 0
        assert len(_rows(tmp_path / "still" / "fixes.csv")) == 109
        capsys.readouterr()
    assert main(["replay", str(DATA / bag), "--publish-unassociated", "--height", "0.3",
                 "--out", str(tmp_path / "ground")]) == 0
    out = capsys.readouterr().out
    assert ", 0 fixes (0.000 per scan)" in out
    assert _rows(tmp_path / "ground" / "fixes.csv") == []
    verdicts = [c["verdict"] for c in _rows(tmp_path / "ground" / "candidates.csv")]
    assert len(verdicts) == len(cands) and verdicts.count("height") >= 72


@pytest.mark.slow
def test_a_person_walking_away_far_off_is_no_unassociated_fix_once_it_has_relapsed(tmp_path,
                                                                                  capsys):
    """An excerpt of a held-out bag (tests/data/README.md): a person walks up to the still
    scanner and away again, failing the chord test on the way in and out, and at 7.5-8.9 m
    passing the shape tests 17 scans (2.3 s) in a row. With the ground unknown, its chord
    failures after a pass (relapses) keep it `unsteady` (docs/laser.md, "Real scans");
    without the relapse rule it gives the 10 fixes the shape memory alone let through."""
    bag = str(DATA / "leg_tracker_positive_1_excerpt.bag")
    assert main(["replay", bag, "--publish-unassociated", "--out", str(tmp_path / "on")]) == 0
    assert "156 scans from" in capsys.readouterr().out
    assert _rows(tmp_path / "on" / "fixes.csv") == []
    on = [c["verdict"] for c in _rows(tmp_path / "on" / "candidates.csv")]
    assert on.count("unsteady") >= 30 and on.count("chord") > 80
    assert main(["replay", bag, "--publish-unassociated", "--set", "relapse_memory_s=0",
                 "--out", str(tmp_path / "off")]) == 0
    fixes = _rows(tmp_path / "off" / "fixes.csv")
    assert len(fixes) == 10
    assert all(7.0 <= float(f["range_m"]) <= 9.0 for f in fixes)


def test_fix_rows_give_range_and_bearing_in_the_scan_plane_and_x_y_in_the_first_scans_frame():
    """A scanner turned 90° left: a fix 5 m along y of the first scan's frame lies dead ahead."""
    from types import SimpleNamespace

    from agents.commands.replay import fix_rows
    from swarm_relnav.laser.scanmatch import PlanarPose

    pose = PlanarPose(1.0, 2.0, np.pi / 2, "moving", 500, 0.01)
    fix = SimpleNamespace(t=3.0, rel_g=np.array([0.0, 5.0, 0.0]), p_n=np.array([1.0, 7.0, 0.0]),
                          n_rays=9, n_scans=3, target="unknown", method="centroid", quality=1.0)
    (row,) = fix_rows(4, [fix], pose)
    assert row[:4] == (4, 3.0, 5.0, pytest.approx(0.0, abs=1e-12))
    assert row[-2:] == (1.0, 7.0)


def _ros1_bag(path, scans):
    """A ROS1 bag of LaserScans on /scan: ``scans`` is a list of dicts of message fields
    (angle_min, angle_max, angle_increment, scan_time, time_increment, ranges)."""
    from rosbags.rosbag1 import Writer as Writer1

    store = get_typestore(Stores.ROS1_NOETIC)
    T = store.types
    with Writer1(path) as w:
        conn = w.add_connection("/scan", "sensor_msgs/msg/LaserScan", typestore=store)
        for k, f in enumerate(scans):
            t_ns = 5 * 10**9 + k * 75_000_000
            msg = T["sensor_msgs/msg/LaserScan"](
                header=T["std_msgs/msg/Header"](
                    seq=k, stamp=T["builtin_interfaces/msg/Time"](sec=t_ns // 10**9,
                                                                  nanosec=t_ns % 10**9),
                    frame_id="laser"),
                angle_min=f["angle_min"], angle_max=f["angle_max"],
                angle_increment=f["angle_increment"], time_increment=f["time_increment"],
                scan_time=f["scan_time"], range_min=0.15, range_max=12.0,
                ranges=np.asarray(f["ranges"], dtype=np.float32),
                intensities=np.zeros(0, dtype=np.float32))
            w.write(conn, t_ns, store.serialize_ros1(msg, conn.msgtype))


def _rplidar_scan(scan_time, n=360, ranges=None):
    """An rplidar_ros scan: 360 rays from -pi + 1 deg to pi, the revolution timed by the
    driver (float32 fields, as on the wire)."""
    inc = np.float32(2.0 * np.pi / n)
    return {"angle_min": float(np.float32(-np.pi) + inc), "angle_max": float(np.float32(np.pi)),
            "angle_increment": float(inc), "scan_time": scan_time,
            "time_increment": scan_time / (n - 1),
            "ranges": np.full(n, 4.0) if ranges is None else ranges}


def _damaged_ros1_bag(path):
    """A ROS1 bag whose index record claims one entry more than it holds (rosbags asserts)."""
    import struct

    _ros1_bag(path, [_rplidar_scan(0.07) for _ in range(3)])
    data = bytearray(path.read_bytes())
    at = data.find(b"\x0a\x00\x00\x00count=") + 10        # the index record's entry count
    data[at:at + 4] = struct.pack("<I", struct.unpack("<I", data[at:at + 4])[0] + 1)
    path.write_bytes(bytes(data))


def test_a_scan_whose_timing_varies_keeps_its_layout_and_times_its_own_rays(tmp_path, capsys):
    """rplidar_ros reports each revolution's measured scan_time: the layout is the same,
    each scan's rays are timed by its own scan_time."""
    from swarm_relnav.laser.rosbag import read_laserscans

    times = [0.053, 0.098, 0.0728, 0.0722, 0.0735]
    _ros1_bag(tmp_path / "rp.bag", [_rplidar_scan(s) for s in times])
    scans = list(read_laserscans(tmp_path / "rp.bag"))
    assert [s.geometry.scan_period_s for s in scans] == pytest.approx(times)
    assert all(s.geometry.layout_change(scans[0].geometry) == "" for s in scans)
    for s, period in zip(scans, times, strict=True):
        assert s.ray_times_s[-1] - s.t_s == pytest.approx(period * 359 / 360)
    assert main(["replay", str(tmp_path / "rp.bag"), "--publish-unassociated"]) == 0
    assert "5 scans from" in capsys.readouterr().out


@pytest.mark.parametrize("change, words", [
    ({"angle_increment": 0.0174, "angle_max": float(np.float32(-np.pi)) + 360 * 0.0174},
     "ray step 0.9969 deg, was 1.0000"),
    ({"ranges": np.full(300, 4.0), "angle_max": float(np.float32(-np.pi) + 300 * 0.0174533)},
     "300 rays, was 360"),
])
def test_a_real_change_of_ray_layout_says_what_changed(tmp_path, capsys, change, words):
    _ros1_bag(tmp_path / "mixed.bag", [_rplidar_scan(0.07), {**_rplidar_scan(0.07), **change}])
    assert main(["replay", str(tmp_path / "mixed.bag")]) == 2
    err = capsys.readouterr().err
    assert f"scan 1 changes the ray layout ({words}" in err and err.count("\n") == 1


@pytest.mark.parametrize("n, amin, amax, kept", [
    (1147, -np.pi, np.pi, 1146),        # -pi..pi in float32: 1146 steps exceed 2 pi by 3e-7
    (360, 0.0, 6.28319, 359),           # gazebo's 0..2 pi, 2 pi written as 6.28319
    (360, -np.pi + np.pi / 180, np.pi, 360),   # rplidar_ros: -pi + 1 step..pi, no repeat
])
def test_a_last_ray_that_repeats_the_first_one_revolution_on_is_dropped(n, amin, amax, kept):
    from types import SimpleNamespace

    from swarm_relnav.laser.rosbag import scan_from_msg

    f32 = lambda x: float(np.float32(x))   # noqa: E731
    inc = f32((f32(amax) - f32(amin)) / (n - 1))
    ranges = np.arange(n, dtype=np.float32) % 7 + 1.0
    msg = SimpleNamespace(angle_min=f32(amin), angle_max=f32(amax), angle_increment=inc,
                          time_increment=0.0, scan_time=0.1, range_min=0.12, range_max=12.0,
                          ranges=ranges, intensities=np.zeros(0, np.float32),
                          header=SimpleNamespace(stamp=SimpleNamespace(sec=1, nanosec=0)))
    scan = scan_from_msg(msg)
    assert scan.geometry.n_rays == kept
    assert np.array_equal(scan.ranges_m, ranges[:kept])
    assert (kept - 1) * scan.geometry.dtheta_rad < 2.0 * np.pi


def test_rays_that_overlap_by_more_than_rounding_are_refused():
    from types import SimpleNamespace

    from swarm_relnav.laser.rosbag import BagError, scan_from_msg

    msg = SimpleNamespace(angle_min=0.0, angle_max=6.3, angle_increment=0.0175, time_increment=0.0,
                          scan_time=0.1, range_min=0.12, range_max=12.0,
                          ranges=np.ones(361, np.float32), intensities=np.zeros(0, np.float32),
                          header=SimpleNamespace(stamp=SimpleNamespace(sec=1, nanosec=0)))
    with pytest.raises(BagError, match="span more than one revolution"):
        scan_from_msg(msg, "m")
