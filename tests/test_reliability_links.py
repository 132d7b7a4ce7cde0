"""Lossy, delayed, duplicated and reordered fix links.

A UAV circles (8 m radius, 5 m/s, climbing) with the ADIS16488 at 100 Hz; a radio
source makes a fix of the true position plus 0.1 m noise every 0.2 s (5 Hz). The
link drops 30 % of them, delays the rest by 0 to 0.5 s (the filter's history),
duplicates 10 % (the copy with its own delay), and delays 5 % past the history.
Fixes therefore arrive out of order with their original ``seq``. Even seeds
deliver them as the bus does (a `Received` with the bus's `SeqTracker` status),
odd seeds in-process (the manager tracks the sequence itself).
"""

import heapq
from collections import Counter

import numpy as np
import pytest
from scipy.stats import chi2

from swarm_relnav.aiding import AidingConfig, AidingManager
from swarm_relnav.aiding.config import SourceConfig
from swarm_relnav.bus import fix_key
from swarm_relnav.bus.subscription import Received, SeqTracker
from swarm_relnav.earth import Origin
from swarm_relnav.ekf import InsEkf
from swarm_relnav.imu import ImuErrorModel, ImuSpec, ideal_imu_batch
from swarm_relnav.rotation import dcm_to_quat, quat_mul, rotvec_to_quat
from swarm_relnav.sim.trajectory import CircleClimb
from swarm_relnav.wire import RelativeFix

ORIGIN = Origin(52.27, 10.53, 80.0)
SPEC = ImuSpec.adis16488(100.0)
TRAJ = CircleClimb(radius_m=8.0, speed_m_s=5.0, height0_m=2.0, climb_rate_m_s=0.2)
CHI2_3_95 = chi2.ppf(0.95, 3)
SIGMA_M = 0.1
FIX_PERIOD_S = 0.2
SRC, UAV = "as4-0123456789ab", "uav1"
P_DROP, P_DUP, P_STALE = 0.3, 0.1, 0.05
HISTORY_S = InsEkf(SPEC, ORIGIN).config.history_s
# A 5 Hz source delayed by up to 0.5 s can deliver ~3 fixes at once, plus copies:
# the burst allows for that; a 1.5 s staleness rides out the loss runs of 30 % drops.
CONFIG = AidingConfig(kinds=("radio",), sources={"radio": SourceConfig(
    stale_after_s=1.5, max_rate_hz=20.0, rate_burst=8, reject_window_s=1.0, max_rejects=5,
    recover_accepts=10, recover_hold_s=2.0, trusted=True)})


def _deliveries(rng, t_end_s):
    """Heap of (t_rx, order, fix): the link's schedule of what arrives when."""
    heap, order = [], 0
    for seq, t in enumerate(np.arange(1, int(t_end_s / FIX_PERIOD_S) + 1) * FIX_PERIOD_S):
        t = float(t)
        if rng.random() < P_DROP:
            continue
        p = TRAJ.p_n(t) + rng.normal(0.0, SIGMA_M, 3)
        fix = RelativeFix(SRC, seq, t, "radio", UAV, p, np.eye(3) * SIGMA_M**2, p,
                          np.zeros(3), 0, 1, 1.0)
        copies = 2 if rng.random() < P_DUP else 1
        for _ in range(copies):
            if rng.random() < P_STALE:
                delay = rng.uniform(HISTORY_S + 0.05, 1.0)
            else:
                delay = rng.uniform(0.0, HISTORY_S - 0.02)
            heapq.heappush(heap, (t + delay, order, fix))
            order += 1
    return heap


def _run(seed, t_end_s=30.0):
    rng = np.random.default_rng(seed)
    t = np.arange(1, int(round(t_end_s * SPEC.rate_hz)) + 1) / SPEC.rate_hz
    w, f = ideal_imu_batch(TRAJ, ORIGIN, t)
    wm, fm = ImuErrorModel(SPEC, np.random.default_rng(500 + seed)).corrupt_batch(t, w, f)
    p0 = TRAJ.p_n(0.0) + rng.normal(0, 0.1, 3)
    v0 = TRAJ.v_n(0.0) + rng.normal(0, 0.05, 3)
    q0 = quat_mul(rotvec_to_quat(rng.normal(0, 0.005, 3)), dcm_to_quat(TRAJ.C_nb(0.0)))
    ekf = InsEkf(SPEC, ORIGIN)
    ekf.initialize(0.0, p0, v0, q0, pos_std_m=0.1, vel_std_m_s=0.05, att_std_rad=0.005)
    mgr = AidingManager(ekf, CONFIG, own_id=UAV)
    tracker = SeqTracker() if seed % 2 == 0 else None
    key = fix_key("radio", SRC, UAV)
    heap = _deliveries(rng, t_end_s)
    seen: set[int] = set()
    log = []  # (seq, age_s, delivered after a higher seq, copy of one delivered, outcome)
    nees = []
    high = -1
    for k in range(t.size):
        tk = float(t[k])
        ekf.propagate(tk, wm[k], fm[k])
        while heap and heap[0][0] <= tk:
            _, _, fix = heapq.heappop(heap)
            if tracker is None:
                out = mgr.on_fix(fix)
            else:
                status, lost = tracker.update(fix.src, key, fix.seq)
                out = mgr.on_fix(fix, Received(key, fix, None, tk, lost, status))
            log.append((fix.seq, tk - fix.t, fix.seq < high, fix.seq in seen, out))
            seen.add(fix.seq)
            high = max(high, fix.seq)
        if k % 10 == 9:
            mgr.update(tk)
        if k % 50 == 49:
            e = ekf.p_n - TRAJ.p_n(tk)
            nees.append(float(e @ np.linalg.solve(ekf.pos_cov_n, e)))
    return np.array(nees), log, mgr, ekf


@pytest.mark.slow
def test_lossy_delayed_duplicated_reordered_links_stay_consistent():
    inside, totals = [], Counter()
    for seed in range(20):
        nees, log, mgr, ekf = _run(seed)
        inside.append(nees < CHI2_3_95)
        fused = Counter(seq for seq, _, _, _, o in log if o.action == "fused")
        # every fix is fused at most once, and the filter fused exactly what the manager did
        assert max(fused.values()) == 1
        assert ekf.fused_count == sum(mgr.fused.values()) == sum(fused.values())
        copies = [o for _, _, _, dup, o in log if dup]
        assert all(o.action == "dropped" and o.reason in ("duplicate", "too_old")
                   for o in copies)
        # nothing older than the history (plus one IMU interval) reaches the state
        assert all(age <= HISTORY_S + SPEC.dt_s + 1e-9
                   for _, age, _, _, o in log if o.action == "fused")
        stale = [(dup, o) for _, age, _, dup, o in log if age > HISTORY_S + SPEC.dt_s]
        assert all(o.reason == "too_old" for dup, o in stale if not dup)
        assert mgr.dropped["too_old"] == sum(o.reason == "too_old" for _, o in stale) > 0
        late = [o for _, age, late, dup, o in log
                if late and not dup and age <= HISTORY_S + SPEC.dt_s]
        assert mgr.resets == 0
        totals.update(
            delivered=len(log), fused=sum(fused.values()), copies=len(copies),
            copies_dropped_dup=sum(o.reason == "duplicate" for o in copies),
            too_old=mgr.dropped["too_old"], late_originals=len(late),
            late_fused=sum(o.action == "fused" for o in late),
            rejected=mgr.rejected, rate_limited=mgr.rate_limited,
            mode_changes=len(mgr.timeline) - 1)
    frac = float(np.mean(inside))
    print(f"lossy links, 20 runs x 30 s: NEES in95 {frac:.3f}; {dict(totals)}")
    assert frac >= 0.80
    # out-of-order originals within the history are fused, not discarded
    assert totals["late_fused"] == totals["late_originals"] > 100


@pytest.mark.parametrize("bus", [False, True], ids=["in_process", "received"])
def test_a_late_copy_after_newer_fixes_is_a_duplicate(bus):
    ekf = InsEkf(SPEC, ORIGIN)
    ekf.initialize(0.0, TRAJ.p_n(0.0), TRAJ.v_n(0.0), dcm_to_quat(TRAJ.C_nb(0.0)),
                   pos_std_m=0.1, vel_std_m_s=0.05, att_std_rad=0.005)
    w, f = ideal_imu_batch(TRAJ, ORIGIN, np.arange(1, 101) / SPEC.rate_hz)
    for k in range(100):
        ekf.propagate((k + 1) / SPEC.rate_hz, w[k], f[k])
    # all sent at one instant: a burst large enough that the rate limit stays out of it
    config = AidingConfig(kinds=("radio",), sources={"radio": SourceConfig(rate_burst=16)})
    mgr = AidingManager(ekf, config, own_id=UAV)
    tracker, key = SeqTracker(), fix_key("radio", SRC, UAV)

    def fix(seq, t):
        p = TRAJ.p_n(t)
        return RelativeFix(SRC, seq, t, "radio", UAV, p, np.eye(3) * SIGMA_M**2, p,
                           np.zeros(3), 0, 1, 1.0)

    def send(fx):
        if not bus:
            return mgr.on_fix(fx)
        status, lost = tracker.update(fx.src, key, fx.seq)
        return mgr.on_fix(fx, Received(key, fx, None, ekf.t, lost, status))

    assert send(fix(0, 0.7)).action == "checked"  # the first fix selects the mode
    a, b, c = fix(1, 0.8), fix(2, 0.9), fix(3, 1.0)
    assert [send(x).action for x in (a, c, b)] == ["fused"] * 3  # b late: still fused
    for x in (b, a, c, a):
        o = send(x)
        assert (o.action, o.reason) == ("dropped", "duplicate")
    assert ekf.fused_count == 3 and mgr.dropped["duplicate"] == 4
    # after a jump beyond the window the new window works the same way
    assert send(fix(500, 1.0)).reason == "ok"
    assert send(fix(499, 1.0)).action == "fused"
    assert send(fix(499, 1.0)).reason == "duplicate"
