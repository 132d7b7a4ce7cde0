"""Numerical health: an hour of flight, NaN and singular inputs.

The filter's P must stay symmetric positive definite, its quaternion unit and
every number finite; a NaN IMU sample is refused (`InputError`) and a fix with a
singular covariance, which the wire accepts (any PSD matrix, zero included), is
dropped and counted by the aiding manager; neither changes the state.
"""

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.stats import chi2

from swarm_relnav.aiding import AidingConfig, AidingManager, ResetOnRejection
from swarm_relnav.bus.liveliness import AliveEvent
from swarm_relnav.earth import Origin
from swarm_relnav.ekf import InsEkf
from swarm_relnav.errors import InputError
from swarm_relnav.imu import ImuErrorModel, ImuSpec, ideal_imu_batch
from swarm_relnav.rotation import dcm_to_quat
from swarm_relnav.sim.trajectory import CircleClimb
from swarm_relnav.wire import RelativeFix, decode, encode
from swarm_relnav.wire.errors import DecodeError

ORIGIN = Origin(52.27, 10.53, 80.0)
SPEC = ImuSpec.adis16488(100.0)
TRAJ = CircleClimb(radius_m=8.0, speed_m_s=5.0, height0_m=10.0, climb_rate_m_s=0.0)
SIGMA_M = 0.1
SRC, UAV = "as4-0123456789ab", "uav1"


def _ekf():
    ekf = InsEkf(SPEC, ORIGIN)
    ekf.initialize(0.0, TRAJ.p_n(0.0), TRAJ.v_n(0.0), dcm_to_quat(TRAJ.C_nb(0.0)),
                   pos_std_m=0.1, vel_std_m_s=0.05, att_std_rad=0.005)
    return ekf


def _health(ekf):
    """(relative asymmetry of P, |q| - 1, every number finite); raises if P has no Cholesky.

    A source-bias block no sender has held yet has zero variance (known zero, never
    observed): P is tested on the states with a variance."""
    P = ekf.P
    used = np.diag(P) > 0.0
    np.linalg.cholesky(P[np.ix_(used, used)])
    asym = float(np.max(np.abs(P - P.T)) / np.max(np.abs(P)))
    finite = all(np.all(np.isfinite(x)) for x in (P, ekf.p_n, ekf.v_n, ekf.q_nb,
                                                  ekf.accel_bias_m_s2, ekf.gyro_bias_rad_s))
    return asym, abs(float(np.linalg.norm(ekf.q_nb)) - 1.0), finite


def _snapshot(ekf):
    return (ekf.t, ekf.p_n, ekf.v_n, ekf.q_nb, ekf.P, ekf.accel_bias_m_s2, ekf.gyro_bias_rad_s)


def _assert_unchanged(before, ekf):
    for a, b in zip(before, _snapshot(ekf), strict=True):
        np.testing.assert_array_equal(a, b)


@pytest.mark.slow
def test_an_hour_of_flight_keeps_p_positive_definite_q_unit_and_no_nan():
    ekf = _ekf()
    source = ResetOnRejection(ekf)   # a run of rejected fixes would reset, as on a UAV
    err = ImuErrorModel(SPEC, np.random.default_rng(3))
    rng = np.random.default_rng(4)
    chunk_s, n_chunk = 60.0, int(60.0 * SPEC.rate_hz)
    worst_asym = worst_q = 0.0
    nees = []
    for c in range(60):
        t = c * chunk_s + np.arange(1, n_chunk + 1) / SPEC.rate_hz
        w, f = err.corrupt_batch(t, *ideal_imu_batch(TRAJ, ORIGIN, t))
        for k in range(n_chunk):
            tk = float(t[k])
            ekf.propagate(tk, w[k], f[k])
            if k % 100 == 99:  # a fix every 1 s
                source.fuse(tk, TRAJ.p_n(tk) + rng.normal(0, SIGMA_M, 3),
                            np.eye(3) * SIGMA_M**2)
        asym, dq, finite = _health(ekf)
        assert finite and asym <= 1e-9 and dq <= 1e-9, (c, asym, dq)
        worst_asym, worst_q = max(worst_asym, asym), max(worst_q, dq)
        e = ekf.p_n - TRAJ.p_n(ekf.t)
        nees.append(float(e @ np.linalg.solve(ekf.pos_cov_n, e)))
    in95 = float(np.mean(np.array(nees) < chi2.ppf(0.95, 3)))
    eig = np.linalg.eigvalsh(ekf.P)
    print(f"1 h at 100 Hz: max |P-P^T|/max|P| {worst_asym:.1e}, max ||q|-1| {worst_q:.1e}, "
          f"eig(P) {eig.min():.2e}..{eig.max():.2e}, fused {ekf.fused_count}, rejected "
          f"{ekf.rejected_count}, resets {ekf.reset_count}, NEES in95 {in95:.2f} (60 epochs)")
    assert ekf.t == pytest.approx(3600.0)
    assert ekf.fused_count >= 3500 and ekf.reset_count == 0
    assert in95 >= 0.8


def _flown(seconds=1.0):
    ekf = _ekf()
    t = np.arange(1, int(seconds * SPEC.rate_hz) + 1) / SPEC.rate_hz
    w, f = ImuErrorModel(SPEC, np.random.default_rng(0)).corrupt_batch(
        t, *ideal_imu_batch(TRAJ, ORIGIN, t))
    for k in range(t.size):
        ekf.propagate(t[k], w[k], f[k])
    return ekf, w[-1], f[-1]


@pytest.mark.parametrize("which, value", [("w", math.nan), ("f", math.nan), ("w", math.inf),
                                          ("f", -math.inf)])
def test_a_nan_imu_sample_is_refused_and_changes_nothing(which, value):
    ekf, w, f = _flown()
    before = _snapshot(ekf)
    bad_w, bad_f = w.copy(), f.copy()
    (bad_w if which == "w" else bad_f)[1] = value
    with pytest.raises(InputError, match="must be finite"):
        ekf.propagate(ekf.t + SPEC.dt_s, bad_w, bad_f)
    with pytest.raises(InputError, match="IMU time must be finite"):
        ekf.propagate(math.nan, w, f)
    _assert_unchanged(before, ekf)
    ekf.propagate(ekf.t + SPEC.dt_s, w, f)  # the next good sample carries on
    assert all(_health(ekf)[2:])


def _manager():
    ekf, _, _ = _flown()
    mgr = AidingManager(ekf, AidingConfig(kinds=("radio",)), own_id=UAV)
    # The anchor set's token, as the radio host declares it.
    mgr.on_alive(AliveEvent("join", "radio", SRC, f"relnav/default/alive/radio/{SRC}", ekf.t))
    return ekf, mgr


def _wire_fix(ekf, seq, cov, dp=(0.0, 0.0, 0.0), dt=0.0):
    t = ekf.t - dt
    p = TRAJ.p_n(t) + np.asarray(dp)
    fix = RelativeFix(SRC, seq, t, "radio", UAV, p, np.eye(3) * SIGMA_M**2, p, np.zeros(3),
                      0, 1, 1.0)
    return decode(encode(dataclasses.replace(fix, cov_n=np.asarray(cov, dtype=float))))


@pytest.mark.parametrize("cov", [
    np.zeros((3, 3)),
    np.diag([0.01, 0.01, 0.0]),
    np.outer([1.0, 2.0, 3.0], [1.0, 2.0, 3.0]) * 0.01,
    np.diag([1.0, 1.0, 1e-14]),
], ids=["zero", "rank2", "rank1", "cond1e14"])
def test_a_singular_fix_covariance_from_the_wire_is_dropped_and_counted(cov):
    ekf, mgr = _manager()
    assert mgr.on_fix(_wire_fix(ekf, 0, np.eye(3) * SIGMA_M**2)).action == "checked"
    before = _snapshot(ekf)
    out = mgr.on_fix(_wire_fix(ekf, 1, cov))
    assert (out.action, out.reason) == ("dropped", "singular_cov")
    assert mgr.dropped["singular_cov"] == 1 and ekf.fused_count == 0
    _assert_unchanged(before, ekf)
    assert mgr.on_fix(_wire_fix(ekf, 2, np.eye(3) * SIGMA_M**2)).action == "fused"


_psd = st.tuples(
    st.lists(st.floats(-1e3, 1e3), min_size=9, max_size=9),
    st.sampled_from([0, 1, 2, 3, 3, 3, 3]),   # rank; mostly full, as real fixes
    st.floats(-8, 4),
).map(lambda a: (lambda A, r, s: (A[:, :r] @ A[:, :r].T) * 10.0**s)(
    np.array(a[0]).reshape(3, 3) / 1e3, a[1], a[2]))


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(cov=_psd, dp=st.tuples(*[st.floats(-1e4, 1e4) | st.floats(-0.3, 0.3)] * 3),
       dt=st.floats(0.0, 0.6),
       seq=st.integers(0, 2**32 - 1))
def test_any_wire_valid_fix_keeps_the_filter_healthy(cov, dp, dt, seq):
    ekf, mgr = _manager()
    try:
        fix = _wire_fix(ekf, seq, 0.5 * (cov + cov.T), dp, dt)
    except DecodeError:   # the wire refused it (not PSD within its tolerance)
        return
    for _ in range(3):  # the first selects the mode, the next are fused or rejected
        mgr.on_fix(fix)
        fix = dataclasses.replace(fix, seq=(fix.seq + 1) % 2**32)
    asym, dq, finite = _health(ekf)
    assert finite and asym <= 1e-9 and dq <= 1e-9


@pytest.mark.slow
def test_swarm_large_keeps_every_filter_healthy():
    """The whole swarm_large scenario, every UAV's filter checked each 10 s of flight.

    CI flies 60 s; ``RELNAV_HEALTH_S=3600`` flies a simulated hour
    (the figures in docs/reliability.md come from that run).
    """
    import os

    from agents.runner import SwarmRunner
    from agents.scenario import load_scenario, resolve_scenario

    duration_s = float(os.environ.get("RELNAV_HEALTH_S", "60"))
    sc = dataclasses.replace(load_scenario(resolve_scenario("swarm_large")),
                             duration_s=duration_s)
    runner = SwarmRunner(sc, out_dir=None, trace=False)
    worst = {"asym": 0.0, "dq": 0.0}
    checks = []
    record = runner.on_state

    def on_state(agent, t):
        record(agent, t)
        if math.isclose(t % 10.0, 0.0, abs_tol=1e-6) or math.isclose(t % 10.0, 10.0,
                                                                      abs_tol=1e-6):
            asym, dq, finite = _health(agent.ekf)
            assert finite and asym <= 1e-9 and dq <= 1e-9, (agent.id, t, asym, dq)
            worst["asym"], worst["dq"] = max(worst["asym"], asym), max(worst["dq"], dq)
            P = agent.ekf.P
            used = np.diag(P) > 0.0
            checks.append(float(np.linalg.eigvalsh(P[np.ix_(used, used)]).min()))

    runner.on_state = on_state
    result = runner.run()
    uavs = result.metrics["uavs"]
    print(f"swarm_large {duration_s:.0f} s: {len(checks)} filter checks, max |P-P^T|/max|P| "
          f"{worst['asym']:.1e}, max ||q|-1| {worst['dq']:.1e}, min eig(P) {min(checks):.1e}; "
          f"resets {sum(u['resets'] for u in uavs.values())}, wall {result.wall_s:.0f} s")
    assert len(checks) >= len(sc.uavs) * int(duration_s / 10.0) - len(sc.uavs)
