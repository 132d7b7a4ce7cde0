"""Radio benchmarks: one multilateration fix, and one RadioSystem step of an 8-UAV swarm.

``radio_fix`` is the brief's figure: microseconds per fix from 4-6 anchors
(noisy ranges, uncertain anchors, default Gauss-Newton solver).
``radio_fix_least_squares`` times the same problems with
``MultilatConfig(solver="least_squares")`` (scipy every time), for comparison.
``radio_step_8uav`` is one `RadioSystem.step` with 4 movers and 4 anchors
(ranging, fix and RelativeFix construction for each mover), as the swarm
simulator calls it at 10 Hz.
"""

from __future__ import annotations

import itertools

import numpy as np

from agents.benchmarks import Benchmark, Row, per_call_s
from swarm_relnav.radio import (
    LeapfrogSchedule,
    MultilatConfig,
    RadioSystem,
    RangingConfig,
    RangingModel,
    multilaterate,
)

FIX_TARGET_US = 300.0


def _problems(n: int = 30):
    rng = np.random.default_rng(42)
    out = []
    for i in range(n):
        k = 4 + i % 3
        ang = np.linspace(0.0, 2 * np.pi, k, endpoint=False) + rng.uniform(0, 0.5)
        a = np.column_stack([25 * np.cos(ang), 25 * np.sin(ang), rng.uniform(-30, 0, k)])
        x = np.array([*rng.uniform(-8, 8, 2), rng.uniform(-20, -5)])
        r = np.linalg.norm(a - x, axis=1) + 0.1 * rng.standard_normal(k)
        P = np.tile(0.05**2 * np.eye(3), (k, 1, 1))
        out.append((a, r, P))
    return out


def fix_rows() -> list[Row]:
    problems = _problems()
    rows = []
    for name, cfg, target in [("radio_fix", MultilatConfig(), FIX_TARGET_US),
                              ("radio_fix_least_squares",
                               MultilatConfig(solver="least_squares"), None)]:
        cycle = itertools.cycle(problems)

        def one(cfg=cfg, cycle=cycle):
            a, r, P = next(cycle)
            return multilaterate(a, r, 0.1, P, cfg)

        us = per_call_s(one, 300) * 1e6
        rows.append(Row(name, us, "us", f"<= {target:g} us" if target else "",
                        None if target is None else us <= target))
    return rows


def _step_rows() -> list[Row]:
    uavs = [f"uav{i}" for i in range(1, 9)]
    rng = np.random.default_rng(1)
    truth = {u: np.array([*rng.uniform(-25, 25, 2), rng.uniform(-30, -3)]) for u in uavs}
    est = {u: (p, 0.05**2 * np.eye(3)) for u, p in truth.items()}
    rs = RadioSystem(LeapfrogSchedule([uavs[:4], uavs[4:]], 30.0),
                     RangingModel(RangingConfig(sigma_m=0.1, rate_hz=10.0), rng))
    clock = itertools.count()

    def one():
        return rs.step(0.1 * next(clock), truth, est)

    us = per_call_s(one, 100) * 1e6
    return [Row("radio_step_8uav", us, "us", "", None)]


def benchmarks() -> list[Benchmark]:
    return [Benchmark("radio_fix", fix_rows), Benchmark("radio_step_8uav", _step_rows)]
