"""Test peer: a fake autopilot streaming HIGHRES_IMU from a simulated trajectory.

Its clock is ``time.time() - epoch + clock_offset_s`` (so the true offset to
the swarm clock ``time.time() - epoch`` is ``clock_offset_s``). It answers
TIMESYNC requests with that clock, sends HEARTBEAT at 1 Hz, HIGHRES_IMU at
``--rate`` Hz and ATTITUDE at ``--attitude-rate`` Hz, for ``--duration`` s
(``duration x rate`` IMU samples; the last of them is the last message it sends).
Scenarios (FRD body, NED, no Earth rate):

- stationary: level, at rest: w_ib_b = 0, f_b = [0, 0, -g].
- turn: level circle at speed V = 5 m/s with yaw rate r = 0.5 rad/s, yaw
  psi = r (t - t0): w_ib_b = [0, 0, r], f_b = [0, V r, -g] (centripetal).

With ``--position-rate`` it also sends GLOBAL_POSITION_INT of the turn's
circle, p_n = (V / r) [sin psi, 1 - cos psi, 0] + [0, 0, -2] m, about the
swarm origin ``--origin LAT_DEG LON_DEG H_M`` (MSL height = h - ``--geoid-m``).

Prints ``{"ready": true}`` when its socket is open and at the end one JSON
object with the scenario parameters and every sample sent
([t_autopilot_s, wx, wy, wz, fx, fy, fz]).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time

os.environ["MAVLINK20"] = "1"

import numpy as np  # noqa: E402
from pymavlink import mavutil  # noqa: E402

from swarm_relnav.earth import Origin  # noqa: E402

G = 9.80665
V_M_S = 5.0
R_RAD_S = 0.5


def imu_at(scenario: str) -> tuple[list[float], list[float]]:
    if scenario == "stationary":
        return [0.0, 0.0, 0.0], [0.0, 0.0, -G]
    return [0.0, 0.0, R_RAD_S], [0.0, V_M_S * R_RAD_S, -G]


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--url", required=True)
    ap.add_argument("--scenario", choices=("stationary", "turn"), required=True)
    ap.add_argument("--rate", type=float, default=200.0)
    ap.add_argument("--attitude-rate", type=float, default=50.0)
    ap.add_argument("--duration", type=float, required=True)
    ap.add_argument("--epoch", type=float, required=True)
    ap.add_argument("--clock-offset-s", type=float, required=True)
    ap.add_argument("--position-rate", type=float, default=0.0)
    ap.add_argument("--origin", type=float, nargs=3, default=(52.2, 10.5, 80.0))
    ap.add_argument("--geoid-m", type=float, default=0.0)
    args = ap.parse_args()

    def clock_s() -> float:
        return time.time() - args.epoch + args.clock_offset_s

    conn = mavutil.mavlink_connection(args.url, dialect="common", source_system=1,
                                      source_component=1)
    mav = conn.mav
    print(json.dumps({"ready": True}), flush=True)
    t0_mono = time.monotonic()
    t0_ap = clock_s()
    sent = []
    k_imu = k_att = k_hb = k_pos = 0
    origin = Origin(*args.origin)
    n_imu = int(round(args.duration * args.rate))
    while k_imu < n_imu:
        now = time.monotonic() - t0_mono
        while True:
            m = conn.recv_match(blocking=False)
            if m is None:
                break
            if m.get_type() == "TIMESYNC" and m.tc1 == 0:
                mav.timesync_send(int(clock_s() * 1e9), m.ts1)
        if now >= k_att / args.attitude_rate:
            t_ap = clock_s()
            yaw = R_RAD_S * (t_ap - t0_ap) if args.scenario == "turn" else 0.0
            yaw = math.atan2(math.sin(yaw), math.cos(yaw))
            mav.attitude_send(int(round(t_ap * 1e3)) % 2**32, 0.0, 0.0, yaw, 0.0, 0.0,
                              imu_at(args.scenario)[0][2])
            k_att += 1
        if args.position_rate > 0 and now >= k_pos / args.position_rate:
            t_ap = clock_s()
            psi = R_RAD_S * (t_ap - t0_ap)
            p_n = np.array([V_M_S / R_RAD_S * math.sin(psi),
                            V_M_S / R_RAD_S * (1 - math.cos(psi)), -2.0])
            v_local = origin.C_n_local(p_n).T @ (V_M_S * np.array([math.cos(psi), math.sin(psi),
                                                                    0.0]))
            lat, lon, h = origin.n_to_lla(p_n)
            mav.global_position_int_send(
                int(round(t_ap * 1e3)) % 2**32, round(math.degrees(lat) * 1e7),
                round(math.degrees(lon) * 1e7), round((h - args.geoid_m) * 1e3), 2000,
                *(int(round(c * 100)) for c in v_local), round(math.degrees(psi) * 100) % 36000)
            k_pos += 1
        if now >= k_hb:
            mav.heartbeat_send(2, 12, 0, 0, 4)  # MAV_TYPE_QUADROTOR, MAV_AUTOPILOT_PX4
            k_hb += 1
        # IMU last, and the loop ends on the last one: once it is in, everything is.
        if now >= k_imu / args.rate:
            t_ap = clock_s()
            w, f = imu_at(args.scenario)
            mav.highres_imu_send(int(round(t_ap * 1e6)), f[0], f[1], f[2], w[0], w[1], w[2],
                                 0.2, 0.0, 0.4, 1013.0, 0.0, 0.0, 25.0, 0x3F | 0x1FC0)
            sent.append([round(t_ap * 1e6) * 1e-6, *w, *f])
            k_imu += 1
        time.sleep(0.0005)
    conn.close()
    print(json.dumps({"scenario": args.scenario, "t0_ap": t0_ap, "v_m_s": V_M_S,
                      "r_rad_s": R_RAD_S, "sent": sent}), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
