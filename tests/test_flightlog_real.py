"""The flight-log tool on ArduPilot DataFlash logs: the reader, a real flight, the peer.

The real flight (erlerobot/logs ``pxf/copter/5-12-2014/218.BIN``, see
tests/data/README.md) carries no licence, so it is not in the repository;
the test that runs it skips, naming where to get it, when it is absent.
"""

from __future__ import annotations

import dataclasses
import math
import os
import struct
from pathlib import Path

import numpy as np
import pytest

from agents.flightlog import load_flightlog, mpu9250_spec, run_flight
from swarm_relnav.rotation import euler_to_quat

REAL_LOG = Path(os.environ.get(
    "SWARM_RELNAV_FLIGHTLOG_BIN",
    Path(__file__).parent / "data" / "flightlog" / "erlerobot_pxf_copter_5-12-2014_218.BIN"))
# The flight is airborne from about 75 s to 390 s of log time; 90 s is 4 m up.
REAL_START_S = 90.0

_HEAD = b"\xa3\x95"
_FMT_TYPE = 128
# DataFlash format characters used here and their struct codes (little-endian, packed).
_STRUCT = {"B": "B", "I": "I", "f": "f", "d": "d", "n": "4s", "N": "16s", "Z": "64s"}


def _struct(fmt: str) -> str:
    return "<" + "".join(_STRUCT[c] for c in fmt)


def _fmt(msg_type: int, name: str, fmt: str, columns: str) -> bytes:
    length = 3 + struct.calcsize(_struct(fmt))
    return _HEAD + struct.pack("<B" + _struct("BBnNZ")[1:], _FMT_TYPE, msg_type, length,
                               name.encode(), fmt.encode(), columns.encode())


def _msg(msg_type: int, fmt: str, *values) -> bytes:
    return _HEAD + struct.pack("<B" + _struct(fmt)[1:], msg_type, *values)


def write_dataflash(path: Path) -> dict:
    """A small ArduPilot DataFlash log in the older layout (TimeMS, GPS.T): what it holds."""
    imu_fmt, gps_fmt, att_fmt = "Iffffff", "BfddfI", "Ifff"
    out = [_fmt(_FMT_TYPE, "FMT", "BBnNZ", "Type,Length,Name,Format,Columns"),
           _fmt(129, "MSG", "Z", "Message"),
           _fmt(130, "IMU", imu_fmt, "TimeMS,GyrX,GyrY,GyrZ,AccX,AccY,AccZ"),
           _fmt(131, "GPS", gps_fmt, "Status,HDop,Lat,Lng,Alt,T"),
           _fmt(132, "ATT", att_fmt, "TimeMS,Roll,Pitch,Yaw"),
           _msg(129, "Z", b"ArduCopter V3.3-dev (test)")]
    t_imu_ms = np.arange(1000, 3000, 20)
    imu = np.column_stack([np.full(t_imu_ms.size, 0.01), np.zeros(t_imu_ms.size),
                           np.full(t_imu_ms.size, -0.02), np.full(t_imu_ms.size, 0.3),
                           np.zeros(t_imu_ms.size), np.full(t_imu_ms.size, -9.8)])
    for t, row in zip(t_imu_ms, imu, strict=True):
        out.append(_msg(130, imu_fmt, int(t), *row))
        if t % 200 == 0:
            # A fix without 3D (status 2) is dropped.
            out.append(_msg(131, gps_fmt, 3 if t != 1400 else 2, 1.2, 42.8537 + t * 1e-8,
                            -2.645, 520.0, int(t) + 10))
        if t % 100 == 0:
            out.append(_msg(132, att_fmt, int(t), 2.0, -1.5, 194.0))
    path.write_bytes(b"".join(out))
    return {"t_imu_s": t_imu_ms * 1e-3, "imu": imu}


def test_dataflash_log_reads_in_si_with_hdop_accuracies(tmp_path):
    pytest.importorskip("pymavlink")
    path = tmp_path / "flight.BIN"
    wrote = write_dataflash(path)
    log = load_flightlog(path)
    np.testing.assert_allclose(log.t_imu_s, wrote["t_imu_s"])
    np.testing.assert_allclose(log.w_ib_b, wrote["imu"][:, :3], rtol=1e-6)
    np.testing.assert_allclose(log.f_b, wrote["imu"][:, 3:], rtol=1e-6)
    assert log.imu_rate_hz == pytest.approx(50.0)
    # GPS time stamps are the boot clock GPS.T (ms); the status-2 fix is gone.
    assert len(log.t_gnss_s) == 9 and 1.41 not in np.round(log.t_gnss_s, 2).tolist()
    assert log.t_gnss_s[0] == pytest.approx(1.01)
    np.testing.assert_allclose(log.lla_gnss[0], [42.8537 + 1000e-8, -2.645, 520.0])
    np.testing.assert_allclose(log.gnss_std_h_m, 1.2 * 1.5, rtol=1e-6)
    np.testing.assert_allclose(log.gnss_std_v_m, 2 * 1.2 * 1.5, rtol=1e-6)
    q = euler_to_quat(*np.radians([2.0, -1.5, 194.0]))
    np.testing.assert_allclose(log.q_nb[0], q, atol=1e-6)
    assert "ArduCopter V3.3-dev" in log.imu_name


@pytest.fixture(scope="module")
def real_log():
    pytest.importorskip("pymavlink")
    if not REAL_LOG.is_file():
        pytest.skip(f"{REAL_LOG} absent: the public log erlerobot/logs "
                    "pxf/copter/5-12-2014/218.BIN has no licence to ship it; "
                    "tests/data/README.md says where to get it")
    return load_flightlog(REAL_LOG)


def test_real_flight_drift_and_the_body_frame(real_log):
    assert real_log.imu_rate_hz == pytest.approx(50.0, rel=1e-3)
    spec = mpu9250_spec(50.0)
    res = run_flight(real_log, t_start_s=REAL_START_S, imu=spec)
    assert res.outages_s.shape == (2, 2)
    assert res.fixes_rejected == 0
    # Between outages the estimate sits within the fixes' own scatter (HDOP 1.3-1.6 x 1.5 m).
    assert res.fused_h_err_rms_m < 4.0
    # The bound is 30 % above the drift this log gives from this start (docs/flightlog.md).
    assert res.drift_rms_m < 40.0
    assert max(res.max_h_err_m) < 51.0
    flu = dataclasses.replace(real_log, w_ib_b=real_log.w_ib_b * [1, -1, -1],
                              f_b=real_log.f_b * [1, -1, -1])
    assert run_flight(flu, t_start_s=REAL_START_S, imu=spec).drift_rms_m > 3 * res.drift_rms_m


@pytest.mark.slow
def test_peer_runs_on_the_same_flight_and_outages():
    pytest.importorskip("pyins")
    from agents.flightlog_peer import run_pyins
    from tests.test_flightlog import circling_flight

    # 50 Hz (every fourth sample of the 200 Hz rates) and one 15 s outage in 60 s keep
    # pyins' per-sample Python under a minute.
    full = circling_flight(80.0, seed=1)
    flight = dataclasses.replace(full, t_imu_s=full.t_imu_s[::4], w_ib_b=full.w_ib_b[::4],
                                 f_b=full.f_b[::4])
    spec = mpu9250_spec(flight.imu_rate_hz)
    ours = run_flight(flight, imu=spec, outage_s=15.0, period_s=60.0)
    peer = run_pyins(flight, spec, outage_s=15.0, period_s=60.0)
    np.testing.assert_array_equal(peer.outages_s, ours.outages_s)
    assert peer.fixes_fused == ours.fixes_fused + ours.fixes_rejected
    assert math.isfinite(peer.drift_rms_m) and peer.drift_rms_m < 30.0
    assert peer.steps_per_s > 0
