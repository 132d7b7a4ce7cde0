"""The UAV: IMU -> strapdown INS / 15-state EKF <- fixes via the aiding manager.

Per step it consumes the fixes, Health messages and liveliness events that
arrived, runs its IMU samples through the filter (zero-velocity and
zero-rate updates while it sits on the ground before take-off), lets the
aiding manager choose the source, and publishes its NavState (>= 10 Hz) and
Health (1 Hz and on change). The "INS only" solution runs beside it on the
same IMU samples from take-off on, started from the filter's aligned state.

With a `swarm_relnav.mavlink.MavlinkBridge` the estimate also goes to the
autopilot: submitted at the end of every step (the bridge sends the newest
at its own rate) and sent at once after every fusion or filter reset.
Its ``reset_counter`` is the filter's resets plus the aiding-source jumps
(each change of the aiding mode to a kind: the estimate may jump there).

On the wall clock (``clock`` given, `agents.realtime`), arrival times are
the bus's receive stamps, and a fix measured after the newest IMU sample
(the agent is catching up) waits for the IMU to reach it. Between two steps
the loop hands the agent each fix as it arrives (`UavAgent.on_input`): it is
fused at once, through the filter's delayed fusion if it lies in the past,
and sent to the autopilot right after; `UavAgent.wait_input` is what the
loop waits on (the fix inbox, and the IMU source while a fix waits for it).
"""

from __future__ import annotations

import dataclasses
import logging
import math
from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np

from swarm_relnav.aiding import AidingManager
from swarm_relnav.bus import (
    UNKNOWN_TARGET,
    UNNUMBERED,
    RelnavBus,
    fix_subscription_keys,
    health_subscription_key,
)
from swarm_relnav.ekf import EkfConfig, InsEkf, bias_layout, bias_slots
from swarm_relnav.ins import Strapdown
from swarm_relnav.rotation import dcm_to_quat, quat_mul, rotvec_to_quat
from swarm_relnav.wire import Health, NavState, RelativeFix

from .base import Agent, delivery_order
from .scenario import Scenario, UavSpec, scenario_rng
from .world import World, imu_spec_of

if TYPE_CHECKING:
    from swarm_relnav.mavlink import MavlinkBridge, NavEstimate

__all__ = ["UavAgent"]

log = logging.getLogger(__name__)

_ZUPT_EVERY = 20          # stationary updates every 20 IMU samples (10 Hz at 200 Hz)
_HELD_WAIT_S = 0.05       # longest wait on the IMU source while a fix waits for it, s


class UavAgent(Agent):
    role = "uav"

    def __init__(self, spec: UavSpec, sc: Scenario, world: World, bus: RelnavBus, seed: int,
                 observer: Callable | None = None,
                 clock: Callable[[], float] | None = None,
                 mavlink: MavlinkBridge | None = None,
                 ekf_config: EkfConfig | None = None,
                 imu_source=None) -> None:
        super().__init__(spec.id, bus)
        self.spec = spec
        self.world = world
        self.traj = world.uav_traj[spec.id]
        # The simulated IMU of the scenario, or e.g. the autopilot's (`agents.mavlink_imu`).
        self.imu = world.imu(spec.id) if imu_source is None else imu_source
        self.imu_spec = imu_spec_of(spec)
        self._imu_period_s = 1.0 / self.imu_spec.rate_hz
        n_bias = spec.aiding.max_bias_sources
        self.ekf = InsEkf(self.imu_spec, world.origin, ekf_config, layout=bias_layout(n_bias))
        rng = scenario_rng(sc, seed, f"{spec.id}/init")
        p0 = self.traj.p_n(0.0) + rng.normal(0.0, spec.init_pos_std_m, 3)
        v0 = self.traj.v_n(0.0) + rng.normal(0.0, spec.init_vel_std_m_s, 3)
        q0 = quat_mul(rotvec_to_quat(rng.normal(0.0, 1.0, 3) * np.array(spec.init_att_std_rad)),
                      dcm_to_quat(self.traj.C_nb(0.0)))
        self.ekf.initialize(0.0, p0, v0, q0, pos_std_m=spec.init_pos_std_m,
                            vel_std_m_s=spec.init_vel_std_m_s, att_std_rad=spec.init_att_std_rad,
                            extra_std=dict.fromkeys(bias_slots(self.ekf.layout), 0.0))
        self.ins_only = Strapdown(world.origin)
        self._ins_started = False
        self.aiding = AidingManager(self.ekf, spec.aiding, clock=clock, own_id=spec.id)
        self.clock = clock
        self.fixes = self.inbox(*fix_subscription_keys(spec.id, bus.swarm), expected=RelativeFix)
        self.healths = self.inbox(health_subscription_key(bus.swarm), expected=Health)
        self.alive = bus.watch_alive()
        self.observer = observer      # called with (agent, t) at each state output
        self._state_period_s = 1.0 / spec.state_rate_hz
        self._state_next_t = 0.0
        self._n_imu = 0
        self.fix_outcomes: list = []   # (t, kind, src, outcome) of this step, for observers
        self.mavlink = mavlink
        self._t_last_fused = -math.inf
        self._held: list = []          # fixes newer than the IMU (wall clock only)

    @property
    def held_fixes(self) -> int:
        """Fixes received that wait for the IMU to reach their time (wall clock only)."""
        return len(self._held)

    # ------------------------------------------------------------------ step
    def step(self, t_end_s: float) -> None:
        self.fix_outcomes = []
        self._run_imu(t_end_s)
        # Fixes measured up to now arrive after the IMU reached this instant; the filter
        # fuses each at its own time (delayed fusion).
        self._consume(t_end_s)
        self.aiding.update(self.ekf.t)
        if self.mavlink is not None:
            if self.ekf.last_imu is not None:   # an autopilot IMU may not have spoken yet
                self.mavlink.submit(self.estimate())
        if t_end_s + 1e-9 >= self._state_next_t:
            self._state_next_t += self._state_period_s
            self._publish_state(self.ekf.t)
        self.publish_health(t_end_s)

    def on_input(self, t_now: float) -> None:
        """On the wall clock, between two steps: act on the fixes that have just arrived.

        Each is fused as it comes and, when fused, sent to the autopilot at once. The IMU
        runs first only for a fix measured more than the filter's future tolerance after
        its newest sample (otherwise the next step runs it): the filter extrapolates to a
        fix up to that tolerance ahead and fuses one from the past at its own time
        (delayed fusion). States and Health are published by the steps.
        """
        self.fix_outcomes = []
        self._consume(t_now, imu_to_fix=True)

    def wait_input(self, timeout_s: float) -> bool:
        """Wall clock: wait up to ``timeout_s`` (s) for input to act on; True when some came.

        Input is a fix, or, while a fix waits for the IMU samples that reach its time (an
        autopilot IMU behind the swarm clock), the IMU source's next sample; a fix that
        comes meanwhile is seen when that sample, at most one IMU period later, has.
        """
        wait_imu = getattr(self.imu, "wait", None)
        if self._held and wait_imu is not None:
            return wait_imu(min(timeout_s, _HELD_WAIT_S)) or self.fixes.wait(0.0)
        return self.fixes.wait(timeout_s)

    def _run_imu(self, t_end_s: float) -> None:
        """The IMU samples up to ``t_end_s`` through the filter (and the INS-only solution)."""
        for t, w, f in self.imu.until(t_end_s):
            self.ekf.propagate(t, w, f)
            self._n_imu += 1
            if t < self.spec.takeoff_s:
                if self._n_imu % _ZUPT_EVERY == 0:
                    self.ekf.fuse_stationary(t)
            else:
                if not self._ins_started:
                    self._start_ins_only(t)
                else:
                    self.ins_only.propagate(t, w, f)

    def _consume(self, t_now: float, imu_to_fix: bool = False) -> None:
        events = []
        while (ev := self.alive.get(timeout=0)) is not None:
            if self.clock is None:
                ev = dataclasses.replace(ev, t_rx=self.ekf.t)
            events.append(ev)
        for ev in sorted(events, key=lambda e: (e.t_rx, e.key, e.event)):
            self.aiding.on_alive(ev)
        for r in self.received(self.healths):
            self.aiding.on_health(r.msg)
        batch = self.received(self.fixes)
        if self._held:
            batch, self._held = sorted(self._held + batch, key=delivery_order), []
        tol = self.ekf.config.future_tolerance_s
        for r in batch:
            if imu_to_fix and self.ekf.t + tol < r.msg.t:
                # The samples up to the first one within the tolerance of the fix.
                self._run_imu(min(r.msg.t - tol + self._imu_period_s, t_now))
            if self._ahead_of_imu(r.msg.t):
                self._held.append(r)
                continue
            if r.msg.target == UNKNOWN_TARGET and self._only_uav():
                # The rover could not associate it; with no other UAV alive it can only be
                # this one (or a false detection, which the innovation gate rejects).
                r = dataclasses.replace(r, msg=dataclasses.replace(r.msg, target=self.id))
            if self.clock is None:
                # Simulated time: the arrival instant is the filter's time, not the bus clock.
                r = dataclasses.replace(r, t_rx=self.ekf.t)
            out = self.aiding.on_fix(r.msg, r)
            self.fix_outcomes.append((r.msg, out))
            if out.action == "fused":
                self._t_last_fused = max(self._t_last_fused, r.msg.t)
            if self.mavlink is not None and (out.action == "fused" or (
                    out.result is not None and out.result.reset)):
                self.mavlink.submit(self.estimate(), send_now=True)

    def _ahead_of_imu(self, t_fix: float) -> bool:
        """On the wall clock: a fix measured after the newest IMU sample but not after now.

        It exists only while this agent's IMU lags the swarm clock (catching up): it is
        kept for the step whose IMU reaches it. A fix stamped after now goes to the
        filter, which refuses it as from the future.
        """
        if self.clock is None:
            return False
        tol = self.ekf.config.future_tolerance_s
        return self.ekf.t + tol < t_fix <= self.clock() + tol

    def _only_uav(self) -> bool:
        return all(aid == self.id for role, aid in self.alive.alive() if role == "uav")

    def _start_ins_only(self, t: float) -> None:
        """INS-only from take-off: the aligned state, the biases learnt on the ground removed."""
        self.ins_only.initialize(t, self.ekf.p_n, self.ekf.v_n, self.ekf.q_nb)
        self.ins_only.set_bias(self.ekf.accel_bias_m_s2, self.ekf.gyro_bias_rad_s)
        self._ins_started = True

    def _publish_state(self, t: float) -> None:
        ekf = self.ekf
        self.publish(NavState(self.id, UNNUMBERED, t, "uav", ekf.p_n,
                              ekf.v_n, ekf.q_nb, ekf.pos_std_m, self.aiding.mode))
        if self.observer is not None:
            self.observer(self, t)

    def health(self) -> dict[str, str]:
        # The manager's per-kind view goes out as "src_<kind>": a subsystem named like a kind
        # in this UAV's own Health would mean its own receiver of that kind (and would feed
        # the manager's view back into itself).
        h = {"ins": "ok"}
        for name, status in self.aiding.health_summary().items():
            h[name if name == "aiding" else f"src_{name}"] = status
        return h

    def estimate(self) -> NavEstimate:
        """The filter's current solution for the autopilot (`swarm_relnav.mavlink`)."""
        # Imported here: pymavlink takes a second to load, which a simulator run without
        # MAVLink should not pay.
        from swarm_relnav.mavlink import NavEstimate

        jumps = sum(1 for _, mode, _ in self.aiding.timeline[1:] if mode != "none")
        return NavEstimate.from_ekf(self.ekf, aiding=self.aiding.mode,
                                    since_fix_s=max(0.0, self.ekf.t - self._t_last_fused),
                                    reset_counter=self.ekf.reset_count + jumps)

    def count_into(self, metrics) -> None:
        """Add the aiding manager's and the filter's counters to a `UavMetrics`."""
        for kind, n in self.aiding.fused.items():
            for _ in range(n):
                metrics.count_fused(kind)
        for _ in range(self.aiding.rejected):
            metrics.count_rejected()
        for _ in range(self.ekf.reset_count):
            metrics.count_reset()
        for *_, d2 in self.aiding.jumps:
            metrics.add_jump(d2)

    @property
    def p_ins_n(self) -> np.ndarray | None:
        return self.ins_only.p_n if self._ins_started else None
