"""Truth of a scenario: trajectories, boxes, sensor errors. What every process loads identically.

Only the simulation and the agents' simulated sensors read the truth; what
an agent estimates reaches the others only as messages on Zenoh.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from swarm_relnav.earth import Origin
from swarm_relnav.imu import ImuErrorModel, ImuSpec, ideal_imu_batch
from swarm_relnav.laser import Cuboid
from swarm_relnav.rotation import rot_z
from swarm_relnav.sim.trajectory import (
    Constant,
    PolarPath,
    RampedRate,
    Stationary,
    Trajectory,
    paper_flight,
)

from .scenario import Scenario, UavSpec, UgvSpec, scenario_rng

__all__ = ["World", "SimulatedImu", "imu_spec_of", "SWEEP_GRID_S"]

SWEEP_GRID_S = 0.025
"""Scan period: every rover's sweeps start on multiples of it."""
_SWEEP_CHUNK = 80            # sweeps per vectorised truth evaluation (2 s)
_ROVER_SIZE_M = np.array([1.0, 0.7, 0.5])
_ROVER_DZ_M = -0.05          # the rover box's centre above its body origin (m, down)


def _sweep_index(t0: float) -> int | None:
    """The scan number of a sweep starting at ``t0`` on the scan grid, None off the grid."""
    k = round(t0 / SWEEP_GRID_S)
    return k if abs(k * SWEEP_GRID_S - t0) <= 1e-9 else None


def imu_spec_of(spec: UavSpec) -> ImuSpec:
    if spec.imu_model == "perfect":
        return ImuSpec.perfect(spec.imu_rate_hz)
    return ImuSpec.adis16488(spec.imu_rate_hz)


def _uav_trajectory(spec: UavSpec, duration_s: float) -> Trajectory:
    p = spec.path
    return paper_flight(
        centre_n=p["centre_n_m"], takeoff_radius_m=p["takeoff_radius_m"],
        circle_radius_m=p["circle_radius_m"], speed_m_s=p["speed_m_s"],
        ground_height_m=p["ground_height_m"], height0_m=p["height0_m"],
        height1_m=p["height1_m"], azimuth0_rad=p["azimuth0_rad"], t_takeoff_s=spec.takeoff_s,
        transition_s=p["transition_s"], flight_s=duration_s - spec.takeoff_s,
        ramp_s=p["ramp_s"], clockwise=p["clockwise"], climb_s=p["climb_s"], spin_s=p["spin_s"])


def _ugv_trajectory(spec: UgvSpec) -> Trajectory:
    if spec.motion == "fixed" or spec.speed_m_s == 0.0:
        return Stationary(spec.position_n_m, spec.yaw_rad)
    # Drive a circle of radius circle_radius_m that starts at position_n_m: its centre lies
    # circle_radius_m south of the start (azimuth 0 from the centre is north).
    r = spec.circle_radius_m
    x, y, d = spec.position_n_m
    return PolarPath(Constant(r), RampedRate(0.0, 3.0, spec.speed_m_s / r, 0.0), Constant(-d),
                     centre_n=(x - r, y, 0.0), attitude_model="level")


class SimulatedImu:
    """Measured IMU samples of one UAV, generated in vectorised chunks on demand."""

    def __init__(self, traj: Trajectory, origin: Origin, spec: ImuSpec,
                 rng: np.random.Generator, chunk_s: float = 2.0) -> None:
        self.traj, self.origin, self.spec = traj, origin, spec
        self.model = ImuErrorModel(spec, rng)
        self._chunk = max(1, int(round(chunk_s * spec.rate_hz)))
        self._next_k = 1
        self._rows: list[tuple[float, list[float], list[float]]] = []
        self._i = 0

    def _refill(self) -> None:
        k = np.arange(self._next_k, self._next_k + self._chunk)
        self._next_k += self._chunk
        t = k / self.spec.rate_hz
        w, f = ideal_imu_batch(self.traj, self.origin, t)
        w, f = self.model.corrupt_batch(t, w, f)
        # Python floats: the filter consumes one sample at a time.
        self._rows = list(zip(t.tolist(), w.tolist(), f.tolist(), strict=True))
        self._i = 0

    def until(self, t_end: float):
        """Samples with time <= ``t_end`` not yet returned: iterator of (t, w_ib_b, f_b)."""
        while True:
            if self._i >= len(self._rows):
                self._refill()
            row = self._rows[self._i]
            if row[0] > t_end + 1e-9:
                return
            yield row
            self._i += 1


class _MemberTruth(Mapping):
    """id -> true position (3,) at one instant, computed on first access."""

    def __init__(self, world: World, t: float) -> None:
        self._world, self._t = world, t
        self._ids = [*world.uav_traj, *world.ugv_traj, *world.beacon_p_n]
        self._cache: dict[str, np.ndarray] = {}

    def __getitem__(self, member_id: str) -> np.ndarray:
        p = self._cache.get(member_id)
        if p is None:
            w = self._world
            if member_id in w.uav_traj:
                p = w.uav_p_n_fast(self._t)[member_id]
            elif member_id in w.ugv_traj:
                p = w.ugv_traj[member_id].p_n(self._t)
            else:
                p = w.beacon_p_n[member_id]
            self._cache[member_id] = p
        return p

    def __contains__(self, member_id: object) -> bool:
        w = self._world
        return member_id in w.uav_traj or member_id in w.ugv_traj or member_id in w.beacon_p_n

    def __iter__(self):
        return iter(self._ids)

    def __len__(self) -> int:
        return len(self._ids)


class World:
    """Truth of every agent and object of a scenario for one seed."""

    def __init__(self, sc: Scenario, seed: int) -> None:
        self.scenario = sc
        self.seed = seed
        self.origin = Origin.from_tuple(sc.origin_lla)
        self.uav_traj = {u.id: _uav_trajectory(u, sc.nominal_duration_s) for u in sc.uavs}
        self.ugv_traj = {g.id: _ugv_trajectory(g) for g in sc.ugvs}
        self._traj: dict[str, Trajectory] = {**self.uav_traj, **self.ugv_traj}
        self.beacon_p_n = {b.id: np.array(b.position_n_m) for b in sc.beacons}
        self.uav_size = {u.id: np.array(u.size_m) for u in sc.uavs}
        # Farthest a box point can be from its centre, plus 25 ms of motion at 10 m/s.
        self.uav_reach_m = {u.id: 0.5 * float(np.linalg.norm(u.size_m)) + 0.25 for u in sc.uavs}
        self._grid_k = -1
        self._sweep_chunk = -1
        self._sweep_truth: dict[tuple, tuple[np.ndarray, np.ndarray]] = {}
        self._sweep_boxes: dict[tuple, list[Cuboid]] = {}
        self._still_boxes: dict[str, Cuboid] = {}
        self._grid = np.empty((0, 401, 3))
        self._fast_t: float | None = None
        self._fast_p: dict[str, np.ndarray] = {}
        self._fast_p_t: float | None = None
        self._fast_rows = np.empty((0, 3))
        self.uav_ids = list(self.uav_traj)
        self.clutter = [Cuboid(np.array(b.centre_n_m), rot_z(b.yaw_rad), np.array(b.size_m))
                        for b in sc.clutter]
        # Each rover's own pose error: a constant offset drawn once (its navigation is
        # outside this simulation), with the standard deviations it reports.
        self.ugv_pose_err = {}
        self._shared: dict[tuple[str, str, str], np.ndarray] = {}
        for g in sc.ugvs:
            rng = scenario_rng(sc, seed, f"{g.id}/pose")
            self.ugv_pose_err[g.id] = (rng.normal(0, g.pos_std_m, 3),
                                       rng.normal(0, g.att_std_rad, 3))

    def shared_error_n(self, kind: str, src: str, target: str) -> np.ndarray | None:
        """The true error (3,) m in n that the fixes of ``src`` (of ``kind``) to ``target``
        share, or None where this world does not know it: a rover's own position error
        (laser), the anchors' part of the newest radio fix (`note_shared_error`)."""
        if kind == "laser" and src in self.ugv_pose_err:
            return self.ugv_pose_err[src][0]
        return self._shared.get((kind, src, target))

    def note_shared_error(self, kind: str, src: str, target: str, err_n: np.ndarray) -> None:
        """Record the true shared error of a fix (a producer in this process knows it)."""
        self._shared[(kind, src, target)] = err_n

    def imu(self, uav_id: str) -> SimulatedImu:
        spec = next(u for u in self.scenario.uavs if u.id == uav_id)
        return SimulatedImu(self.uav_traj[uav_id], self.origin, imu_spec_of(spec),
                            scenario_rng(self.scenario, self.seed, f"{uav_id}/imu"))

    def sweep_truth(self, agent_id: str, t0: float,
                    offsets_s: tuple[float, ...]) -> tuple[np.ndarray, np.ndarray]:
        """Position (G, 3) and attitude (G, 3, 3) of a UAV or rover at ``t0 + offsets_s``.

        Sweeps start on the 25 ms scan grid: the truth of a 2 s chunk of sweeps
        is evaluated per trajectory in one vectorised call and shared by every
        rover with the same sweep layout. A ``t0`` off the grid is evaluated directly.
        """
        traj = self._traj[agent_id]
        k = _sweep_index(t0)
        if k is None:
            times = t0 + np.asarray(offsets_s)
            return traj.p_n(times), traj.C_nb(times)
        chunk = k // _SWEEP_CHUNK
        if chunk != self._sweep_chunk:
            self._sweep_chunk, self._sweep_truth, self._sweep_boxes = chunk, {}, {}
        truth = self._sweep_truth.get((agent_id, offsets_s))
        if truth is None:
            t = ((chunk * _SWEEP_CHUNK + np.arange(_SWEEP_CHUNK))[:, None] * SWEEP_GRID_S
                 + np.asarray(offsets_s)[None, :]).ravel()
            g = len(offsets_s)
            truth = (traj.p_n(t).reshape(_SWEEP_CHUNK, g, 3),
                     traj.C_nb(t).reshape(_SWEEP_CHUNK, g, 3, 3))
            self._sweep_truth[agent_id, offsets_s] = truth
        i = k - chunk * _SWEEP_CHUNK
        return truth[0][i], truth[1][i]

    def _sweep_box(self, agent_id: str, t0: float, offsets_s: tuple[float, ...], g: int,
                   size_m: np.ndarray, dz_m: float = 0.0) -> Cuboid:
        """The box of ``agent_id`` at sub-sweep ``g``; on the scan grid, the boxes of a whole
        2 s chunk of sweeps are built at once (`Cuboid.along`) and shared by every rover."""
        k = _sweep_index(t0)
        p, C = self.sweep_truth(agent_id, t0, offsets_s)
        if k is None:
            return Cuboid(p[g] + np.array([0.0, 0.0, dz_m]), C[g], size_m)
        key = (agent_id, offsets_s)
        boxes = self._sweep_boxes.get(key)
        if boxes is None:
            p_all, C_all = self._sweep_truth[key]
            boxes = self._sweep_boxes[key] = Cuboid.along(
                (p_all + np.array([0.0, 0.0, dz_m])).reshape(-1, 3), C_all.reshape(-1, 3, 3),
                size_m)                                       # dropped with its chunk
        return boxes[(k - self._sweep_chunk * _SWEEP_CHUNK) * len(offsets_s) + g]

    def uav_boxes_sweep(self, t0: float, offsets_s: tuple[float, ...],
                        only) -> list[list[Cuboid]]:
        """Cuboids of the UAVs in ``only`` at each sub-sweep instant ``t0 + offsets_s[g]``."""
        return [[self._sweep_box(uid, t0, offsets_s, g, self.uav_size[uid]) for uid in only]
                for g in range(len(offsets_s))]

    def ugv_boxes_sweep(self, t0: float, offsets_s: tuple[float, ...],
                        exclude: str | None = None) -> list[list[Cuboid]]:
        """The rovers' boxes (see `ugv_boxes`) at each sub-sweep instant."""
        out: list[list[Cuboid]] = [[] for _ in offsets_s]
        for gid, traj in self.ugv_traj.items():
            if gid == exclude:
                continue
            still = self.ugv_boxes(t0, only=gid)[0] if isinstance(traj, Stationary) else None
            for g in range(len(offsets_s)):
                out[g].append(still if still is not None else self._sweep_box(
                    gid, t0, offsets_s, g, _ROVER_SIZE_M, _ROVER_DZ_M))
        return out

    def uav_p_n_fast(self, t: float) -> dict[str, np.ndarray]:
        """UAV positions at ``t`` from a 5 ms grid evaluated in vectorised 2 s chunks.

        Linear interpolation; the error is below a dt^2/8 = 3e-6 m for the
        accelerations flown here. For cheap visibility tests, not for ray casting.
        The mapping and its arrays are shared by every caller at ``t``: read only.
        """
        p = self.uav_p_n_fast_rows(t)
        if self._fast_p_t != t:
            self._fast_p_t, self._fast_p = t, dict(zip(self.uav_traj, p, strict=True))
        return self._fast_p

    def uav_p_n_fast_rows(self, t: float) -> np.ndarray:
        """`uav_p_n_fast` as one array (N, 3), a row per UAV in `uav_ids` order (read only)."""
        if self._fast_t == t:
            return self._fast_rows
        k = int(t // 2.0)
        if self._grid_k != k:
            tg = k * 2.0 + np.arange(401) * 0.005
            self._grid = np.array([tr.p_n(tg) for tr in self.uav_traj.values()]).reshape(
                len(self.uav_traj), 401, 3)
            self._grid_k = k
        x = (t - k * 2.0) / 0.005
        i = min(int(x), 399)
        f = x - i
        g0 = self._grid[:, i]
        p = g0 + f * (self._grid[:, i + 1] - g0)
        self._fast_t, self._fast_rows = t, p
        return p

    def uav_p_n(self, t: float) -> dict[str, np.ndarray]:
        return {uid: traj.p_n(t) for uid, traj in self.uav_traj.items()}

    def ugv_boxes(self, t: float, exclude: str | None = None,
                  only: str | None = None) -> list[Cuboid]:
        """Rovers as boxes (1.0 x 0.7 x 0.5 m) for the other rovers' scanners."""
        out = []
        for gid, traj in self.ugv_traj.items():
            if gid == exclude or (only is not None and gid != only):
                continue
            box = self._still_boxes.get(gid)
            if box is None:
                p = traj.p_n(t) + np.array([0.0, 0.0, _ROVER_DZ_M])
                box = Cuboid(p, traj.C_nb(t), _ROVER_SIZE_M)
                if isinstance(traj, Stationary):
                    self._still_boxes[gid] = box
            out.append(box)
        return out

    def member_p_n(self, t: float) -> Mapping[str, np.ndarray]:
        """True positions of every swarm member at ``t`` (for radio ranging; UAVs
        interpolated), evaluated only for the ids looked up."""
        return _MemberTruth(self, t)
