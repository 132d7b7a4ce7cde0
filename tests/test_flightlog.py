"""The flight-log tool: outage schedule, frames, drift on a flight of known truth, the CLI."""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest

from agents.cli import main
from agents.flightlog import (
    FlightLog,
    gnss_positions_n,
    icm20602_spec,
    load_flightlog,
    outage_windows,
    run_flight,
    save_npz,
)
from swarm_relnav.earth import Origin
from swarm_relnav.errors import InputError
from swarm_relnav.imu import ImuErrorModel, ideal_imu_batch
from swarm_relnav.rotation import dcm_to_quat
from swarm_relnav.sim.trajectory import CircleClimb

ORIGIN = Origin(52.27, 10.53, 80.0)
RATE_HZ = 200.0
GNSS_STD_H_M, GNSS_STD_V_M = 0.5, 0.8


def circling_flight(duration_s: float, seed: int) -> FlightLog:
    """A 120 m circle at 8 m/s, 30 m up, ICM-20602 errors, GNSS at 5 Hz with reported noise.

    It is what `FlightLog` holds of a real log: FRD body rates and specific
    forces, GNSS fixes as degrees and ellipsoidal height, the attitude (b to
    NED) at 10 Hz.
    """
    traj = CircleClimb(radius_m=120.0, speed_m_s=8.0, height0_m=30.0, climb_rate_m_s=0.0)
    t = np.arange(int(duration_s * RATE_HZ) + 1) / RATE_HZ
    w_b, f_b = ideal_imu_batch(traj, ORIGIN, t)
    w_b, f_b = ImuErrorModel(icm20602_spec(RATE_HZ), np.random.default_rng(seed)).corrupt_batch(
        t, w_b, f_b)
    rng = np.random.default_rng(seed + 100)
    t_g = t[::40]
    p_g = traj.p_n(t_g) + rng.normal(size=(t_g.size, 3)) * [GNSS_STD_H_M, GNSS_STD_H_M,
                                                            GNSS_STD_V_M]
    lla = np.array([ORIGIN.n_to_lla(p) for p in p_g])
    lla[:, :2] = np.degrees(lla[:, :2])
    t_a = t[::20]
    q = np.array([dcm_to_quat(C) for C in traj.C_nb(t_a)])
    return FlightLog(t, w_b, f_b, t_g, lla, np.full(t_g.size, GNSS_STD_H_M),
                     np.full(t_g.size, GNSS_STD_V_M), t_a, q, "synthetic ICM-20602")


@pytest.fixture(scope="module")
def flight() -> FlightLog:
    return circling_flight(260.0, seed=4)


def test_outages_cut_the_last_30_s_of_every_2_minutes():
    w = outage_windows(10.0, 375.0)
    assert w.tolist() == [[100.0, 130.0], [220.0, 250.0], [340.0, 370.0]]
    assert outage_windows(0.0, 119.0).shape == (0, 2)
    with pytest.raises(InputError):
        outage_windows(0.0, 500.0, outage_s=130.0)


def test_gnss_fixes_land_in_ned_at_the_origin():
    # 0.001 deg of latitude north and of longitude east of the origin, 10 m up: meridian and
    # prime-vertical arcs at 52.27 deg (WGS84 radii of curvature).
    lat0 = math.radians(52.27)
    e2 = 6.69437999014e-3
    s = 1.0 - e2 * math.sin(lat0) ** 2
    R_N = 6378137.0 * (1.0 - e2) / s**1.5
    R_E = 6378137.0 / math.sqrt(s)
    log = dataclasses.replace(
        circling_flight(1.0, seed=1),
        lla_gnss=np.array([[52.27, 10.53, 80.0], [52.271, 10.531, 90.0]] * 3)[:5],
        t_gnss_s=np.arange(5.0), gnss_std_h_m=np.ones(5), gnss_std_v_m=np.ones(5),
    )
    p = gnss_positions_n(log, ORIGIN)
    assert np.allclose(p[0], 0.0, atol=1e-6)
    d = math.radians(0.001)
    np.testing.assert_allclose(p[1], [R_N * d, R_E * math.cos(lat0) * d, -10.0], atol=0.02)


def test_drift_over_outages_is_bounded_and_the_body_frame_matters(flight):
    res = run_flight(flight)
    assert res.outages_s.shape == (2, 2)
    assert res.fixes_rejected == 0
    # Between outages the filter tracks the fixes to their own noise level.
    assert res.fused_h_err_rms_m < 2.0 * GNSS_STD_H_M * math.sqrt(2.0)
    # The bound is twice the worst RMS drift of seeds 1-4 over the outages, still far
    # below what a frame error gives.
    assert res.drift_rms_m < 22.0
    flu = dataclasses.replace(flight, w_ib_b=flight.w_ib_b * [1, -1, -1],
                              f_b=flight.f_b * [1, -1, -1])
    assert run_flight(flu).drift_rms_m > 100.0


def test_cli_runs_the_npz_excerpt(flight, tmp_path, capsys):
    path = tmp_path / "flight.npz"
    save_npz(flight, path)
    again = load_flightlog(path)
    assert again.imu_name == flight.imu_name
    np.testing.assert_array_equal(again.f_b, flight.f_b)
    out = tmp_path / "run"
    assert main(["flightlog", str(path), "--out", str(out)]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["outages"] == 2
    assert summary["drift_rms_m"] < 22.0
    assert summary["steps_per_s"] > 0
    assert (out / "outages.csv").read_text().count("\n") == 3
    assert "drift (RMS over 2 outages" in capsys.readouterr().out


def test_bad_logs_exit_2_naming_the_file(tmp_path, capsys):
    assert main(["flightlog", str(tmp_path / "none.npz")]) == 2
    assert "none.npz" in capsys.readouterr().err
    junk = tmp_path / "junk.npz"
    np.savez(junk, t_imu_s=np.arange(3.0))
    assert main(["flightlog", str(junk)]) == 2
    assert "missing arrays" in capsys.readouterr().err
    txt = tmp_path / "log.txt"
    txt.write_text("x")
    assert main(["flightlog", str(txt)]) == 2
