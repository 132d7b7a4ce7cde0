"""A peer in another language: fixes encoded by a real JavaScript msgpack encoder.

`@msgpack/msgpack` (from the npm registry, run under Node) writes integral doubles such
as ``0.0`` as msgpack integers. The wire contract takes any integer where a float64 is
expected; these tests publish the encoder's own bytes through a Zenoh router and fuse
them in a UAV's filter.
"""

from __future__ import annotations

import os
import queue
import shutil
import struct
import subprocess
from pathlib import Path

import msgpack
import numpy as np
import pytest
import zenoh

from swarm_relnav.aiding import AidingConfig, AidingManager
from swarm_relnav.nav import ImuSpec, InsEkf
from swarm_relnav.wire import RelativeFix, decode
from tests.conftest import wait_until

JS = Path(__file__).parent / "js"
G_M_S2 = 9.81


def _node_ready() -> None:
    """Install the npm packages of tests/js once; skip (fail in CI) without Node."""
    if shutil.which("node") is None or shutil.which("npm") is None:
        if os.environ.get("CI") == "true":
            pytest.fail("node and npm are needed for the JavaScript interop tests")
        pytest.skip("node/npm not installed: JavaScript interop tests need them")
    if not (JS / "node_modules" / "@msgpack" / "msgpack").is_dir():
        subprocess.run(["npm", "install", "--no-audit", "--no-fund", "--silent"], cwd=JS,
                       check=True, timeout=300)


def js_fixes(count: int, t0_s: float, dt_s: float, p_n) -> list[bytes]:
    """``count`` fixes of ``p_n`` (m) from t0_s every dt_s, encoded by @msgpack/msgpack."""
    _node_ready()
    out = subprocess.run(["node", str(JS / "encode_fix.mjs"), str(count), repr(t0_s),
                          repr(dt_s), *map(repr, p_n)], check=True, capture_output=True,
                         timeout=60).stdout
    payloads = []
    while out:
        (n,) = struct.unpack(">I", out[:4])
        payloads.append(out[4:4 + n])
        out = out[4 + n:]
    assert len(payloads) == count
    return payloads


def test_integral_doubles_arrive_as_integers_and_decode_as_floats() -> None:
    (raw,) = js_fixes(1, 12.0, 0.0, (1.0, -2.0, 0.0))
    d = msgpack.unpackb(raw)
    # The encoder really wrote integers: otherwise this test would prove nothing.
    assert type(d["t"]) is int and type(d["quality"]) is int
    assert {type(x) for x in d["p_n"]} == {int}
    assert {type(x) for x in d["cov_n"]} == {int, float}
    fix = decode(raw, RelativeFix)
    assert type(fix.t) is float and fix.t == 12.0 and fix.quality == 1.0
    np.testing.assert_array_equal(fix.p_n, [1.0, -2.0, 0.0])
    np.testing.assert_array_equal(fix.cov_n, np.diag([0.04, 0.04, 0.09]))
    assert fix.p_n.dtype == np.float64 and fix.kind == "camera" and fix.src == "jscam1"


def test_js_encoded_fixes_through_a_router_are_fused_by_a_uav(relnav_router) -> None:
    """A hovering UAV, its filter started 0.3 m off, fuses a JavaScript camera's fixes
    (the plugin's router; two plain client sessions of it)."""
    true_p_n = (2.0, 1.0, -5.0)
    payloads = js_fixes(20, 1.0, 0.1, true_p_n)
    key = "relnav/default/fix/camera/jscam1/uav1"
    inbox: queue.Queue = queue.Queue()
    with zenoh.open(relnav_router.client_config()) as uav_side, \
            zenoh.open(relnav_router.client_config()) as js_side:
        sub = uav_side.declare_subscriber(key, lambda s: inbox.put(bytes(s.payload)))
        pub = js_side.declare_publisher(key)
        wait_until(lambda: pub.matching_status.matching, 10.0, "the UAV's subscriber to match")
        for raw in payloads:
            pub.put(raw)
        wait_until(lambda: inbox.qsize() == len(payloads), 10.0, "every fix to arrive")
        sub.undeclare()
    received = [inbox.get_nowait() for _ in payloads]
    assert received == payloads            # the encoder's bytes, unchanged

    ekf = InsEkf(imu=ImuSpec.adis16488(), origin_lla=(52.27, 10.53, 80.0))
    ekf.initialize(0.0, np.add(true_p_n, (0.3, 0.0, 0.0)), [0, 0, 0], [1, 0, 0, 0],
                   pos_std_m=0.5, vel_std_m_s=0.05, att_std_rad=0.01)
    mgr = AidingManager(ekf, AidingConfig(kinds=("camera",)), own_id="uav1")
    actions = []
    imu_dt_s = 0.005
    k = 0
    for raw in received:
        fix = decode(raw, RelativeFix)
        while ekf.t < fix.t - 1e-9:
            k += 1
            ekf.propagate(k * imu_dt_s, [0.0, 0.0, 0.0], [0.0, 0.0, -G_M_S2])
        actions.append(mgr.on_fix(fix).action)
    assert mgr.mode == "camera"
    assert actions.count("fused") >= len(payloads) - 2   # the first ones select the mode
    assert np.linalg.norm(ekf.p_n - true_p_n) < 0.1      # pulled from 0.3 m onto the fixes
