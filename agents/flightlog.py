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

Three input forms: a PX4 ULog (``.ulg``, read with the optional ``pyulog``
package: ``sensor_combined``, ``vehicle_gps_position`` or ``sensor_gps``,
``vehicle_attitude``), an ArduPilot DataFlash log (``.bin``, read with the
optional ``pymavlink``: ``IMU``, ``GPS``, ``ATT``) and this module's own
``.npz`` excerpt (`save_npz`).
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
from swarm_relnav.rotation import euler_to_quat

__all__ = [
    "FlightLog", "FlightResult", "FlightStart", "flight_start", "outage_windows",
    "icm20602_spec", "mpu9250_spec", "load_flightlog", "save_npz", "run_flight",
]

_DEG = math.pi / 180.0
_G0 = 9.80665
# Start-up: velocity from fixes 2 s apart (their noise over 2 s against the change of
# velocity a multirotor makes in 1 s); the log's own attitude estimate is taken
# as good to about 1 deg in tilt and 5 deg in heading (consumer-grade AHRS with a compass).
_VEL_BASELINE_S = 2.0
_VEL_STD_MIN_M_S = 0.3
_ATT_STD_RAD = (1.0 * _DEG, 1.0 * _DEG, 5.0 * _DEG)
# ArduPilot logs no GNSS accuracy before its GPA message; HDOP times a user
# equivalent range error stands in (u-blox single-frequency receivers, open sky).
_UERE_M = 1.5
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


def mpu9250_spec(rate_hz: float) -> ImuSpec:
    """InvenSense MPU-9250, consumer-grade MEMS (PXF, Navio2, early Pixhawk-class boards).

    Data-sheet figures (MPU-9250 product specification PS-MPU-9250A-01,
    rev. 1.1, tables 1 and 2, as recalled; not re-read from this machine):
    gyro rate noise spectral density 0.01 deg/s/sqrt(Hz), accelerometer
    300 ug/sqrt(Hz). ArduPilot removes the gyro offsets it measures at boot
    and the accelerometer offsets and scales of the user's six-position
    calibration before it logs ``IMU``, so the turn-on terms here are the
    residuals, assumed 0.1 deg/s and 10 mg (the sheet's +-5 deg/s and
    +-60 mg are the uncalibrated part); in-run 0.01 deg/s and 1 mg with a
    100 s correlation time are assumptions for this class of part.
    """
    return ImuSpec(
        rate_hz=rate_hz,
        gyro_arw_rad_sqrt_s=0.01 * _DEG,
        accel_vrw_m_s_sqrt_s=300e-6 * _G0,
        gyro_bias_instability_rad_s=0.01 * _DEG,
        accel_bias_instability_m_s2=1e-3 * _G0,
        gyro_bias_corr_time_s=100.0,
        accel_bias_corr_time_s=100.0,
        gyro_turn_on_bias_rad_s=0.1 * _DEG,
        accel_turn_on_bias_m_s2=10e-3 * _G0,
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


def _load_dataflash(path: Path) -> FlightLog:
    try:
        from pymavlink import mavutil
    except ImportError as exc:
        raise InputError(f"{path}: reading an ArduPilot log needs the optional package "
                         "pymavlink (pip install pymavlink)") from exc
    imu, gps, att, firmware = [], [], [], "unknown firmware"
    log = mavutil.mavlink_connection(str(path))
    while (msg := log.recv_match(type=["IMU", "GPS", "ATT", "MSG"])) is not None:
        d = msg.to_dict()
        kind = d["mavpackettype"]
        # Boot-clock stamps: TimeUS in newer logs, TimeMS before; GPS.T is the boot
        # time (ms) at which older firmware logged the fix (GPS.TimeMS is GPS time there).
        if kind == "MSG":
            if "Copter" in d["Message"] or "Plane" in d["Message"] or "Rover" in d["Message"]:
                firmware = d["Message"].strip()
        elif kind == "IMU" and d.get("I", 0) == 0:
            t = d["TimeUS"] * 1e-6 if "TimeUS" in d else d["TimeMS"] * 1e-3
            imu.append((t, d["GyrX"], d["GyrY"], d["GyrZ"], d["AccX"], d["AccY"], d["AccZ"]))
        elif kind == "GPS" and d.get("I", 0) == 0 and d["Status"] >= 3:
            t = d["TimeUS"] * 1e-6 if "TimeUS" in d else d["T"] * 1e-3
            gps.append((t, d["Lat"], d["Lng"], d["Alt"], d["HDop"]))
        elif kind == "ATT":
            t = d["TimeUS"] * 1e-6 if "TimeUS" in d else d["TimeMS"] * 1e-3
            att.append((t, d["Roll"], d["Pitch"], d["Yaw"]))
    if not imu or not gps or not att:
        raise InputError(f"{path}: needs IMU, GPS (3D fix) and ATT messages, has "
                         f"{len(imu)}, {len(gps)} and {len(att)}")
    imu_a, gps_a, att_a = np.array(imu), np.array(gps), np.array(att)
    keep = np.concatenate([[True], np.diff(imu_a[:, 0]) > 0])
    keep_g = np.concatenate([[True], np.diff(gps_a[:, 0]) > 0])
    gps_a = gps_a[keep_g]
    std_h = np.maximum(gps_a[:, 4], 1.0) * _UERE_M
    return FlightLog(
        t_imu_s=imu_a[keep, 0], w_ib_b=imu_a[keep, 1:4], f_b=imu_a[keep, 4:7],
        t_gnss_s=gps_a[:, 0], lla_gnss=gps_a[:, 1:4],
        gnss_std_h_m=std_h, gnss_std_v_m=2.0 * std_h,
        t_att_s=att_a[:, 0],
        q_nb=np.array([euler_to_quat(*np.radians(a)) for a in att_a[:, 1:4]]),
        imu_name=f"ArduPilot log, {firmware}",
    )


def load_flightlog(path: str | Path) -> FlightLog:
    """A `FlightLog` from a PX4 ULog (``.ulg``), an ArduPilot DataFlash log (``.bin``)
    or this module's ``.npz`` excerpt.

    An ArduPilot log's heights are above mean sea level (``GPS.Alt``), not
    ellipsoidal: a constant offset for the run. Its fixes' standard
    deviations are HDOP times 1.5 m horizontally, twice that vertically.
    """
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: no such file")
    if path.suffix.lower() == ".npz":
        return _load_npz(path)
    if path.suffix.lower() == ".ulg":
        return _load_ulog(path)
    if path.suffix.lower() == ".bin":
        return _load_dataflash(path)
    raise InputError(f"{path}: unknown log format (expected .ulg, .bin or .npz)")


def gnss_positions_n(log: FlightLog, origin: Origin) -> np.ndarray:
    """GNSS fixes in n (NED at ``origin``), m: (M, 3)."""
    return np.array([origin.lla_to_n(lat * _DEG, lon * _DEG, h) for lat, lon, h in log.lla_gnss])


@dataclass(frozen=True)
class FlightStart:
    """Where and how a run on ``log`` starts; the peer comparison starts from the same.

    Attributes
    ----------
    origin : origin of n (NED), the first GNSS fix at or after the start.
    p_gnss_n : (M, 3) every GNSS fix in n, m.
    cov_gnss_n : (M, 3, 3) their covariances, m^2.
    i0 : index of the first fix (the start fix).
    k0 : index of the first IMU sample at or after it.
    t0_s : that sample's time, s.
    v0_n : (3,) start velocity, m/s, n.
    vel_std_m_s : (3,) its standard deviation, m/s.
    q0_nb : (4,) start attitude, b to NED.
    outages_s : (J, 2) outage windows, s.
    """

    origin: Origin
    p_gnss_n: np.ndarray
    cov_gnss_n: np.ndarray
    i0: int
    k0: int
    t0_s: float
    v0_n: np.ndarray
    vel_std_m_s: np.ndarray
    q0_nb: np.ndarray
    outages_s: np.ndarray

    def outage_of(self, t_s: float) -> int:
        """Index of the outage holding ``t_s``, or -1."""
        o = np.flatnonzero((self.outages_s[:, 0] <= t_s) & (t_s < self.outages_s[:, 1]))
        return int(o[0]) if o.size else -1


def flight_start(log: FlightLog, t_start_s: float | None = None, outage_s: float = 30.0,
                 period_s: float = 120.0) -> FlightStart:
    """The start of a run at ``t_start_s`` (default: 10 s after the first fix).

    The origin of n is the first GNSS fix at or after the start. Velocity
    at the start is the difference of the fixes about 1 s either side, its
    standard deviation that of two differenced fixes (floor 0.3 m/s); the
    attitude is the log's own estimate at the first IMU sample.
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
    outages = outage_windows(t0, float(log.t_imu_s[-1]), outage_s, period_s)
    if not outages.size:
        raise InputError(f"the log ends {log.t_imu_s[-1] - t0:.0f} s after the start, "
                         f"before the first outage is over ({period_s:g} s)")
    return FlightStart(origin=origin, p_gnss_n=p_gnss, cov_gnss_n=cov, i0=i0, k0=k0, t0_s=t0,
                       v0_n=v0, vel_std_m_s=np.maximum(vel_std, _VEL_STD_MIN_M_S),
                       q0_nb=log.q_nb[j] / np.linalg.norm(log.q_nb[j]), outages_s=outages)


def run_flight(log: FlightLog, t_start_s: float | None = None, outage_s: float = 30.0,
               period_s: float = 120.0, imu: ImuSpec | None = None) -> FlightResult:
    """Run the filter on ``log`` from ``t_start_s`` (see `flight_start`).

    ``imu`` defaults to `icm20602_spec` at the log's IMU rate.
    """
    st = flight_start(log, t_start_s, outage_s, period_s)
    spec = imu or icm20602_spec(round(log.imu_rate_hz))
    ekf = InsEkf(imu=spec, origin_lla=st.origin)
    i0, k0, p_gnss = st.i0, st.k0, st.p_gnss_n
    ekf.initialize(st.t0_s, p_gnss[i0], st.v0_n, st.q0_nb,
                   pos_std_m=[log.gnss_std_h_m[i0]] * 2 + [log.gnss_std_v_m[i0]],
                   vel_std_m_s=st.vel_std_m_s, att_std_rad=_ATT_STD_RAD)
    max_err = np.zeros(len(st.outages_s))
    fused_sq, fused_n = 0.0, 0
    g = i0 + 1
    n_gnss = len(log.t_gnss_s)
    t_imu, w_all, f_all = log.t_imu_s, log.w_ib_b, log.f_b
    wall0 = time.perf_counter()
    ekf.propagate(st.t0_s, w_all[k0], f_all[k0])
    for k in range(k0 + 1, len(t_imu)):
        t = float(t_imu[k])
        ekf.propagate(t, w_all[k], f_all[k])
        while g < n_gnss and log.t_gnss_s[g] <= t:
            tg = float(log.t_gnss_s[g])
            e_h = float(np.hypot(*(ekf.p_n[:2] - p_gnss[g, :2])))
            o = st.outage_of(tg)
            if o >= 0:
                max_err[o] = max(max_err[o], e_h)
            else:
                fused_sq += e_h * e_h
                fused_n += 1
                ekf.fuse_position(tg, p_gnss[g], st.cov_gnss_n[g])
            g += 1
    wall = time.perf_counter() - wall0
    n = len(t_imu) - k0
    return FlightResult(
        outages_s=st.outages_s, max_h_err_m=max_err,
        drift_rms_m=float(np.sqrt(np.mean(max_err**2))) if max_err.size else math.nan,
        fused_h_err_rms_m=math.sqrt(fused_sq / fused_n) if fused_n else math.nan,
        imu_samples=n, wall_s=wall, steps_per_s=n / wall if wall > 0 else math.inf,
        fixes_fused=ekf.fused_count, fixes_rejected=ekf.rejected_count,
    )
