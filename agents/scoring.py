"""Scoring agents against the scenario's truth, shared by `sim` and `agent --out`."""

from __future__ import annotations

import numpy as np

from swarm_relnav.sim.metrics import UavMetrics, UgvMetrics

from .uav import UavAgent
from .world import World

__all__ = ["FALSE_FIX_M", "score_fixes", "sample_uav", "record_scan", "record_state"]

FALSE_FIX_M = 1.5     # a laser fix farther than this from every UAV is a false fix


def score_fixes(world: World, m: UgvMetrics, fixes) -> None:
    """Count each published fix as a detection, false if no UAV is within `FALSE_FIX_M`."""
    for fx in fixes:
        truths = world.uav_p_n(fx.t)
        d = {u: float(np.linalg.norm(fx.p_n - p)) for u, p in truths.items()}
        nearest = min(d, key=d.get)
        false = d[nearest] > FALSE_FIX_M
        m.add_detection(True, false)
        m.add_fix(fx.p_n, None if false else truths[nearest])


def sample_uav(world: World, m: UavMetrics, agent: UavAgent, t: float) -> tuple[np.ndarray, float]:
    """Record the UAV's mode and, in flight, its errors at ``t``; returns (truth, NEES)."""
    p_true = world.uav_traj[agent.id].p_n(t)
    m.set_mode(t, agent.aiding.mode)
    nees = float("nan")
    if t >= agent.spec.takeoff_s:
        ekf = agent.ekf
        nees = m.add_sample(t, p_true, ekf.p_n, ekf.pos_cov_n, agent.p_ins_n)
        for kind, src, b, cov, flagged in agent.aiding.biases():
            truth = world.shared_error_n(kind, src, agent.id)
            if truth is not None:
                m.add_source_sample(t, f"{kind}/{src}", b, cov, truth, flagged)
    return p_true, nees


def record_scan(world: World, m: UgvMetrics, tracer, observers, agent, scan, pose, fixes,
                per_scan) -> None:
    """One rover scan into its metrics, the trace (``tracer`` or None) and ``observers``:
    ``fixes`` published after it, ``per_scan`` its detections."""
    m.add_scan()
    if tracer is not None:
        tracer.detections(agent, scan, pose, per_scan)
    score_fixes(world, m, fixes)
    for o in observers:
        o.scanned(agent, scan, pose)


def record_state(world: World, m: UavMetrics, tracer, observers, agent: UavAgent,
                 t: float) -> None:
    """A UAV's state output at ``t`` into its metrics, the trace and ``observers``."""
    p_true, nees = sample_uav(world, m, agent, t)
    if tracer is not None:
        tracer.uav_sample(agent, t, p_true, nees)
    for o in observers:
        o.uav_sample(agent, t, p_true, nees)
