"""An agent's own sensors from its autopilot over MAVLink: the UAV's IMU
(``--imu mavlink``) and the rover's pose (``--pose local_position_ned|global_position_int``).

`MavlinkImu` offers the same ``until(t_end_s)`` as the simulated IMU, fed by the
bridge's HIGHRES_IMU (or SCALED_IMU / RAW_IMU) samples, already mapped onto
swarm time by TIMESYNC and converted to SI (`swarm_relnav.mavlink.imu_in`).
A sample stamped after ``t_end_s`` waits for the next call, so the filter
integrates every sample once, in order; one that is not newer than its
predecessor (a repeated or reordered datagram) is counted and skipped.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Iterator

import numpy as np

__all__ = ["MavlinkImu", "MavlinkPose"]


class MavlinkImu:
    """IMU samples of the autopilot, from a running `swarm_relnav.mavlink.MavlinkBridge`."""

    def __init__(self, bridge) -> None:
        self.bridge = bridge
        self._pending: deque = deque()
        self._t_last = -np.inf
        self.samples = 0
        self.skipped = 0

    def until(self, t_end_s: float) -> Iterator[tuple[float, np.ndarray, np.ndarray]]:
        """Samples with time <= ``t_end_s`` not yet returned: (t, w_ib_b, f_b)."""
        self._pending.extend(self.bridge.drain_imu())
        while self._pending and self._pending[0].t <= t_end_s:
            s = self._pending.popleft()
            if not s.t > self._t_last:
                self.skipped += 1
                continue
            self._t_last = s.t
            self.samples += 1
            yield s.t, np.asarray(s.w_ib_b), np.asarray(s.f_b)


class MavlinkPose:
    """The rover's own pose from its autopilot (LOCAL_POSITION_NED or GLOBAL_POSITION_INT
    with ATTITUDE, `swarm_relnav.mavlink.pose_in`): the newest sample, on swarm time."""

    def __init__(self, bridge) -> None:
        self.bridge = bridge
        self.latest = None
        self.samples = 0

    def at(self, t_s: float):
        """The newest pose sample not after ``t_s`` (or the oldest one), None before any."""
        for s in self.bridge.drain_poses():
            self.samples += 1
            if self.latest is None or s.t >= self.latest.t:
                self.latest = s
        return self.latest
