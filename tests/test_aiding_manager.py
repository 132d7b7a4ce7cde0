"""The aiding manager's state machine, case by case, on a real InsEkf and simulated IMU.

A UAV circles (paper geometry: 8 m radius, 5 m/s, climbing); synthetic fixes
are the truth plus noise: radio 10 Hz, laser in bursts of 5 scans (40 Hz) every
5 s as in two plane crossings per circuit, a camera at 10 Hz. The radio's anchor
set holds a liveliness token from the start, as the radio host declares one. The
manager's ``update`` runs at 10 Hz like the agent's loop.
"""

import math

import numpy as np
import pytest

from swarm_relnav.aiding import AidingConfig, AidingManager, ResetConfig, ResetOnRejection
from swarm_relnav.bus import alive_key, key_of
from swarm_relnav.bus.liveliness import AliveEvent
from swarm_relnav.bus.subscription import Received, SeqTracker
from swarm_relnav.earth import Origin
from swarm_relnav.ekf import InsEkf
from swarm_relnav.errors import ConfigError, InputError
from swarm_relnav.imu import ImuErrorModel, ImuSpec, ideal_imu_batch
from swarm_relnav.rotation import dcm_to_quat
from swarm_relnav.sim.trajectory import CircleClimb
from swarm_relnav.wire import Health, RelativeFix

ORIGIN = Origin(52.27, 10.53, 80.0)
SPEC = ImuSpec.adis16488(200.0)
TRAJ = CircleClimb(radius_m=8.0, speed_m_s=5.0, height0_m=2.0, climb_rate_m_s=0.2)
RADIO = "as4-0123456789ab"
UAV = "uav1"
SIGMA = {"radio": 0.2, "laser": 0.05, "camera": 0.3, "sonar": 0.5}


def alive(agent, t, event="join", role="ugv"):
    return AliveEvent(event, role, agent, alive_key(role, agent), t)


class Radio:
    """10 Hz fixes while ``on(t)``; ``bias_n(t)`` adds a position error."""

    def __init__(self, src=RADIO, kind="radio", period_s=0.1, on=lambda t: True,
                 bias_n=lambda t: np.zeros(3)):
        self.src, self.kind, self.period_s, self.on, self.bias_n = src, kind, period_s, on, bias_n

    def due(self, t):
        k = round(t / self.period_s)
        return abs(t - k * self.period_s) < 1e-9 and self.on(t)


class Laser(Radio):
    """Bursts of 5 fixes 25 ms apart every 5 s from 2.5 s (two crossings per 10 s circuit)."""

    def __init__(self, src="ugv1", **kw):
        super().__init__(src=src, kind="laser", period_s=0.025, **kw)

    def due(self, t):
        return super().due(t) and t >= 2.5 and ((t - 2.5) % 5.0) < 0.124


class Flight:
    """One seeded flight: IMU → InsEkf → AidingManager, with fix sources and events."""

    def __init__(self, seed=0, duration_s=30.0, config=None, own_id=UAV):
        self.rng = np.random.default_rng(seed)
        n = int(round(duration_s * SPEC.rate_hz))
        self.t = np.arange(1, n + 1) / SPEC.rate_hz
        w, f = ideal_imu_batch(TRAJ, ORIGIN, self.t)
        self.w, self.f = ImuErrorModel(SPEC, np.random.default_rng(seed)).corrupt_batch(
            self.t, w, f)
        self.ekf = InsEkf(SPEC, ORIGIN)
        self.ekf.initialize(0.0, TRAJ.p_n(0.0), TRAJ.v_n(0.0), dcm_to_quat(TRAJ.C_nb(0.0)),
                            pos_std_m=0.1, vel_std_m_s=0.05, att_std_rad=0.005)
        self.mgr = AidingManager(self.ekf, config, own_id=own_id)
        # The radio host holds a token per anchor set it sends under (agents/beacon.py).
        self.mgr.on_alive(alive(RADIO, 0.0, role="radio"))
        self.k = 0
        self.seq = {}
        self.err = []  # (t, |p - p_true|)
        self.outcomes = []  # (t, kind, src, outcome)
        self.deliver = None  # None: straight to on_fix; else deliver(fix, t_rx)

    def fix(self, src, kind, t, bias_n=None, target=UAV, seq=None):
        sigma = SIGMA[kind]
        p = TRAJ.p_n(t) + self.rng.normal(0.0, sigma, 3)
        if bias_n is not None:
            p = p + bias_n
        if seq is None:
            seq = self.seq.get((src, kind), -1) + 1
        self.seq[(src, kind)] = seq
        return RelativeFix(src, seq, t, kind, target, p, np.eye(3) * sigma**2, p - np.zeros(3),
                           np.zeros(3), 10, 1, 0.9)

    def run(self, t_end, sources=(), events=(), each_step=None):
        """Fly to ``t_end``; ``events`` are (t, callable(mgr)) run once when t is reached."""
        events = sorted(events, key=lambda e: e[0])
        while self.k < self.t.size and self.t[self.k] <= t_end + 1e-9:
            tk = float(self.t[self.k])
            self.ekf.propagate(tk, self.w[self.k], self.f[self.k])
            while events and events[0][0] <= tk + 1e-9:
                events.pop(0)[1](self.mgr)
            for s in sources:
                if s.due(tk):
                    fix = self.fix(s.src, s.kind, tk, s.bias_n(tk))
                    out = self.deliver(fix, tk) if self.deliver else self.mgr.on_fix(fix)
                    self.outcomes.append((tk, s.kind, s.src, out))
            if each_step is not None:
                each_step(self, tk)
            if (self.k + 1) % 20 == 0:
                self.mgr.update(tk)
                self.err.append((tk, float(np.linalg.norm(self.ekf.p_n - TRAJ.p_n(tk)))))
            self.k += 1

    def switch_time(self, mode, after=0.0):
        return next(t for t, m, _ in self.mgr.timeline if m == mode and t >= after)

    def max_err(self, t0=0.0, t1=math.inf):
        return max(e for t, e in self.err if t0 <= t <= t1)


def _announce(*agents):
    return [(0.0, lambda m, a=a: m.on_alive(alive(a, 0.0))) for a in agents]


def test_radio_healthy_is_the_mode_and_laser_is_only_checked():
    fl = Flight(duration_s=12.0)
    fl.run(12.0, [Radio(), Laser()], _announce("ugv1"))
    m = fl.mgr
    assert [x[1] for x in m.timeline] == ["none", "radio"]
    assert m.timeline[1][0] == pytest.approx(0.1)
    assert m.fused["radio"] > 100 and m.fused["laser"] == 0
    laser = m.sources["laser"]
    assert laser.accepted >= 10 and laser.rejected == 0 and laser.healthy
    assert m.sources["radio"].healthy and m.sources["radio"].innovation_var_m2.shape == (3,)
    assert m.health_summary() == {"radio": "ok", "laser": "ok", "aiding": "ok"}
    assert m.resets == 0 and fl.max_err() < 0.5


def test_radio_stale_switches_to_laser_within_stale_time_plus_one_update():
    fl = Flight(duration_s=25.0)
    fl.run(25.0, [Radio(on=lambda t: t < 10.0), Laser()], _announce("ugv1"))
    m = fl.mgr
    t_switch = fl.switch_time("laser")
    last_radio = max(t for t, k, _, _ in fl.outcomes if k == "radio")
    stale_s = m.config.source("radio").stale_after_s
    assert last_radio < t_switch <= last_radio + stale_s + 0.1 + 1e-9
    assert "radio stale" in m.timeline[-1][2]
    assert m.mode == "laser" and m.fused["laser"] >= 10
    print(f"radio stale: last fix {last_radio:.3f} s, switch {t_switch:.3f} s, "
          f"max error on laser {fl.max_err(10.0):.3f} m")
    assert fl.max_err(10.0) < 1.0


def test_radio_sender_liveliness_lost_is_unhealthy_at_once():
    fl = Flight(duration_s=8.0)
    ev = [*_announce("ugv1", RADIO),
          (5.0, lambda m: m.on_alive(alive(RADIO, 5.0, "leave", role="radio")))]
    fl.run(8.0, [Radio(), Laser()], ev)
    m = fl.mgr
    assert fl.switch_time("laser") == pytest.approx(5.0)
    assert m.sources["radio"].reason == "not_alive" and not m.sources["radio"].alive
    after = [o for t, k, _, o in fl.outcomes if k == "radio" and t > 5.0]
    assert after and all(o.action == "dropped" and o.reason == "not_alive" for o in after)


def test_health_failed_makes_a_kind_unhealthy():
    fl = Flight(duration_s=9.0)
    ev = [*_announce("ugv1"),
          (3.0, lambda m: m.on_health(Health(UAV, 1, 3.0, {"radio": "failed"}))),
          (6.0, lambda m: m.on_health(Health("ugv1", 1, 6.0, {"laser": "failed"})))]
    fl.run(9.0, [Radio(), Laser()], ev)
    m = fl.mgr
    assert [x[1] for x in m.timeline] == ["none", "radio", "laser", "none"]
    assert m.timeline[2][0] == pytest.approx(3.0) and m.timeline[3][0] == pytest.approx(6.0)
    assert m.sources["radio"].reason == "health_failed"
    assert m.sources["laser"].health == "failed"
    assert m.health_summary()["aiding"] == "failed"


def test_biased_radio_is_caught_dropped_not_averaged_and_laser_takes_over():
    fl = Flight(duration_s=20.0)
    bias = np.array([2.0, 0.0, 0.0])
    radio = Radio(bias_n=lambda t: bias if t >= 10.0 else np.zeros(3))
    fl.run(20.0, [radio, Laser()], _announce("ugv1"))
    m = fl.mgr
    t_switch = fl.switch_time("laser")
    assert 10.0 < t_switch <= 10.0 + 0.1 * m.config.source("radio").max_rejects + 1e-9
    biased = [o for t, k, _, o in fl.outcomes if k == "radio" and t >= 10.0]
    assert not any(o.action == "fused" for o in biased)
    assert sum(not o.result.accepted for o in biased) > 0.5 * len(biased)
    assert m.sources["radio"].reason == "rejects" and m.mode == "laser"
    assert m.resets == 0
    # Not averaged in: the estimate stays near the truth, not pulled towards the bias.
    print(f"biased radio: switch at {t_switch:.3f} s, max error after {fl.max_err(10.0):.3f} m")
    assert fl.max_err(10.0) < 0.5


def test_recovery_back_to_radio_only_after_the_hysteresis():
    fl = Flight(duration_s=30.0)
    fl.run(30.0, [Radio(on=lambda t: not 10.0 <= t < 20.0), Laser()], _announce("ugv1"))
    m = fl.mgr
    cfg = m.config.source("radio")
    back = fl.switch_time("radio", after=15.0)
    hold = max(cfg.recover_hold_s, (cfg.recover_accepts - 1) * 0.1)
    assert 20.0 + hold - 1e-9 <= back <= 20.0 + hold + 0.15
    assert [x[1] for x in m.timeline] == ["none", "radio", "laser", "radio"]
    assert "recovered" in m.timeline[-1][2]
    checked = [o for t, k, _, o in fl.outcomes if k == "radio" and 20.0 <= t < back]
    assert len(checked) >= cfg.recover_accepts and all(o.action == "checked" for o in checked)


def test_both_gone_coasts_with_mode_none():
    cfg = AidingConfig.from_mapping({"laser": {"stale_after_s": 3.0}}, "test [aiding]")
    fl = Flight(duration_s=16.0, config=cfg)
    fl.run(16.0, [Radio(on=lambda t: t < 8.0), Laser(on=lambda t: t < 8.0)], _announce("ugv1"))
    m = fl.mgr
    assert [x[1] for x in m.timeline] == ["none", "radio", "laser", "none"]
    assert fl.switch_time("none", after=1.0) == pytest.approx(7.6 + 3.0, abs=0.11)
    assert "no healthy source" in m.mode_reason
    assert m.health_summary() == {"radio": "failed", "laser": "failed", "aiding": "failed"}


def test_camera_configured_last_is_used_when_radio_and_laser_are_gone():
    cfg = AidingConfig.from_mapping({"kinds": ["radio", "laser", "camera"],
                                     "laser": {"stale_after_s": 6.0}}, "test [aiding]")
    fl = Flight(duration_s=16.0, config=cfg)
    cam = Radio(src="cam7", kind="camera", on=lambda t: t >= 2.0)
    fl.run(16.0, [Radio(on=lambda t: t < 6.0), Laser(on=lambda t: t < 8.0), cam],
           _announce("ugv1"))
    m = fl.mgr
    assert [x[1] for x in m.timeline] == ["none", "radio", "laser", "camera"]
    assert fl.switch_time("camera") == pytest.approx(7.6 + 6.0, abs=0.11)
    assert m.fused["camera"] > 15 and m.mode == "camera"
    assert fl.max_err(6.0) < 1.0


# ------------------------------------------------------------------ anti-rogue


def _rx_feeder(fl):
    """Deliver fixes the way the bus does: a `Received` with the bus's SeqTracker status."""
    tracker = SeqTracker()

    def deliver(fix, t_rx):
        key = key_of(fix)
        status, lost = tracker.update(fix.src, key, fix.seq)
        return fl.mgr.on_fix(fix, Received(key, fix, None, t_rx, lost, status))
    fl.deliver = deliver
    return deliver


def _flood_run(config, sources):
    """10,000 fixes/s, 6-9 s, of positions ~11.6 m wrong, spoofing the alive UGV ugv1
    and continuing its sequence numbers."""
    fl = Flight(duration_s=14.0, config=config)
    deliver = _rx_feeder(fl)
    offset = np.array([10.0, -5.0, 3.0])
    outcomes = []

    def flood(fl, tk):
        if 6.0 <= tk < 9.0:
            for j in range(50):  # 50 per 5 ms IMU step
                seq = fl.seq.get(("ugv1", "laser"), -1) + 1
                outcomes.append(deliver(fl.fix("ugv1", "laser", tk, offset, seq=seq),
                                        tk + j * 1e-4))

    fl.run(14.0, sources, _announce("ugv1"), each_step=flood)
    assert len(outcomes) == 30000
    return fl, outcomes


@pytest.mark.slow
def test_flood_of_10000_fixes_per_s_on_a_spoofed_laser_sender_never_resets():
    # Laser is the only kind: nothing else is healthy, so only the rogue rules stand
    # between the flood and a reset onto its positions.
    fl, outcomes = _flood_run(AidingConfig(kinds=("laser",)), [Laser()])
    m = fl.mgr
    assert m.resets == 0 and fl.ekf.reset_count == 0
    assert m.rate_limited >= 29000
    assert not any(o.action == "fused" for o in outcomes)
    assert len(m.sources["laser"].senders) == 1
    print(f"flood, laser only: {m.rate_limited} rate-limited, max error "
          f"{fl.max_err(6.0):.3f} m (INS coasting), resets {m.resets}")
    assert fl.max_err(6.0) < 5.0
    # With radio healthy the flood changes nothing.
    fl, outcomes = _flood_run(None, [Radio(), Laser()])
    assert fl.mgr.resets == 0 and fl.mgr.mode == "radio"
    assert [x[1] for x in fl.mgr.timeline] == ["none", "radio"]
    print(f"flood, radio active: max error {fl.max_err(6.0):.3f} m")
    assert fl.max_err(6.0) < 0.5


def _offset_laser_run(seq_jump, duration_s=14.0):
    """Laser-only UAV whose (alive) UGV turns 10 m wrong at 6 s, 10 Hz: a reset case."""
    fl = Flight(duration_s=duration_s, config=AidingConfig(kinds=("laser",)))
    deliver = _rx_feeder(fl)
    offset = np.array([10.0, 0.0, 0.0])

    def wrong(fl, tk):
        k = round(tk / 0.1)
        if tk >= 6.0 and abs(tk - 0.1 * k) < 1e-9:
            seq = fl.seq[("ugv1", "laser")] + (1000 if seq_jump and k == 60 else 1)
            deliver(fl.fix("ugv1", "laser", tk, offset, seq=seq), tk)

    fl.run(duration_s, [Laser(on=lambda t: t < 6.0)], _announce("ugv1"), each_step=wrong)
    return fl


def test_continuous_rejection_of_a_sane_alive_sender_resets_but_a_seq_jump_never_does():
    sane = _offset_laser_run(seq_jump=False, duration_s=9.0)
    assert sane.mgr.resets == 1 and sane.ekf.reset_count == 1
    # the reset happened while reacquiring: the mode never left laser, which is healthy again
    assert [x[1] for x in sane.mgr.timeline] == ["none", "laser"]
    assert sane.mgr.sources["laser"].healthy
    jumped = _offset_laser_run(seq_jump=True, duration_s=9.0)
    assert jumped.mgr.resets == 0 and jumped.ekf.reset_count == 0
    assert jumped.mgr.sources["laser"].senders["ugv1"].suspect_reason == "seq gap"


def test_unknown_sender_never_resets():
    # Radio only, its real sender silent after 6 s; an unannounced "anchor set" sends
    # consistently wrong fixes at the radio rate with a clean sequence.
    rogue = Radio(src="as4-ffffffffffff", on=lambda t: t >= 6.0,
                  bias_n=lambda t: np.array([0.0, 8.0, 0.0]))
    # Radio requires a token: the rogue is dropped before the filter.
    fl = Flight(duration_s=12.0, config=AidingConfig(kinds=("radio",)))
    fl.run(12.0, [Radio(on=lambda t: t < 6.0), rogue])
    rogue_out = [o for _, _, s, o in fl.outcomes if s == rogue.src]
    assert rogue_out and all(o.reason == "not_announced" for o in rogue_out)
    assert rogue.src not in fl.mgr.sources["radio"].senders and fl.mgr.resets == 0
    # A radio that takes any id gates the rogue, and never resets onto it.
    cfg = AidingConfig.from_mapping({"kinds": ["radio"], "radio": {"require_alive": False}},
                                    "test [aiding]")
    fl = Flight(duration_s=12.0, config=cfg)
    fl.run(12.0, [Radio(on=lambda t: t < 6.0), rogue])
    m = fl.mgr
    assert m.resets == 0 and fl.ekf.reset_count == 0
    assert m.sources["radio"].senders["as4-ffffffffffff"].rejected > 40
    # On laser (require_alive) the same rogue is dropped before the filter.
    fl2 = Flight(duration_s=4.0, config=AidingConfig(kinds=("laser",)))
    fl2.run(4.0, [Laser(), Laser(src="ugv9", bias_n=lambda t: np.array([0.0, 8.0, 0.0]))],
            _announce("ugv1"))
    rogue_out = [o for _, _, s, o in fl2.outcomes if s == "ugv9"]
    assert rogue_out and all(o.reason == "not_announced" for o in rogue_out)
    assert "ugv9" not in fl2.mgr.sources["laser"].senders


def test_duplicates_and_unknown_targets_are_dropped_before_the_filter():
    fl = Flight(duration_s=2.0)
    fl.run(1.0, [Radio()])
    m = fl.mgr
    f = fl.fix(RADIO, "radio", fl.ekf.t)
    assert m.on_fix(f).action == "fused"
    dup = m.on_fix(f)
    assert (dup.action, dup.reason) == ("dropped", "duplicate")
    unk = m.on_fix(fl.fix(RADIO, "radio", fl.ekf.t, target="unknown"))
    assert (unk.action, unk.reason) == ("dropped", "unknown_target")
    m.on_alive(alive("as3-aaaaaaaaaaaa", fl.ekf.t, role="radio"))
    other = m.on_fix(fl.fix("as3-aaaaaaaaaaaa", "radio", fl.ekf.t, target="uav2"))
    assert other.reason == "other_target"
    assert m.on_fix(fl.fix("x", "sonar", fl.ekf.t)).reason == "unknown_kind"


def test_after_a_long_coast_the_laser_is_taken_back_at_once():
    # Laser only, silent 3-33 s: the INS drifts ~25 m, but its covariance grew with it,
    # so the returning fixes pass the gate and are fused from the first burst (no reset).
    fl = Flight(duration_s=45.0, config=AidingConfig(kinds=("laser",)))
    fl.run(45.0, [Laser(on=lambda t: not 3.0 <= t < 33.0)], _announce("ugv1"))
    m = fl.mgr
    coast_err = max(e for t, e in fl.err if t < 37.5)
    assert coast_err > 10.0
    assert [x[1] for x in m.timeline] == ["none", "laser", "none", "laser"]
    assert m.timeline[-1][0] == pytest.approx(37.5) and m.resets == 0
    print(f"coast error {coast_err:.1f} m, after the return {fl.max_err(38.0):.3f} m")
    assert fl.max_err(38.0) < 1.0 and m.sources["laser"].healthy


def test_rotating_sender_ids_keep_the_sender_table_bounded_and_token_holders_stay():
    # A radio that takes any id (the default drops unannounced ids before the table);
    # RADIO holds its token (Flight).
    cfg = AidingConfig.from_mapping({"kinds": ["radio"], "max_senders": 4,
                                     "radio": {"require_alive": False}}, "test [aiding]")
    fl = Flight(duration_s=3.0, config=cfg)
    fl.run(1.0, [Radio()])
    m = fl.mgr
    for j in range(200):
        m.on_fix(fl.fix(f"as4-{j:012x}", "radio", fl.ekf.t, np.array([0.0, 9.0, 0.0])))
    senders = m.sources["radio"].senders
    assert len(senders) == 4 and RADIO in senders
    assert m.resets == 0 and m.mode == "radio"


def test_manager_rejects_a_suspect_hold_shorter_than_the_reset_time():
    fl = Flight(duration_s=0.1)
    with pytest.raises(ConfigError, match="suspect_hold_s"):
        AidingManager(fl.ekf, AidingConfig(suspect_hold_s=0.5))
    with pytest.raises(ConfigError, match="suspect_hold_s"):
        AidingManager(fl.ekf, AidingConfig(suspect_hold_s=2.0), reset=ResetConfig(after_s=3.0))
    AidingManager(fl.ekf, AidingConfig(suspect_hold_s=0.5), reset=ResetConfig(after_s=0.5))
    with pytest.raises(ConfigError, match="min_rejects"):
        ResetConfig(min_rejects=0)
    with pytest.raises(InputError, match="event"):
        fl.mgr.on_alive(AliveEvent("maybe", "ugv", "ugv1", "k", 0.0))


# ------------------------------------------------------------------ reset policy


def _offset_source_run(seconds, allow_reset=True, config=None):
    """10 Hz fixes of one source on the circle, 30 m off from 4 s on, via ResetOnRejection."""
    fl = Flight(duration_s=seconds)
    src = ResetOnRejection(fl.ekf, config)
    results = []
    for k in range(fl.t.size):
        tk = float(fl.t[k])
        fl.ekf.propagate(tk, fl.w[k], fl.f[k])
        if (k + 1) % 20 == 0:
            offset = np.array([30.0, 0.0, 0.0]) if tk > 4.0 else np.zeros(3)
            z = TRAJ.p_n(tk) + fl.rng.normal(0.0, 0.1, 3) + offset
            results.append((tk, src.fuse(tk, z, np.eye(3) * 0.01, allow_reset=allow_reset)))
    return fl, results


def test_a_persistent_offset_is_gated_then_resets_once_after_the_reset_time():
    fl, results = _offset_source_run(8.0)
    before = [r for t, r in results if t <= 4.0]
    after = [(t, r) for t, r in results if t > 4.0]
    assert all(r.accepted for r in before)
    assert not after[0][1].accepted and after[0][1].test_ratio > 1.0
    resets = [t for t, r in after if r.reset]
    # The first rejection is at 4.1 s; 1 s of rejections (and >= 3 of them) reset at 5.1 s.
    assert resets == [pytest.approx(5.1)]
    assert fl.ekf.reset_count == 1
    # Following the source after the reset: the estimate sits on the shifted fixes.
    assert np.linalg.norm(fl.ekf.p_n - TRAJ.p_n(fl.ekf.t) - [30.0, 0, 0]) < 1.0
    # A longer reset time moves the reset with it.
    fl, results = _offset_source_run(8.0, config=ResetConfig(after_s=2.0))
    assert [t for t, r in results if r.reset] == [pytest.approx(6.1)]


def test_no_reset_when_the_caller_does_not_allow_it():
    fl, results = _offset_source_run(6.0, allow_reset=False)
    assert not any(r.reset for _, r in results) and fl.ekf.reset_count == 0
    assert not any(r.accepted for t, r in results if t > 4.0)
    # It coasted (drift of a few metres at most) instead of jumping onto the 30 m offset.
    assert np.linalg.norm(fl.ekf.p_n - TRAJ.p_n(fl.ekf.t)) < 10.0


def test_sequence_numbers_count_per_key_not_per_sender():
    """A UGV's fixes to "uav1" and to "unknown" are numbered separately (DESIGN 5.4)."""
    from swarm_relnav.aiding import AidingConfig, AidingManager
    from swarm_relnav.bus.subscription import Received
    from swarm_relnav.ekf import InsEkf
    from swarm_relnav.imu import ImuSpec
    from swarm_relnav.wire import RelativeFix

    ekf = InsEkf(ImuSpec.adis16488(), (52.0, 10.0, 80.0))
    ekf.initialize(0.0, [8.0, 0.0, -2.0], [0.0, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0])
    for k in range(1, 41):
        ekf.propagate(k / 200, [0.0, 0.0, 0.0], [0.0, 0.0, -9.81])
    m = AidingManager(ekf, AidingConfig.from_mapping(
        {"kinds": ["laser"], "laser": {"require_alive": False}}, "test"), own_id="uav1")

    def fix(seq, t):
        return RelativeFix("ugv1", seq, t, "laser", "uav1", np.array([8.0, 0.0, -2.0]),
                           np.eye(3) * 0.01, np.zeros(3), np.zeros(3), 10, 1, 0.9)

    outs = []
    for seq, key in ((0, "relnav/default/fix/laser/ugv1/uav1"),
                     (1, "relnav/default/fix/laser/ugv1/uav1"),
                     (0, "relnav/default/fix/laser/ugv1/unknown")):
        status = "first" if seq == 0 else "ok"
        outs.append(m.on_fix(fix(seq, 0.1 + 0.02 * len(outs)),
                             Received(key, None, None, 0.2, 0, status)))
    assert all(o.reason != "duplicate" for o in outs), [o.reason for o in outs]
