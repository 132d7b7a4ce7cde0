"""Run functions for campaign tests, in a module of their own: every run's process imports
the module of its run function, so it stays light (no pytest, no test module)."""

from __future__ import annotations

import os
import signal

import numpy as np

from agents.campaign import execute_run
from swarm_relnav.sim.metrics import UavMetrics, build_metrics, build_series


def fake_run(task):
    """A run without the simulator: seed-dependent metrics of one UAV, 5 s of series."""
    if task.seed == 13:
        raise RuntimeError("seed 13 is unlucky")
    if task.seed == 14:
        os.kill(os.getpid(), signal.SIGKILL)
    m = UavMetrics(["laser"], "laser")
    P = np.eye(3) * 0.01
    for k in range(50):
        m.add_sample(10.0 + 0.1 * k, np.zeros(3), np.full(3, 0.01 * task.seed), P)
    doc = build_metrics("paper_circle", task.seed, 15.0, 1.0, {"uav1": m}, {},
                        {"published": 10, "delivered": 10, "dropped": 0, "decode_errors": 0,
                         "latency_p50_ms": None, "latency_p99_ms": None})
    return {"metrics": doc, "series": build_series({"uav1": m}), "error": None,
            "traceback": None, "run_s": 0.01, "host": "test"}


def flaky_real_run(task):
    """The real run, except seed 2 raises and seed 3's process is killed."""
    if task.seed == 2:
        raise RuntimeError("seed 2 is unlucky")
    if task.seed == 3:
        os.kill(os.getpid(), signal.SIGKILL)
    return execute_run(task)
