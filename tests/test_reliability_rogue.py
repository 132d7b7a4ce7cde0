"""Rogue traffic in-process: what must never reset the filter, and memory.

tests/test_aiding_manager.py already covers a 10,000 fixes/s flood on a spoofed
alive laser id, a forward sequence jump, an unannounced radio sender, and rotating
sender ids (bounded table). Here: a laser sender above its physical scan rate, a
sequence restart and a backward jump, a spoofer interleaved with the genuine
sender under its id, the memory held after 100,000 rogue fixes, and radio fixes
from a new unannounced id each (they would capture a radio that takes any id).

A UAV circles (8 m radius, 5 m/s, climbing) with the ADIS16488 at 200 Hz; its
only aiding is one alive laser UGV ("ugv1") whose fixes come as the bus delivers
them (a `Received` with the bus's `SeqTracker` status; the manager's clock is the
filter's time). From 6 s on, fixes under
the UGV's id are 10 m wrong: the positive control (tests/test_aiding_manager.py)
shows that from a sane sender at 10 Hz this resets the filter within ~1 s.
"""

import gc
import tracemalloc

import numpy as np
import pytest

from swarm_relnav.aiding import AidingConfig, AidingManager
from swarm_relnav.bus import alive_key, fix_key
from swarm_relnav.bus.liveliness import AliveEvent
from swarm_relnav.bus.subscription import Received, SeqTracker
from swarm_relnav.earth import Origin
from swarm_relnav.imu import ImuSpec
from swarm_relnav.sim.trajectory import CircleClimb
from swarm_relnav.wire import RelativeFix
from tests.conftest import ekf_on_truth, flight_imu

ORIGIN = Origin(52.27, 10.53, 80.0)
SPEC = ImuSpec.adis16488(200.0)
TRAJ = CircleClimb(radius_m=8.0, speed_m_s=5.0, height0_m=2.0, climb_rate_m_s=0.2)
UAV, UGV = "uav1", "ugv1"
SIGMA_M = 0.05
OFFSET_N = np.array([10.0, 0.0, 0.0])


class Flight:
    """IMU → InsEkf → AidingManager (laser only, ugv1 alive); fixes delivered via the bus path."""

    def __init__(self, duration_s, seed=0, config=None, bus=True):
        self.rng = np.random.default_rng(seed)
        self.t, self.w, self.f = flight_imu(SPEC, TRAJ, ORIGIN, duration_s, seed)
        self.ekf = ekf_on_truth(SPEC, ORIGIN, TRAJ)
        self.mgr = AidingManager(self.ekf, config or AidingConfig(kinds=("laser",)),
                                 own_id=UAV)
        self.mgr.on_alive(AliveEvent("join", "ugv", UGV, alive_key("ugv", UGV), 0.0))
        self.tracker = SeqTracker() if bus else None
        self.seq = -1
        self.err = []

    def fix(self, t, seq, src=UGV, offset_n=None, kind="laser"):
        p = TRAJ.p_n(t) + self.rng.normal(0.0, SIGMA_M, 3)
        if offset_n is not None:
            p = p + offset_n
        return RelativeFix(src, seq, t, kind, UAV, p, np.eye(3) * SIGMA_M**2, p,
                           np.zeros(3), 10, 1, 0.9)

    def send(self, t_rx, t, seq, src=UGV, offset_n=None):
        fix = self.fix(t, seq, src, offset_n)
        if self.tracker is None:
            return self.mgr.on_fix(fix)
        key = fix_key("laser", src, UAV)
        status, lost = self.tracker.update(src, key, seq)
        return self.mgr.on_fix(fix, Received(key, fix, None, t_rx, lost, status))

    def genuine(self, tk, t_end_s=6.0):
        """ugv1's real fixes: 40 Hz bursts of 5 scans every 5 s from 2.5 s, until ``t_end_s``."""
        k = round(tk / 0.025)
        if (abs(tk - 0.025 * k) < 1e-9 and 2.5 <= tk < t_end_s
                and ((tk - 2.5) % 5.0) < 0.124):
            self.seq += 1
            self.send(tk, tk, self.seq)

    def run(self, each_step):
        for k in range(self.t.size):
            tk = float(self.t[k])
            self.ekf.propagate(tk, self.w[k], self.f[k])
            each_step(self, k, tk)
            if k % 20 == 19:
                self.mgr.update(tk)
                self.err.append(float(np.linalg.norm(self.ekf.p_n - TRAJ.p_n(tk))))
        return self


def _no_reset(fl):
    assert fl.mgr.resets == 0 and fl.ekf.reset_count == 0


def test_a_laser_sender_above_its_scan_rate_is_never_fused_and_never_resets():
    # 50 Hz (one fix per 20 ms) against the laser's 40 Hz scan rate, clean sequence,
    # alive id: the same wrong fixes at 10 Hz reset the filter (the positive control).
    outcomes = []

    def step(fl, k, tk):
        fl.genuine(tk)
        if tk >= 6.0 and k % 4 == 3:
            fl.seq += 1
            outcomes.append(fl.send(tk, tk, fl.seq, offset_n=OFFSET_N))

    fl = Flight(10.0).run(step)
    _no_reset(fl)
    assert fl.mgr.rate_limited > 0.15 * len(outcomes)
    assert not any(o.action == "fused" for o in outcomes)
    assert fl.mgr.sources["laser"].senders[UGV].suspect_reason == "rate"
    print(f"laser at 50 Hz: {len(outcomes)} wrong fixes, {fl.mgr.rate_limited} rate-limited, "
          f"none fused, error at 10 s {fl.err[-1]:.2f} m (coasting)")


@pytest.mark.parametrize("jump", ["restart", "backward"])
def test_a_sequence_restart_or_backward_jump_never_resets(jump):
    def step(fl, k, tk):
        fl.genuine(tk)
        if tk >= 6.0 and k % 20 == 19:  # 10 Hz, the rate that resets from a sane sender
            if k == 1219:  # the second wrong fix
                fl.seq = -1 if jump == "restart" else fl.seq - 500
            fl.seq += 1
            fl.send(tk, tk, fl.seq, offset_n=OFFSET_N)

    fl = Flight(9.0)
    fl.seq = 999  # numbers to jump back from
    fl.run(step)
    _no_reset(fl)
    reason = fl.mgr.sources["laser"].senders[UGV].suspect_reason
    assert reason == ("seq restart" if jump == "restart" else "seq out_of_order")


def test_a_spoofer_interleaved_with_the_genuine_sender_never_resets_nor_pulls():
    # The genuine ugv1 keeps its bursts; a spoofer sends wrong fixes under its id at
    # 10 Hz with its own sequence counter from 6 s on.
    spoof_seq = [1000]

    def step(fl, k, tk):
        fl.genuine(tk, t_end_s=20.0)
        if tk >= 6.0 and k % 20 == 19:
            spoof_seq[0] += 1
            fl.send(tk, tk, spoof_seq[0], offset_n=OFFSET_N)

    fl = Flight(20.0).run(step)
    _no_reset(fl)
    s = fl.mgr.sources["laser"].senders[UGV]
    assert s.seq_anomalies > 10
    worst = max(fl.err[6 * 10:])
    print(f"interleaved spoofer: {s.seq_anomalies} sequence anomalies, mode "
          f"{fl.mgr.mode}, worst error after 6 s {worst:.2f} m")
    assert worst < 0.5 * np.linalg.norm(OFFSET_N)


@pytest.mark.slow
def test_memory_stays_bounded_over_100000_rogue_fixes():
    # 10,000 fixes/s for 10 s, 10 m wrong: under the alive UGV's id with a random sequence
    # number each IMU step (the same message repeated within a step), and one in 25 as a
    # camera (a plug-in kind: standby, any id accepted, so the sender table fills) from a
    # new id each time. In-process sequence tracking (the bus's own SeqTracker is measured
    # in test_bus_seq_tracker_memory_is_bounded_under_rotating_sender_ids). The first
    # 10,000 fixes are the warm-up (tables full).
    n_per_step = 50
    sent, mem = [0], {}

    def step(fl, k, tk):
        fl.genuine(tk, t_end_s=13.0)
        if tk < 2.5:
            return
        flood = fl.fix(tk, int(fl.rng.integers(0, 2**32)), UGV, OFFSET_N)
        for j in range(n_per_step):
            n = sent[0]
            fix = flood if j % 25 else fl.fix(tk, 0, f"cam-{n:012x}", OFFSET_N, "camera")
            fl.mgr.on_fix(fix)
            sent[0] = n + 1
            if sent[0] in (10_000, 100_000):
                gc.collect()
                mem[sent[0]] = tracemalloc.get_traced_memory()[0]

    fl = Flight(13.0, config=AidingConfig(kinds=("laser", "camera")), bus=False)
    tracemalloc.start()
    try:
        fl.run(step)
    finally:
        tracemalloc.stop()
    grown = mem[100_000] - mem[10_000]
    senders = sum(len(st.senders) for st in fl.mgr.sources.values())
    print(f"100,000 rogue fixes: traced memory {mem[10_000] / 1e6:.2f} MB after 10,000, "
          f"{grown / 1e3:+.1f} kB after 90,000 more; senders {senders}, "
          f"dropped {dict((k, v) for k, v in fl.mgr.dropped.items() if v)}, "
          f"resets {fl.mgr.resets}, mode changes {len(fl.mgr.timeline) - 1}")
    _no_reset(fl)
    assert grown < 50e3
    assert senders <= 2 * fl.mgr.config.max_senders
    assert fl.mgr.sources["camera"].rejected > 1000   # the rotating ids reached the check


def test_bus_seq_tracker_memory_is_bounded_under_rotating_sender_ids():
    tracker = SeqTracker()
    tracemalloc.start()
    try:
        mem = {}
        for n in range(40000):
            tracker.update(f"ugv-{n:08d}", fix_key("laser", f"ugv-{n:08d}", UAV), 0)
            if n + 1 in (20000, 40000):
                gc.collect()
                mem[n + 1] = tracemalloc.get_traced_memory()[0]
    finally:
        tracemalloc.stop()
    grown = mem[40000] - mem[20000]
    print(f"SeqTracker: {grown} B more after 20,000 more sender ids "
          f"({tracker.streams} streams kept)")
    assert grown < 10e3
    assert tracker.streams <= tracker.max_streams


GENUINE_RADIO = "as4-0123456789ab"


def _rotating_radio_ids(config, with_rogue=True):
    """Radio only; the real anchor set (holding its token) at 10 Hz until 6 s, then silent;
    from 6 s a rogue at 100 Hz, 10 m wrong, each fix from a new id (never a token)."""
    genuine, rogue = [0], []

    def step(fl, k, tk):
        if k % 20 == 19 and tk < 6.0:
            fl.mgr.on_fix(fl.fix(tk, genuine[0], GENUINE_RADIO, None, "radio"))
            genuine[0] += 1
        if with_rogue and tk >= 6.0 and k % 2 == 1:
            fix = fl.fix(tk, 0, f"as4-{len(rogue) + 1:012x}", OFFSET_N, "radio")
            rogue.append(fl.mgr.on_fix(fix))

    fl = Flight(30.0, config=config, bus=False)
    fl.mgr.on_alive(AliveEvent("join", "radio", GENUINE_RADIO,
                               alive_key("radio", GENUINE_RADIO), 0.0))
    return fl.run(step), rogue


def test_rotating_unannounced_radio_ids_cannot_capture_the_estimate():
    # Positive control: a radio that takes any id keeps the kind healthy on the rogue's
    # rejected fixes (no id reaches max_rejects) until the coasting covariance lets them
    # through, and the estimate is captured, without any reset.
    open_cfg = AidingConfig.from_mapping({"kinds": ["radio"], "radio": {"require_alive": False}},
                                         "test [aiding]")
    captured, _ = _rotating_radio_ids(open_cfg)
    _no_reset(captured)
    assert captured.err[-1] > 0.5 * np.linalg.norm(OFFSET_N)
    # The default radio needs a token per anchor set: every rogue fix is dropped before
    # the sender table and the filter, and the run is the rogue-free run bit for bit.
    radio_only = AidingConfig(kinds=("radio",))
    fl, rogue = _rotating_radio_ids(radio_only)
    clean, _ = _rotating_radio_ids(radio_only, with_rogue=False)
    _no_reset(fl)
    assert rogue and all((o.action, o.reason) == ("dropped", "not_announced") for o in rogue)
    assert list(fl.mgr.sources["radio"].senders) == [GENUINE_RADIO]
    assert np.array_equal(fl.ekf.p_n, clean.ekf.p_n) and np.array_equal(fl.ekf.P, clean.ekf.P)
    assert fl.mgr.fused == clean.mgr.fused and fl.mgr.mode == "none"
    print(f"rotating radio ids: taking any id, {captured.mgr.fused['radio']} fused and error "
          f"{captured.err[-1]:.2f} m at 30 s (pos std {np.max(captured.ekf.pos_std_m):.3f} m); "
          f"with tokens required, {len(rogue)} of {len(rogue)} dropped as not_announced, "
          f"estimate identical to the rogue-free run (coasting, error {fl.err[-1]:.2f} m)")
