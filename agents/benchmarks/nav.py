"""Navigation-core benchmarks: INS + EKF covariance step, position fusion; each also with
two active source-bias states (the filter a UAV runs with a radio and a rover's laser)."""

from __future__ import annotations

import statistics
import time

import numpy as np

from swarm_relnav.ekf import bias_layout, bias_slots
from swarm_relnav.nav import ImuSpec, InsEkf

from . import Benchmark, Row

_ORIGIN = (52.27, 10.53, 80.0)


#: Declared shared covariances of the two sources of the "_2src" rows, m^2.
_B = (np.diag([0.01, 0.01, 0.04]), np.diag([0.0025, 0.0025, 0.0025]))


def _filter(rate_hz: float, n_sources: int = 0) -> InsEkf:
    ekf = InsEkf(ImuSpec.adis16488(rate_hz), _ORIGIN, layout=bias_layout(n_sources))
    ekf.initialize(0.0, [0.0, 0.0, -5.0], [5.0, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0],
                   pos_std_m=0.5, vel_std_m_s=0.1, att_std_rad=0.01,
                   extra_std=dict.fromkeys(bias_slots(ekf.layout), 0.0))
    for slot, B, tau in zip(bias_slots(ekf.layout), _B, (30.0, 5.0), strict=False):
        ekf.start_bias(0.0, slot, B, tau)
    return ekf


def _imu(n: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    w = rng.normal(0.0, 0.05, (n, 3))
    f = rng.normal(0.0, 0.2, (n, 3)) + np.array([0.0, 0.0, -9.81])
    return w, f


def propagate_rows(n_sources: int = 0, name: str = "ekf_propagate") -> list[Row]:
    rate_hz, n, repeats = 2460.0, 20000, 5
    w, f = _imu(n)
    rates = []
    for _ in range(repeats):
        ekf = _filter(rate_hz, n_sources)
        t0 = time.perf_counter()
        for k in range(n):
            ekf.propagate((k + 1) / rate_hz, w[k], f[k])
        rates.append(n / (time.perf_counter() - t0))
    med = statistics.median(rates)
    return [Row(name, med, "steps/s", ">= 30000", med >= 30000.0)]


def _fuse(n_sources: int = 0, name: str = "ekf_fuse_position") -> list[Row]:
    rate_hz, n = 200.0, 3000
    w, f = _imu(n, seed=1)
    ekf = _filter(rate_hz, n_sources)
    slots = bias_slots(ekf.layout) or (None,)
    rng = np.random.default_rng(2)
    R = np.diag([0.04, 0.04, 0.09])
    dts = []
    for k in range(n):
        t = (k + 1) / rate_hz
        ekf.propagate(t, w[k], f[k])
        z = ekf.p_n + rng.normal(0.0, 0.2, 3)
        t0 = time.perf_counter()
        ekf.fuse_position(t, z, R, bias=slots[k % len(slots)])
        dts.append(time.perf_counter() - t0)
    med = statistics.median(dts) * 1e6
    return [Row(name, med, "us", "<= 100", med <= 100.0)]


def benchmarks() -> list[Benchmark]:
    return [Benchmark("ekf_propagate", propagate_rows), Benchmark("ekf_fuse_position", _fuse),
            Benchmark("ekf_propagate_2src", lambda: propagate_rows(2, "ekf_propagate_2src")),
            Benchmark("ekf_fuse_position_2src", lambda: _fuse(2, "ekf_fuse_position_2src"))]
