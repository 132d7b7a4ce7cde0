"""MAVLink benchmarks (DESIGN §6).

``mavlink_encode``: what the bridge does for one ODOMETRY tick: a
`NavEstimate` to ODOMETRY fields (body velocity, Euler-angle and velocity
covariance, 21-element triangles), pymavlink encode and pack (MAVLink 2,
unsigned; the bridge packs ODOMETRY with `MavlinkLink.send_odometry`, the same
bytes without pymavlink's message object), and one ``sendto`` over a ``udpout:``
loopback socket to a bound UDP socket that is not read (the kernel drops what
overflows, which does not cost the sender). ``mavlink_encode_signed``: the same
with MAVLink 2 signing.

The end-to-end ``fix_to_mavlink`` row (a fix published on Zenoh by another
process, fused, ODOMETRY sent) needs the bus and the EKF and is added with them.
"""

from __future__ import annotations

import socket

import numpy as np

from agents.benchmarks import Benchmark, Row, per_call_s
from swarm_relnav.mavlink import MavlinkLink, NavEstimate
from swarm_relnav.mavlink import messages as mm
from swarm_relnav.rotation import euler_to_quat

_KEY = bytes(range(32))


def _estimate() -> NavEstimate:
    a = np.random.default_rng(3).normal(size=(3, 3))
    P = a @ a.T + np.eye(3)
    return NavEstimate(t_s=123.456, p_n=[10.0, -5.0, -12.0], v_n=[3.0, 4.0, -0.5],
                       q_nb=euler_to_quat(0.05, -0.1, 1.2), w_ib_b=[0.01, 0.02, 0.5],
                       P_pos_n=0.04 * P, P_vel_n=0.01 * P, P_att_n=1e-5 * P, P_w_b=1e-8 * P,
                       reset_counter=2, aiding="laser", since_fix_s=0.3)


def _encode_send_us(key: bytes | None) -> float:
    sink = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sink.bind(("127.0.0.1", 0))
    port = sink.getsockname()[1]
    est = _estimate()
    with MavlinkLink(f"udpout:127.0.0.1:{port}", 1, 197, key=key) as link:
        def tick() -> None:
            link.send(link.tx.odometry_encode(**mm.odometry_fields(est)))

        s = per_call_s(tick, 2000)
    sink.close()
    return s * 1e6


def _rows() -> list[Row]:
    return [Row("mavlink_encode", _encode_send_us(None), "us", "", None),
            Row("mavlink_encode_signed", _encode_send_us(_KEY), "us", "", None)]


def benchmarks() -> list[Benchmark]:
    return [Benchmark("mavlink_encode", _rows)]
