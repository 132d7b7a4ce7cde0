"""The peer filter on the same flight: nmayorov/pyins, as published on PyPI (``python-ins``).

`run_pyins` runs ``pyins.filters.run_feedback_filter`` (its loosely coupled
error-state EKF with feedback) on a `agents.flightlog.FlightLog` with the
same start (`agents.flightlog.flight_start`: instant, position, velocity and
its standard deviation, attitude and its 1 deg level / 5 deg azimuth
standard deviations), the same fixes outside the same outages, and sensor
models built from the same `ImuSpec`: bias standard deviation = turn-on and
in-run combined, noise = angle / velocity random walk, bias walk =
``sqrt(2 sigma^2 / tau)`` (the driving noise of the Gauss-Markov in-run bias,
Maybeck 1979, eq. 4-114, taken as a random walk). Its position measurement
takes one standard deviation for all fixes and axes: the median of the
fixes' horizontal ones.

The drift is measured as for ours: the horizontal distance, at the first IMU
sample at or after each fix in an outage, between the filter's position and
the fix; the RMS over outages of each outage's largest. The step rate counts
the IMU samples from the start over the wall time of pyins' increment
computation and filter run together.

pyins is an optional extra (``pip install .[peer]``); importing this module
without it works, running it raises `InputError`.
"""

from __future__ import annotations

import math
import time

import numpy as np

from agents.flightlog import FlightLog, FlightResult, flight_start
from swarm_relnav.errors import InputError
from swarm_relnav.nav import ImuSpec
from swarm_relnav.rotation import quat_to_euler

__all__ = ["run_pyins"]

_LEVEL_SD_DEG, _AZIMUTH_SD_DEG = 1.0, 5.0


def _model(turn_on: float, instability: float, tau_s: float, noise: float):
    from pyins.inertial_sensor import EstimationModel

    return EstimationModel(bias_sd=math.hypot(turn_on, instability), noise=noise,
                           bias_walk=math.sqrt(2.0 * instability**2 / tau_s))


def run_pyins(log: FlightLog, imu: ImuSpec, t_start_s: float | None = None,
              outage_s: float = 30.0, period_s: float = 120.0) -> FlightResult:
    """pyins' feedback EKF on ``log`` with our start, outages and IMU figures.

    ``fixes_fused`` counts the fixes handed to pyins (it has no innovation
    gate: ``fixes_rejected`` is 0). ``fused_h_err_rms_m`` is read from pyins'
    trajectory at the first IMU sample at or after each fused fix, which may
    already hold that fix's correction: it is not ours' pre-fusion figure.
    """
    try:
        import pandas as pd
        from pyins import filters, measurements, strapdown, util
    except ImportError as exc:
        raise InputError("the peer run needs the optional package python-ins "
                         "(pip install python-ins)") from exc
    st = flight_start(log, t_start_s, outage_s, period_s)
    k0, i0 = st.k0, st.i0
    t_imu = log.t_imu_s[k0:]
    imu_df = pd.DataFrame(np.hstack([log.w_ib_b[k0:], log.f_b[k0:]]), index=t_imu,
                          columns=util.GYRO_COLS + util.ACCEL_COLS)
    roll, pitch, yaw = np.degrees(quat_to_euler(st.q0_nb))
    lat0, lon0, h0 = log.lla_gnss[i0]
    pva = pd.Series({"lat": lat0, "lon": lon0, "alt": h0, "VN": st.v0_n[0],
                     "VE": st.v0_n[1], "VD": st.v0_n[2], "roll": roll, "pitch": pitch,
                     "heading": yaw % 360.0}, name=st.t0_s)
    t_g = log.t_gnss_s
    use = ((np.arange(len(t_g)) > i0) & (t_g <= t_imu[-1])
           & np.array([st.outage_of(float(t)) < 0 for t in t_g]))
    fixes = pd.DataFrame(log.lla_gnss[use], index=t_g[use], columns=["lat", "lon", "alt"])
    position = measurements.Position(fixes, float(np.median(log.gnss_std_h_m[use])))
    wall0 = time.perf_counter()
    increments = strapdown.compute_increments_from_imu(imu_df, "rate")
    out = filters.run_feedback_filter(
        pva, float(log.gnss_std_h_m[i0]), float(np.max(st.vel_std_m_s)), _LEVEL_SD_DEG,
        _AZIMUTH_SD_DEG, increments,
        gyro_model=_model(imu.gyro_turn_on_bias_rad_s, imu.gyro_bias_instability_rad_s,
                          imu.gyro_bias_corr_time_s, imu.gyro_arw_rad_sqrt_s),
        accel_model=_model(imu.accel_turn_on_bias_m_s2, imu.accel_bias_instability_m_s2,
                           imu.accel_bias_corr_time_s, imu.accel_vrw_m_s_sqrt_s),
        measurements=[position])
    wall = time.perf_counter() - wall0
    traj = out.trajectory
    t_traj = traj.index.to_numpy(dtype=float)
    lla_traj = traj[["lat", "lon", "alt"]].to_numpy(dtype=float)
    max_err = np.zeros(len(st.outages_s))
    fused_sq, fused_n = 0.0, 0
    for g in range(i0 + 1, len(t_g)):
        k = int(np.searchsorted(t_traj, t_g[g]))
        if k >= len(t_traj):
            break
        lat, lon, h = lla_traj[k]
        p = st.origin.lla_to_n(math.radians(lat), math.radians(lon), h)
        e_h = float(np.hypot(*(p[:2] - st.p_gnss_n[g, :2])))
        o = st.outage_of(float(t_g[g]))
        if o >= 0:
            max_err[o] = max(max_err[o], e_h)
        else:
            fused_sq += e_h * e_h
            fused_n += 1
    n = len(t_imu)
    return FlightResult(
        outages_s=st.outages_s, max_h_err_m=max_err,
        drift_rms_m=float(np.sqrt(np.mean(max_err**2))),
        fused_h_err_rms_m=math.sqrt(fused_sq / fused_n) if fused_n else math.nan,
        imu_samples=n, wall_s=wall, steps_per_s=n / wall if wall > 0 else math.inf,
        fixes_fused=int(use.sum()), fixes_rejected=0,
    )
