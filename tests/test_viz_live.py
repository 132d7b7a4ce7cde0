"""The live view driven by the Foxglove WebSocket protocol's own JavaScript client
(`@foxglove/ws-protocol` under Node, tests/js/client.mjs): `sim --foxglove` streaming a run,
and `view` bridging a Zenoh key space. Skipped, with the reason, where Node or npm is absent."""

from __future__ import annotations

import json
import shutil
import socket
import subprocess
import threading

import numpy as np
import pytest

from agents.cli import main as cli_main
from swarm_relnav.bus import RelnavBus, zenoh_config
from swarm_relnav.wire import NavState, RelativeFix
from tests.conftest import AGENTS, REPO, ChildProcess, free_tcp_port

JS = REPO / "tests" / "js"

pytestmark = [pytest.mark.processes, pytest.mark.slow]


@pytest.fixture(scope="module")
def node_client():
    """The command line of the JS client; `npm install` in tests/js if not done yet."""
    node, npm = shutil.which("node"), shutil.which("npm")
    if node is None or npm is None:
        pytest.skip("node and npm are needed to run the @foxglove/ws-protocol client")
    if not (JS / "node_modules" / "@foxglove" / "ws-protocol").is_dir():
        subprocess.run([npm, "install", "--no-audit", "--no-fund"], cwd=JS, check=True,
                       timeout=300)
    return [node, str(JS / "client.mjs")]


def run_client(cmd: list[str], url: str, topics: list[str], n_min: int,
               timeout_s: float) -> tuple[int, dict]:
    p = subprocess.run([*cmd, url, ",".join(topics), str(n_min), str(int(timeout_s * 1000))],
                       capture_output=True, text=True, timeout=timeout_s + 30)
    return p.returncode, json.loads(p.stdout.strip().splitlines()[-1])


def test_sim_foxglove_streams_the_run_to_the_protocols_client(node_client, tmp_path):
    """Given `sim --foxglove` at 4x, the client sees the channels advertised with their
    schemas, subscribes and receives poses, transforms, σ series and fusion records."""
    sim = ChildProcess([*AGENTS, "sim", "paper_circle", "--out", str(tmp_path), "--no-plots",
                        "--no-trace", "--foxglove", "--port", "0", "--speed", "4"])
    try:
        url = sim.expect(r"foxglove: (ws://\S+)", timeout_s=60).group(1)
        topics = ["/tf", "/uav1/pose", "/uavs", "/ugv1/scan", "/uav1/sigma", "/uav1/fusion"]
        rc, got = run_client(node_client, url, topics, 3, 60)
    finally:
        sim.kill()
    assert rc == 0, got["counts"]
    adv = {c["topic"]: (c["schemaName"], c["encoding"]) for c in got["advertised"]}
    assert adv["/tf"] == ("foxglove.FrameTransform", "protobuf")
    assert adv["/ugv1/scan"] == ("foxglove.LaserScan", "protobuf")
    assert adv["/uav1/sigma"] == ("relnav.Series", "json")
    assert got["firstJson"]["/uav1/sigma"]["std_3d_m"] > 0
    assert got["firstJson"]["/uav1/fusion"]["kind"] == "laser"


def test_view_bridges_zenoh_messages_to_the_protocols_client(node_client):
    """Given `view` listening on loopback and a plain bus publishing a UAV's state and
    camera fixes, the client receives them on the view's channels."""
    port = free_tcp_port()
    view = ChildProcess([*AGENTS, "view", "--port", "0", "--listen", f"tcp/127.0.0.1:{port}"])
    stop = threading.Event()
    try:
        url = view.expect(r"view: (ws://\S+) swarm default", timeout_s=60).group(1)
        bus = RelnavBus.open(zenoh_config(mode="peer", connect=[f"tcp/127.0.0.1:{port}"]))

        def publish() -> None:
            seq = 0
            while not stop.wait(0.05):
                t = 0.05 * seq
                bus.publish(NavState(
                    "uav1", seq, t, "uav", np.array([t, 0.0, -5.0]), np.zeros(3),
                    np.array([1.0, 0.0, 0.0, 0.0]), np.full(3, 0.2), "camera"))
                bus.publish(RelativeFix(
                    "cam1", seq, t, "camera", "uav1", np.array([t, 0.0, -5.0]),
                    np.diag([0.04, 0.04, 0.09]), np.array([t, 0.0, -5.0]), np.zeros(3), 1, 1,
                    0.9))
                seq += 1

        pub = threading.Thread(target=publish, daemon=True)
        pub.start()
        try:
            rc, got = run_client(node_client, url, ["/uav1/pose", "/uav1/sigma", "/fixes",
                                                    "/tf"], 5, 60)
        finally:
            stop.set()
            pub.join()
            bus.close()
    finally:
        view.kill()
    assert rc == 0, got["counts"]
    adv = {c["topic"]: c["schemaName"] for c in got["advertised"]}
    assert adv["/uav1/pose"] == "foxglove.PoseInFrame" and adv["/fixes"] == "foxglove.SceneUpdate"
    assert got["firstJson"]["/uav1/sigma"]["std_n_m"] == pytest.approx(0.2)



def test_a_taken_port_is_a_one_line_error(capsys, tmp_path):
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        port = s.getsockname()[1]
        assert cli_main(["view", "--port", str(port)]) == 2
        assert cli_main(["sim", "--foxglove", "--port", str(port), "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 2 and all(f"--port {port}" in line for line in err)
    assert not (tmp_path / "metrics.json").exists()
