"""A recorded flight through `swarm_relnav.nav.InsEkf` with GNSS outages cut in.

The filter sees only the public API (``InsEkf``, ``initialize``, ``propagate``,
``fuse_position``, ``p_n``). A log is reduced to `FlightLog`: the IMU samples
in the body frame b (forward-right-down, which is also PX4's sensor frame
after its board rotation, so no axis change is needed), the GNSS fixes as
geodetic latitude, longitude and ellipsoidal height with their reported
horizontal and vertical standard deviations, and the log's own attitude
estimate (``q_nb``, b to NED). The filter starts at ``t_start_s`` (in
flight): position and velocity from the GNSS fixes around that instant,
attitude from the log's own estimate at that instant.

Outage schedule: from the start on, every ``period_s`` the last
``outage_s`` seconds carry no fix (``[t0 + k P - D, t0 + k P)``, k = 1, 2, ...,
P the period and D the outage). During an outage the GNSS positions are
the reference (they are not fused); the drift of one outage is the largest
horizontal distance between the filter's position and a GNSS position in
it, and the figure of merit is the RMS of these maxima over the outages.
The step rate is IMU samples per second of wall time over the whole run
(propagation, fusion and the error book-keeping together).

Two input forms: a PX4 ULog (``.ulg``, read with the optional ``pyulog``
package: ``sensor_combined``, ``vehicle_gps_position`` or ``sensor_gps``,
``vehicle_attitude``) and this module's own ``.npz`` excerpt (`save_npz`).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from swarm_relnav.earth import Origin
from swarm_relnav.errors import InputError
from swarm_relnav.nav import ImuSpec, InsEkf

__all__ = [
    "FlightLog", "FlightResult", "outage_windows", "icm20602_spec", "load_flightlog",
    "save_npz", "run_flight",
]

_DEG = math.pi / 180.0
_G0 = 9.80665
# Start-up: velocity from fixes 2 s apart (their noise over 2 s against the change of
# velocity a multirotor makes in 1 s); the log's own attitude estimate is taken
# as good to about 1 deg in tilt and 5 deg in heading (consumer-grade AHRS with a compass).
_VEL_BASELINE_S = 2.0
_VEL_STD_MIN_M_S = 0.3
_ATT_STD_RAD = (1.0 * _DEG, 1.0 * _DEG, 5.0 * _DEG)
_NPZ_KEYS = ("t_imu_s", "w_ib_b", "f_b", "t_gnss_s", "lla_gnss", "gnss_std_h_m",
             "gnss_std_v_m", "t_att_s", "q_nb")


@dataclass(frozen=True)
class FlightLog:
    """The parts of a flight log the run needs, SI units (degrees only in ``lla_gnss``).

    Attributes
    ----------
    t_imu_s : (N,) IMU sample times, s, increasing.
    w_ib_b : (N, 3) angular rate, rad/s, body frame (FRD).
    f_b : (N, 3) specific force, m/s^2, body frame (FRD).
    t_gnss_s : (M,) GNSS fix times, s, same clock.
    lla_gnss : (M, 3) latitude deg, longitude deg, ellipsoidal height m.
    gnss_std_h_m, gnss_std_v_m : (M,) reported horizontal / vertical standard deviations, m.
    t_att_s : (K,) times of the log's own attitude estimate, s.
    q_nb : (K, 4) that estimate, [w, x, y, z], body to NED.
    imu_name : the IMU the log names (free text).
    """

    t_imu_s: np.ndarray
    w_ib_b: np.ndarray
    f_b: np.ndarray
    t_gnss_s: np.ndarray
    lla_gnss: np.ndarray
    gnss_std_h_m: np.ndarray
    gnss_std_v_m: np.ndarray
    t_att_s: np.ndarray
    q_nb: np.ndarray
    imu_name: str = "unknown"

    def __post_init__(self) -> None:
        n, m, k = len(self.t_imu_s), len(self.t_gnss_s), len(self.t_att_s)
        shapes = {"w_ib_b": (n, 3), "f_b": (n, 3), "lla_gnss": (m, 3), "gnss_std_h_m": (m,),
                  "gnss_std_v_m": (m,), "q_nb": (k, 4)}
        for name, shape in shapes.items():
            if np.shape(getattr(self, name)) != shape:
                raise InputError(f"flight log: {name} has shape {np.shape(getattr(self, name))}, "
                                 f"expected {shape}")
        if n < 2 or m < 2 or k < 1:
            raise InputError(f"flight log: too little data ({n} IMU, {m} GNSS, {k} attitude)")
        if np.any(np.diff(self.t_imu_s) <= 0):
            raise InputError("flight log: IMU times do not increase")
        if np.any(np.diff(self.t_gnss_s) <= 0):
            raise InputError("flight log: GNSS times do not increase")

    @property
    def imu_rate_hz(self) -> float:
        """Median IMU sample rate, Hz."""
        return float(1.0 / np.median(np.diff(self.t_imu_s)))


@dataclass(frozen=True)
class FlightResult:
    """What one run measured.

    Attributes
    ----------
    outages_s : (J, 2) start and end of each outage, s.
    max_h_err_m : (J,) largest horizontal error in each outage, m.
    drift_rms_m : RMS of ``max_h_err_m`` over the outages, m.
    fused_h_err_rms_m : horizontal RMS against the fixes just before fusing them, m.
    imu_samples : IMU samples processed.
    wall_s : wall time of the run, s.
    steps_per_s : ``imu_samples / wall_s``.
    fixes_fused, fixes_rejected : position fixes accepted / refused by the filter.
    """

    outages_s: np.ndarray
    max_h_err_m: np.ndarray
    drift_rms_m: float
    fused_h_err_rms_m: float
    imu_samples: int
    wall_s: float
    steps_per_s: float
    fixes_fused: int
    fixes_rejected: int


def outage_windows(t0_s: float, t1_s: float, outage_s: float = 30.0,
                   period_s: float = 120.0) -> np.ndarray:
    """Outages ``[t0 + k P - D, t0 + k P)``, k = 1, 2, ..., that end by ``t1_s``.

    Returns
    -------
    (J, 2) start and end times, s.
    """
    if not (0.0 < outage_s < period_s):
        raise InputError(f"need 0 < outage_s < period_s, got {outage_s} and {period_s}")
    ends = t0_s + period_s * np.arange(1, int((t1_s - t0_s) // period_s) + 1)
    return np.column_stack([ends - outage_s, ends]) if ends.size else np.zeros((0, 2))


def icm20602_spec(rate_hz: float) -> ImuSpec:
    """TDK InvenSense ICM-20602, consumer-grade MEMS (Pixhawk 4, Cube Orange, ...).

    Data-sheet figures (ICM-20602 data sheet DS-000176, rev. 1.0, tables 1
    and 2, as recalled; the sheet itself could not be re-read from this
    machine): gyro rate noise spectral density 0.004 deg/s/sqrt(Hz), initial
    zero-rate offset +-1 deg/s; accelerometer noise spectral density
    100 ug/sqrt(Hz), initial zero-g offset +-25 mg. The sheet gives no
    in-run bias stability; 0.005 deg/s and 0.5 mg with a 100 s correlation
    time are assumptions typical for this class of part (Allan-variance
    figures published for MPU-6000/ICM-206xx parts lie at a few to tens of
    deg/h and tenths of mg). The turn-on figures are the +-bounds taken as
    one sigma, a cautious reading.
    """
    return ImuSpec(
        rate_hz=rate_hz,
        gyro_arw_rad_sqrt_s=0.004 * _DEG,
        accel_vrw_m_s_sqrt_s=100e-6 * _G0,
        gyro_bias_instability_rad_s=0.005 * _DEG,
        accel_bias_instability_m_s2=0.5e-3 * _G0,
        gyro_bias_corr_time_s=100.0,
        accel_bias_corr_time_s=100.0,
        gyro_turn_on_bias_rad_s=1.0 * _DEG,
        accel_turn_on_bias_m_s2=25e-3 * _G0,
    )


def save_npz(log: FlightLog, path: str | Path) -> None:
    """Write ``log`` as this module's ``.npz`` excerpt (the keys of `FlightLog`)."""
    np.savez_compressed(path, imu_name=np.array(log.imu_name),
                        **{k: getattr(log, k) for k in _NPZ_KEYS})


def _load_npz(path: Path) -> FlightLog:
    with np.load(path) as z:
        missing = [k for k in _NPZ_KEYS if k not in z.files]
        if missing:
            raise InputError(f"{path}: missing arrays {', '.join(missing)}")
        return FlightLog(**{k: np.asarray(z[k], dtype=float) for k in _NPZ_KEYS},
                         imu_name=str(z["imu_name"]) if "imu_name" in z.files else "unknown")


def _load_ulog(path: Path) -> FlightLog:
    try:
        from pyulog import ULog
    except ImportError as exc:
        raise InputError(f"{path}: reading ULog needs the optional package pyulog "
                         "(pip install pyulog)") from exc
    ulog = ULog(str(path), ["sensor_combined", "vehicle_gps_position", "sensor_gps",
                            "vehicle_attitude"])
    topics = {d.name: d.data for d in ulog.data_list if d.multi_id == 0}
    for need in ("sensor_combined", "vehicle_attitude"):
        if need not in topics:
            raise InputError(f"{path}: no {need} topic")
    gps = topics.get("vehicle_gps_position", topics.get("sensor_gps"))
    if gps is None:
        raise InputError(f"{path}: no vehicle_gps_position or sensor_gps topic")
    sc = topics["sensor_combined"]
    t_imu = sc["timestamp"] * 1e-6
    w = np.column_stack([sc[f"gyro_rad[{i}]"] for i in range(3)])
    f = np.column_stack([sc[f"accelerometer_m_s2[{i}]"] for i in range(3)])
    if "accelerometer_timestamp_relative" in sc:
        t_imu = t_imu + 0.5 * sc["accelerometer_timestamp_relative"] * 1e-6
    keep = np.concatenate([[True], np.diff(t_imu) > 0])
    fix_ok = gps["fix_type"] >= 3
    if "latitude_deg" in gps:
        lat, lon = gps["latitude_deg"], gps["longitude_deg"]
        h = gps["altitude_ellipsoid_m"]
    else:
        lat, lon = gps["lat"] * 1e-7, gps["lon"] * 1e-7
        h = gps["alt_ellipsoid"] * 1e-3
    att = topics["vehicle_attitude"]
    hw = ulog.msg_info_dict.get("ver_hw", "unknown")
    return FlightLog(
        t_imu_s=t_imu[keep], w_ib_b=w[keep], f_b=f[keep],
        t_gnss_s=gps["timestamp"][fix_ok] * 1e-6,
        lla_gnss=np.column_stack([lat, lon, h])[fix_ok],
        gnss_std_h_m=np.asarray(gps["eph"], dtype=float)[fix_ok],
        gnss_std_v_m=np.asarray(gps["epv"], dtype=float)[fix_ok],
        t_att_s=att["timestamp"] * 1e-6,
        q_nb=np.column_stack([att[f"q[{i}]"] for i in range(4)]),
        imu_name=f"board {hw}",
    )


def load_flightlog(path: str | Path) -> FlightLog:
    """A `FlightLog` from a PX4 ULog (``.ulg``) or this module's ``.npz`` excerpt."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: no such file")
    if path.suffix.lower() == ".npz":
        return _load_npz(path)
    if path.suffix.lower() == ".ulg":
        return _load_ulog(path)
    raise InputError(f"{path}: unknown log format (expected .ulg or .npz)")


def gnss_positions_n(log: FlightLog, origin: Origin) -> np.ndarray:
    """GNSS fixes in n (NED at ``origin``), m: (M, 3)."""
    return np.array([origin.lla_to_n(lat * _DEG, lon * _DEG, h) for lat, lon, h in log.lla_gnss])


def run_flight(log: FlightLog, t_start_s: float | None = None, outage_s: float = 30.0,
               period_s: float = 120.0, imu: ImuSpec | None = None) -> FlightResult:
    """Run the filter on ``log`` from ``t_start_s`` (default: 10 s after the first fix).

    The origin of n is the first GNSS fix at or after the start. Velocity
    at the start is the difference of the fixes about 1 s either side, its
    standard deviation that of two differenced fixes (floor 0.3 m/s).
    """
    t_start = float(log.t_gnss_s[0] + 10.0 if t_start_s is None else t_start_s)
    i0 = int(np.searchsorted(log.t_gnss_s, t_start))
    if i0 < 1 or i0 >= len(log.t_gnss_s) - 1:
        raise InputError(f"start time {t_start} s is not inside the GNSS record")
    lat0, lon0, h0 = log.lla_gnss[i0]
    origin = Origin(lat_deg=float(lat0), lon_deg=float(lon0), h_m=float(h0))
    p_gnss = gnss_positions_n(log, origin)
    cov = np.zeros((len(p_gnss), 3, 3))
    cov[:, 0, 0] = cov[:, 1, 1] = np.maximum(log.gnss_std_h_m, 0.1) ** 2
    cov[:, 2, 2] = np.maximum(log.gnss_std_v_m, 0.1) ** 2
    k0 = int(np.searchsorted(log.t_imu_s, log.t_gnss_s[i0]))
    t0 = float(log.t_imu_s[k0])
    ia = max(int(np.searchsorted(log.t_gnss_s, log.t_gnss_s[i0] - _VEL_BASELINE_S / 2)), 0)
    ib = min(int(np.searchsorted(log.t_gnss_s, log.t_gnss_s[i0] + _VEL_BASELINE_S / 2)),
             len(log.t_gnss_s) - 1)
    dt_v = float(log.t_gnss_s[ib] - log.t_gnss_s[ia])
    v0 = (p_gnss[ib] - p_gnss[ia]) / dt_v
    # Two independent fixes differenced: sigma_v = sqrt(2) sigma_p / dt, per axis.
    vel_std = np.sqrt(2.0) * np.array([log.gnss_std_h_m[ia], log.gnss_std_h_m[ia],
                                       log.gnss_std_v_m[ia]]) / dt_v
    j = min(int(np.searchsorted(log.t_att_s, t0)), len(log.t_att_s) - 1)
    q0 = log.q_nb[j] / np.linalg.norm(log.q_nb[j])
    spec = imu or icm20602_spec(round(log.imu_rate_hz))
    ekf = InsEkf(imu=spec, origin_lla=origin)
    ekf.initialize(t0, p_gnss[i0], v0, q0, pos_std_m=[log.gnss_std_h_m[i0]] * 2
                   + [log.gnss_std_v_m[i0]], vel_std_m_s=np.maximum(vel_std, _VEL_STD_MIN_M_S),
                   att_std_rad=_ATT_STD_RAD)
    outages = outage_windows(t0, float(log.t_imu_s[-1]), outage_s, period_s)
    if not outages.size:
        raise InputError(f"the log ends {log.t_imu_s[-1] - t0:.0f} s after the start, "
                         f"before the first outage is over ({period_s:g} s)")
    max_err = np.zeros(len(outages))
    fused_sq, fused_n = 0.0, 0
    g = i0 + 1
    n_gnss = len(log.t_gnss_s)
    t_imu, w_all, f_all = log.t_imu_s, log.w_ib_b, log.f_b
    wall0 = time.perf_counter()
    ekf.propagate(t0, w_all[k0], f_all[k0])
    for k in range(k0 + 1, len(t_imu)):
        t = float(t_imu[k])
        ekf.propagate(t, w_all[k], f_all[k])
        while g < n_gnss and log.t_gnss_s[g] <= t:
            tg = float(log.t_gnss_s[g])
            e_h = float(np.hypot(*(ekf.p_n[:2] - p_gnss[g, :2])))
            o = np.flatnonzero((outages[:, 0] <= tg) & (tg < outages[:, 1]))
            if o.size:
                max_err[o[0]] = max(max_err[o[0]], e_h)
            else:
                fused_sq += e_h * e_h
                fused_n += 1
                ekf.fuse_position(tg, p_gnss[g], cov[g])
            g += 1
    wall = time.perf_counter() - wall0
    n = len(t_imu) - k0
    return FlightResult(
        outages_s=outages, max_h_err_m=max_err,
        drift_rms_m=float(np.sqrt(np.mean(max_err**2))) if max_err.size else math.nan,
        fused_h_err_rms_m=math.sqrt(fused_sq / fused_n) if fused_n else math.nan,
        imu_samples=n, wall_s=wall, steps_per_s=n / wall if wall > 0 else math.inf,
        fixes_fused=ekf.fused_count, fixes_rejected=ekf.rejected_count,
    )
