"""`sim --mcap` and `agent --mcap`: the Foxglove channels recorded to MCAP, read back with the
independent `mcap` reader (and `mcap-protobuf-support` to decode the protobuf messages
from the schemas in the file); the agent's ``--rosbag2`` beside it."""

from __future__ import annotations

import json
import re
import sys
import time
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore

from agents.cli import main as cli_main
from swarm_relnav.laser import ScanGeometry
from swarm_relnav.sim.trace import read_trace
from tests.conftest import AGENTS, REPO, ChildProcess, free_tcp_port, short_paper

FOXGLOVE_TOPICS = {
    "/tf": "foxglove.FrameTransform", "/scene": "foxglove.SceneUpdate",
    "/uavs": "foxglove.SceneUpdate", "/fixes": "foxglove.SceneUpdate",
    "/log": "foxglove.Log", "/ugv1/scan": "foxglove.LaserScan",
    "/ugv1/pose": "foxglove.PoseInFrame", "/uav1/pose": "foxglove.PoseInFrame",
    "/uav1/path": "foxglove.PosesInFrame", "/uav1/truth/pose": "foxglove.PoseInFrame",
    "/uav1/truth/path": "foxglove.PosesInFrame", "/uav1/ins/pose": "foxglove.PoseInFrame",
    "/uav1/ins/path": "foxglove.PosesInFrame",
}
JSON_TOPICS = {"/uav1/sigma": "relnav.Series", "/uav1/error": "relnav.Series",
               "/uav1/fusion": "relnav.Fusion", "/uav1/aiding": "relnav.Aiding",
               "/uav1/health": "relnav.Health", "/ugv1/health": "relnav.Health"}


def read_mcap(path: Path):
    """(topic -> (schema name, encoding), Counter of topics, log times in file order,
    JSON messages by topic)."""
    with path.open("rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        chans = {c.topic: (summary.schemas[c.schema_id].name, c.message_encoding)
                 for c in summary.channels.values()}
        for c in summary.channels.values():
            assert summary.schemas[c.schema_id].data, c.topic
        counts, times, js = Counter(), [], {}
        for _, ch, m in reader.iter_messages(log_time_order=False):
            counts[ch.topic] += 1
            times.append(m.log_time)
            if ch.message_encoding == "json":
                js.setdefault(ch.topic, []).append(json.loads(m.data))
    return chans, counts, np.array(times), js


def decoded(path: Path, topics: list[str]):
    with path.open("rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        return [(ch.topic, msg) for _, ch, _, msg in reader.iter_decoded_messages(topics=topics)]


@pytest.fixture(scope="module")
def sim_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("sim_mcap")
    assert cli_main(["sim", "paper_circle", "--out", str(out), "--no-plots",
                     "--mcap", str(out / "run.mcap")]) == 0
    return out


def test_sim_mcap_has_every_channel_with_its_schema(sim_run):
    chans, counts, _, _ = read_mcap(sim_run / "run.mcap")
    for topic, schema in FOXGLOVE_TOPICS.items():
        assert chans.get(topic) == (schema, "protobuf"), topic
    for topic, schema in JSON_TOPICS.items():
        assert chans.get(topic) == (schema, "json"), topic
    assert all(counts[t] > 0 for t in chans)


def test_sim_mcap_counts_match_the_run_and_log_times_are_swarm_time(sim_run):
    """One pose per UAV sample, one scan per sweep, one fusion record per fix the UAV
    handled; log times never go back and stay within the run."""
    _, counts, times, js = read_mcap(sim_run / "run.mcap")
    doc = json.loads((sim_run / "metrics.json").read_text())
    tr = read_trace(sim_run)
    assert counts["/uav1/pose"] == counts["/uav1/truth/pose"] == len(tr.uavs["uav1"])
    assert counts["/uav1/sigma"] == counts["/uav1/error"] == len(tr.uavs["uav1"])
    assert counts["/ugv1/scan"] == doc["ugvs"]["ugv1"]["scans"]
    fusion = js["/uav1/fusion"]
    assert len(fusion) == len(tr.fusion["uav1"])
    fused = doc["uavs"]["uav1"]["fixes_fused"]["laser"]
    assert sum(r["status"] == "fused" for r in fusion) == fused
    assert np.all(np.diff(times) >= 0)
    assert times[0] >= 0 and times[-1] <= doc["sim_duration_s"] * 1e9
    err = max(r["err_3d_m"] for r in js["/uav1/error"])
    assert err == pytest.approx(doc["uavs"]["uav1"]["pos_err_max_m"], rel=1e-12)
    modes = [r["mode"] for r in js["/uav1/aiding"]]
    assert modes == [m for _, m in doc["uavs"]["uav1"]["aiding_timeline"]][:len(modes)]


def test_sim_mcap_messages_decode_in_their_frames(sim_run):
    """Decoded from the file's own schemas: the world frame above n, scans in the scanner
    frame, a fused fix's ellipsoid sized 2·3σ along the covariance's axes."""
    msgs = decoded(sim_run / "run.mcap", ["/tf", "/ugv1/scan", "/fixes"])
    tfs = [m for t, m in msgs if t == "/tf"]
    assert (tfs[0].parent_frame_id, tfs[0].child_frame_id) == ("enu", "n")
    children = {m.child_frame_id for m in tfs}
    assert {"uav1", "ugv1", "ugv1/scanner", "uav1/truth"} <= children
    scans = [m for t, m in msgs if t == "/ugv1/scan"]
    assert {s.frame_id for s in scans} == {"ugv1/scanner"}
    g = ScanGeometry.paper()
    assert len(scans[0].ranges) == g.n_rays
    assert scans[0].start_angle == g.theta1_rad
    fused = [e for t, m in msgs if t == "/fixes" for e in m.entities
             if {kv.key: kv.value for kv in e.metadata}["status"] == "fused"]
    assert fused
    ell = fused[0].spheres[1]
    size = np.array([ell.size.x, ell.size.y, ell.size.z])
    assert np.all(size > 0) and np.all(size < 5.0)


def test_agent_records_its_own_channels_and_bag(tmp_path):
    """A UAV agent alone (no fixes reach it) records its pose, truth, sigma and health to
    MCAP, and its odometry to a ROS 2 bag stamped with the given epoch plus swarm time.
    The run lasts 10 wall seconds from an epoch 4 s ahead: an agent that takes longer
    than that to start on a loaded machine joins late and still records most of it."""
    sc = short_paper(tmp_path, 60.0, 1)
    f = tmp_path / "uav1.mcap"
    epoch = round(time.time() + 4, 3)
    pr = ChildProcess([*AGENTS, "agent", "uav", "--scenario", str(sc), "--id", "uav1",
                       "--speed", "6", "--listen", f"tcp/127.0.0.1:{free_tcp_port()}",
                       "--epoch", f"{epoch:.3f}", "--mcap", str(f), "--rosbag2",
                       str(tmp_path / "bag")])
    pr.expect(r"agent uav1 done", timeout_s=60)
    assert pr.wait(20) == 0
    chans, counts, times, js = read_mcap(f)
    for topic in ("/tf", "/uav1/pose", "/uav1/truth/pose", "/uav1/sigma", "/uav1/error",
                  "/uavs", "/uav1/health"):
        assert topic in chans, topic
    assert counts["/uav1/pose"] == counts["/uav1/error"] > 50
    assert np.all(np.diff(times) >= 0)
    with AnyReader([tmp_path / "bag"], default_typestore=get_typestore(Stores.ROS2_HUMBLE)) as r:
        odom = [r.deserialize(raw, c.msgtype) for c, _, raw in r.messages()
                if c.topic == "/uav1/odom"]
    t_s = [m["t_s"] for m in js["/uav1/error"]]
    assert len(odom) == len(t_s)
    for o, t in zip(odom, t_s, strict=True):
        assert o.header.stamp.sec + o.header.stamp.nanosec * 1e-9 == pytest.approx(epoch + t,
                                                                                   abs=2e-6)


def test_mcap_without_the_sdk_is_a_one_line_error(tmp_path, monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "foxglove", None)      # import foxglove fails
    rc = cli_main(["sim", "paper_circle", "--out", str(tmp_path), "--mcap",
                   str(tmp_path / "x.mcap")])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1
    assert "pip install 'swarm-relnav[viz]'" in err[0] and "--mcap" in err[0]
    assert not (tmp_path / "metrics.json").exists()


def test_shipped_layout_is_the_generated_one_and_names_recorded_topics(sim_run):
    """docs/foxglove-layout.json is `agents.viz.layout.layout()`, and every topic its panels
    read is a channel of a sim recording."""
    from agents.viz.layout import layout

    shipped = json.loads((REPO / "docs" / "foxglove-layout.json").read_text(encoding="utf-8"))
    assert shipped == json.loads(layout().to_json())
    chans, _, _, _ = read_mcap(sim_run / "run.mcap")
    text = json.dumps(shipped)
    named = set(re.findall(r'"(/[a-z0-9_/]+?)(?:\.[a-z0-9_]+)?"', text))
    assert {"/log", "/uavs", "/uav1/error", "/uav1/sigma", "/uav1/fusion"} <= named
    assert named <= set(chans), named - set(chans)
