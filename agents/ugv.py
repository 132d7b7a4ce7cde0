"""The UGV: scanner on a turret -> detection -> relative fix -> Zenoh; NavState of its own pose.

Each 25 ms sweep is simulated ray by ray at the ray's own instant
(`swarm_relnav.laser.simulate_sweep`) against the UAVs, the clutter, the
other rovers and the ground. The rover's pose estimate (what it believes,
with the uncertainty it reports) goes into the frame chain of the fix; the
turret is fixed, rotates at a constant rate, or steers its plane towards the
predicted position of the nearest UAV from its own NavState broadcast
(`swarm_relnav.laser.tracking`).
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable

import numpy as np

from swarm_relnav.bus import UNNUMBERED, RelnavBus, state_key
from swarm_relnav.fix import ObserverPose
from swarm_relnav.laser import (
    LaserScan,
    ScanGeometry,
    TurretMount,
    simulate_scan,
    simulate_sweep,
)
from swarm_relnav.laser.crossing import CrossingAggregator, attitude_cov_n
from swarm_relnav.laser.detect import LaserDetector
from swarm_relnav.laser.simulate import sweep_groups
from swarm_relnav.laser.tracking import (
    TrackingConfig,
    TurretTracker,
    nearest_state,
    wrap_rad,
)
from swarm_relnav.laser.warmup import warm_up
from swarm_relnav.rotation import dcm_to_quat, quat_to_dcm, rotvec_to_dcm
from swarm_relnav.wire import NavState, Scan

from .base import Agent
from .reach import uavs_in_view
from .scenario import Scenario, UgvSpec, scenario_rng
from .world import SWEEP_GRID_S, World

__all__ = ["UgvAgent", "SCAN_PERIOD_S"]

log = logging.getLogger(__name__)

SCAN_PERIOD_S = SWEEP_GRID_S
# The centre model's error common to a crossing's scans, per axis: 0.010 m, above its
# measured RMS over the crossings of the paper flight (the mean in-plane error of each
# crossing's fixes: 0.0075 and 0.0048 m over 9 crossings, 37 fixes, 3 cm range noise; the
# per-fix error, 0.017 and 0.010 m, is the scans' own and in each fix's covariance).
_CENTRE_COMMON_VAR_M2 = 0.01**2


class UgvAgent(Agent):
    role = "ugv"

    def __init__(self, spec: UgvSpec, sc: Scenario, world: World, bus: RelnavBus, seed: int,
                 observer: Callable | None = None, pose_source=None) -> None:
        super().__init__(spec.id, bus)
        self.spec = spec
        self.world = world
        self.traj = world.ugv_traj[spec.id]
        s = spec.scanner
        self.geometry = ScanGeometry.paper() if s.preset == "paper" else ScanGeometry.utm30lx()
        self.mount = TurretMount(r_l_b=np.array(s.lever_arm_b_m))
        self.beam = s.beam
        self.detector = LaserDetector(self.geometry, s.detector, self.mount, src=spec.id)
        warm_up(self.geometry, self.detector.config, self.mount)
        self.rng = scenario_rng(sc, seed, f"{spec.id}/laser")
        self.aggregator = CrossingAggregator(s.crossing)
        self.pos_err_n, self.att_err_n = world.ugv_pose_err[spec.id]
        self.C_err = rotvec_to_dcm(self.att_err_n)
        self.tracker = TurretTracker(TrackingConfig(
            s.slew_rad_s, SCAN_PERIOD_S, s.dither_rad, s.dither_hz), s.phi0_rad) \
            if s.turret == "track" else None
        # The UAVs whose planned paths can reach the scan plane: their NavStates, and the
        # only UAVs a sweep can cut.
        margin_m = max(world.uav_reach_m.values()) + float(np.linalg.norm(s.lever_arm_b_m))
        self.in_view = uavs_in_view(spec, sc.uavs, self.geometry.range_max_m, margin_m)
        self.states = self.inbox(*(state_key(u, bus.swarm) for u in self.in_view),
                                 expected=NavState)
        self._view_rows = np.array([world.uav_ids.index(u) for u in self.in_view], dtype=int)
        self._view_reach_m = np.array([world.uav_reach_m[u] for u in self.in_view])
        # The rover's belief of its own pose: the scenario's truth plus a drawn error, or
        # what its autopilot reports (`agents.mavlink_imu.MavlinkPose`).
        self.pose_source = pose_source
        # A rover that stands still with a fixed turret sees a static scene: cast it once.
        self._static = (spec.motion == "fixed" or spec.speed_m_s == 0.0) and \
            s.turret == "fixed" and all(g.motion == "fixed" or g.speed_m_s == 0.0
                                         for g in sc.ugvs)
        self._static_ranges: dict[float, np.ndarray] = {}
        self._pose_cache: dict[float, ObserverPose] = {}
        self._true_pose_cache: dict[float, tuple] = {}
        self._mid_s = float(self.geometry.ray_offsets_s[-1]) / 2.0
        self._still_state: tuple | None = None
        self.uav_states: dict[str, NavState] = {}
        self.observer = observer          # called with (agent, scan, fixes)
        self._next_scan_t = 0.0
        self._state_next_t = 0.0
        self.scans = 0
        self.fixes_published = 0

    # ------------------------------------------------------------------ turret
    def _turret_angle(self, t: float) -> float:
        s = self.spec.scanner
        if s.turret == "rotate":
            return wrap_rad(s.phi0_rad + s.rate_rad_s * t)
        if self.tracker is not None:
            found = nearest_state(self.uav_states.values(), t, self.traj.p_n(t))
            if found is not None:
                self.tracker.steer(t, found[0], self.traj.p_n(t) + self.pos_err_n,
                                   self.C_err @ self.traj.C_nb(t), found[1].pos_std_m)
            return self.tracker.phi_s_rad
        return s.phi0_rad

    def skip_to(self, t_s: float) -> None:
        """Start scanning at ``t_s``: a rover process that starts (or restarts) late has no
        scans of the time before it ran, and catching up on them would only delay its
        live ones."""
        k = max(self.scans, math.ceil(t_s / SCAN_PERIOD_S - 1e-9))
        self.scans = k
        self._next_scan_t = k * SCAN_PERIOD_S
        self._state_next_t = max(self._state_next_t, t_s)

    # -------------------------------------------------------------------- step
    def step(self, t_end_s: float) -> None:
        for r in self.received(self.states):
            m = r.msg
            if m.role == "uav":
                self.uav_states[m.src] = m
        while self._next_scan_t < t_end_s - 1e-9:
            self._scan(self._next_scan_t)
            self.scans += 1
            self._next_scan_t = self.scans * SCAN_PERIOD_S
        if t_end_s + 1e-9 >= self._state_next_t:
            self._state_next_t += 0.1
            self._publish_state(t_end_s)
        self.publish_health(t_end_s)

    def _scan(self, t0: float) -> None:
        scan, pose = self._simulate(t0, self._turret_angle(t0))
        w = self.world
        tm = t0 + self._mid_s
        s = self.spec
        phi = pose.phi_s_rad
        members = w.ugv_boxes(tm, exclude=self.id)
        fixes = self.detector.process(scan, pose, list(self.uav_states.values()), members)
        C_ns, _ = pose.scanner_pose(self.mount)
        closed = []
        for fx in fixes:
            closed += self.aggregator.add(
                fx, C_ns[:, 2], pose.cov_pos_n, _CENTRE_COMMON_VAR_M2,
                attitude_cov_n(fx.p_n - pose.p_b_n, pose.cov_att_n))
        closed += self.aggregator.flush(t0)
        out = [self.publish(fx) for fx in closed]
        self.fixes_published += len(out)
        if s.scanner.publish_scans:
            self.publish(Scan(self.id, UNNUMBERED, t0, scan.to_ranges_mm(),
                              self.geometry.theta1_rad, self.geometry.dtheta_rad, phi))
        if self.observer is not None:
            self.observer(self, scan, pose, out, fixes)

    def _believed(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
        """(p_n, v_n, C_nb) from the autopilot, or None to use truth plus error."""
        if self.pose_source is None:
            return None
        s = self.pose_source.at(t)
        return None if s is None else (np.asarray(s.p_n), np.asarray(s.v_n),
                                       quat_to_dcm(np.asarray(s.q_nb)))

    def believed_pose(self, t: float, phi: float,
              truth: tuple[np.ndarray, np.ndarray] | None = None) -> ObserverPose:
        """What the rover believes of its pose at ``t`` (truth plus its own error).

        ``truth``: the true ``(p_n, C_nb)`` at ``t`` when the caller has it.
        """
        spec = self.spec
        mav = self._believed(t)
        if mav is not None:
            return ObserverPose(mav[0], mav[2], phi, cov_pos_n=np.full(3, spec.pos_std_m**2),
                                cov_att_n=np.full(3, spec.att_std_rad**2),
                                sigma_phi_rad=spec.scanner.encoder_std_rad)
        key = phi if self._static else None
        if key is not None and key in self._pose_cache:
            return self._pose_cache[key]
        s, traj = self.spec, self.traj
        p_n, C_nb = truth if truth is not None else (traj.p_n(t), traj.C_nb(t))
        pose = ObserverPose(p_n + self.pos_err_n, self.C_err @ C_nb, phi,
                            cov_pos_n=np.full(3, s.pos_std_m**2),
                            cov_att_n=np.full(3, s.att_std_rad**2),
                            sigma_phi_rad=s.scanner.encoder_std_rad)
        if key is not None:
            self._pose_cache[key] = pose
        return pose

    def _near_uavs(self, t: float, C_ns: np.ndarray, p_s_n: np.ndarray) -> list[str]:
        """UAVs in view whose box can cut this sweep's plane within range (cheap,
        interpolated truth)."""
        d = self.world.uav_p_n_fast_rows(t)[self._view_rows] - p_s_n
        reach = self._view_reach_m
        near = (np.abs(d @ C_ns[:, 2]) < reach + 0.5) & (
            np.einsum("ij,ij->i", d, d) < (self.geometry.range_max_m + reach) ** 2)
        return [self.in_view[i] for i in np.flatnonzero(near)]

    def _simulate(self, t0: float, phi: float) -> tuple:
        """One sweep: ray-cast only when a UAV can be in it, else the cached static scene."""
        w, mount = self.world, self.mount
        tm = t0 + self._mid_s
        if self._static:
            true_pose = self._true_pose(phi)
            pose = self.believed_pose(tm, phi)
        else:
            p_mid, C_mid = w.sweep_truth(self.id, t0, (self._mid_s,))
            true_pose = mount.scanner_pose(p_mid[0], C_mid[0], phi)
            pose = self.believed_pose(tm, phi, (p_mid[0], C_mid[0]))
        near = self._near_uavs(t0, *true_pose)
        if self._static and not near:
            exact = self._static_ranges.get(phi)
            if exact is None:
                exact = simulate_scan(self.geometry, *true_pose, w.clutter + w.ugv_boxes(
                    tm, exclude=self.id), w.scenario.ground_d_m).ranges_m
                self._static_ranges[phi] = exact
            return LaserScan(self._beam_on(exact), self.geometry, t0, phi), pose
        # Two sub-sweeps: each ray within 6 ms of its pose instant (3 cm at 5 m/s).
        n_groups = 2 if near else 1
        offsets = self._group_offsets(n_groups)
        uav_boxes = w.uav_boxes_sweep(t0, offsets, near)
        if self._static:
            poses = [true_pose] * n_groups
            rest = [w.clutter + w.ugv_boxes(tm, exclude=self.id)] * n_groups
        else:
            p_g, C_g = w.sweep_truth(self.id, t0, offsets)
            poses = [mount.scanner_pose(p_g[g], C_g[g], phi) for g in range(n_groups)]
            rest = [w.clutter + boxes for boxes in w.ugv_boxes_sweep(t0, offsets, self.id)]

        # simulate_sweep asks for the instants t0 + offset of `sweep_groups`, computed alike.
        group = {t0 + dt: g for g, dt in enumerate(offsets)}
        scan = simulate_sweep(self.geometry, t0, lambda t: poses[group[t]],
                              lambda t: uav_boxes[group[t]] + rest[group[t]],
                              w.scenario.ground_d_m, self.beam, self.rng, phi_s_rad=phi,
                              n_groups=n_groups)
        return scan, pose

    def _group_offsets(self, n_groups: int) -> tuple[float, ...]:
        """Instants `simulate_sweep` samples poses at, from ray 0 (mean ray time per group)."""
        return sweep_groups(self.geometry, n_groups)[1]

    def _true_pose(self, phi: float) -> tuple[np.ndarray, np.ndarray]:
        tp = self._true_pose_cache.get(phi)
        if tp is None:
            tp = self.mount.scanner_pose(self.traj.p_n(0.0), self.traj.C_nb(0.0), phi)
            self._true_pose_cache[phi] = tp
        return tp

    def _beam_on(self, exact: np.ndarray) -> np.ndarray:
        """The beam model applied to exact ranges, then the sensor's range window."""
        g = self.geometry
        r = exact.copy()
        if self.beam is not None:
            r = self.beam.sample(r, g.range_max_m, self.rng)
        r[~((r >= g.range_min_m) & (r <= g.range_max_m))] = np.nan
        return r

    def _publish_state(self, t: float) -> None:
        mav = self._believed(t)
        if mav is not None:
            p, v, q = mav[0], mav[1], dcm_to_quat(mav[2])
        elif self._static and self._still_state is not None:
            p, v, q = self._still_state
        else:
            p = self.traj.p_n(t) + self.pos_err_n
            v = self.traj.v_n(t)
            q = dcm_to_quat(self.C_err @ self.traj.C_nb(t))
            if self._static:
                self._still_state = (p, v, q)
        self.publish(NavState(self.id, UNNUMBERED, t, "ugv", p, v, q,
                              np.full(3, self.spec.pos_std_m), "none"))

    def health(self) -> dict[str, str]:
        return {"laser": "ok", "pose": "ok"}
