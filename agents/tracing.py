"""An agent's rows of the run trace against the scenario's truth, shared by `sim` and
`agent --out`.

The rows and files are those of `swarm_relnav.sim.trace` (docs/outputs.md): a UAV
writes its samples (``trace_uav.csv``) and the fixes its filter considered
(``trace_fusion.csv``), a UGV or the radio host the fixes it published
(``trace_fixes.csv``) and a UGV the hit points of each detection
(``trace_detections.csv``). The simulator writes every agent into one trace; an
agent process writes its own.
"""

from __future__ import annotations

import numpy as np

from swarm_relnav.sim.trace import TraceWriter
from swarm_relnav.wire import RelativeFix

from .uav import UavAgent
from .ugv import UgvAgent
from .world import World

__all__ = ["DETECTION_REACH_M", "AgentTracer"]

#: Hit points within this distance of a fix (in the scan plane) belong to its detection, m.
DETECTION_REACH_M = 0.6


class AgentTracer:
    """Turns what agents did into trace rows, errors against ``world``'s truth.

    Parameters
    ----------
    world : the scenario's truth.
    trace : where the rows go; its owner closes it.
    """

    def __init__(self, world: World, trace: TraceWriter) -> None:
        self.world = world
        self.trace = trace

    def published(self, msg) -> None:
        """A message an agent published: fixes get a row, with their target's truth."""
        if type(msg) is RelativeFix:
            traj = self.world.uav_traj.get(msg.target)
            self.trace.fix(msg, None if traj is None else traj.p_n(msg.t))

    def detections(self, agent: UgvAgent, scan, pose, per_scan: list[RelativeFix]) -> None:
        """Hit points of each of this scan's detections near its fix (paper Fig. 7/11), in
        the scan plane (frame s), with the nearest UAV's true centre projected on it."""
        if not per_scan:
            return
        C_ns, p_s_n = pose.scanner_pose(agent.mount)
        pts = agent.geometry.points_s(scan.ranges_m)
        ok = np.isfinite(pts[:, 0])
        for fx in per_scan:
            truths = self.world.uav_p_n(fx.t)
            p_true = truths[min(truths, key=lambda u: float(np.linalg.norm(fx.p_n - truths[u])))]
            centre_s = C_ns.T @ (fx.p_n - p_s_n)
            near = ok.copy()
            near[ok] = np.linalg.norm(pts[ok, :2] - centre_s[:2], axis=1) < DETECTION_REACH_M
            target_s = (C_ns.T @ (p_true - p_s_n))[:2]
            self.trace.detection_points(agent.id, fx.t, pts[near, :2], target_s)

    def uav_sample(self, agent: UavAgent, t: float, p_true_n: np.ndarray, nees: float) -> None:
        """One state output of a UAV at ``t``: truth, estimate, pure INS, mode and NEES."""
        ekf = agent.ekf
        p_ins = agent.p_ins_n
        self.trace.uav_sample(agent.id, t, p_true_n, ekf.p_n, ekf.v_n, ekf.pos_std_m,
                              p_ins if p_ins is not None else ekf.p_n, agent.aiding.mode, nees)

    def fusions(self, agent: UavAgent) -> None:
        """The fixes the UAV's aiding manager handled in its last step, one row each."""
        for fx, out in agent.fix_outcomes:
            nis = out.result.nis if out.result is not None else float("nan")
            reason = f"standby_{out.reason}" if out.action == "checked" else out.reason
            self.trace.fusion(agent.id, fx.t, fx.kind, fx.src, out.action == "fused", nis,
                              reason, agent.aiding.mode)
