"""Sources that say what their fixes share: the wire fields, the filter's bias states, and
the aiding manager that fuses every declaring sender with its bias and cross-checks them."""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import make_fix

from swarm_relnav.aiding import AidingConfig, AidingManager, SourceConfig
from swarm_relnav.earth import Origin
from swarm_relnav.ekf import CORE_LAYOUT, InsEkf, bias_layout, bias_slots
from swarm_relnav.errors import InputError
from swarm_relnav.imu import ImuSpec, measured_imu
from swarm_relnav.rotation import dcm_to_quat
from swarm_relnav.sim.trajectory import CircleClimb
from swarm_relnav.wire import DecodeError, decode, encode, from_dict, to_dict

ORIGIN = Origin(52.27, 10.53, 80.0)
B_LASER = np.diag([0.04, 0.04, 0.09])


# ------------------------------------------------------------------------ wire
def test_the_shared_part_travels_and_its_absence_is_none():
    fx = make_fix(cov_n=np.diag([0.05, 0.06, 0.1]), bias_cov_n=B_LASER, bias_tau_s=600.0)
    back = decode(encode(fx))
    assert back == fx
    np.testing.assert_array_equal(back.bias_cov_n, B_LASER)
    assert back.bias_tau_s == 600.0
    old = decode(encode(make_fix()))
    assert old.bias_cov_n is None and old.bias_tau_s is None
    assert "bias_cov_n" not in to_dict(make_fix())


def test_integers_from_other_encoders_are_taken_as_floats_in_the_new_fields():
    d = to_dict(make_fix(cov_n=np.eye(3), bias_cov_n=np.eye(3) * 0.5, bias_tau_s=30.0))
    d["bias_cov_n"] = [1 if x == 1.0 else 0 for x in np.eye(3).ravel()]
    d["cov_n"] = [2 if x else 0 for x in np.eye(3).ravel()]
    d["bias_tau_s"] = 30
    fx = from_dict(d)
    assert fx.bias_cov_n.dtype == np.float64 and fx.bias_tau_s == 30.0


@pytest.mark.parametrize("change, match", [
    ({"bias_tau_s": None}, "without bias_tau_s"),
    ({"bias_cov_n": None}, "without bias_cov_n"),
    ({"bias_tau_s": 0.0}, "must be > 0"),
    ({"bias_cov_n": np.diag([0.02, 0.02, 0.5])}, "exceeds cov_n"),
    ({"bias_cov_n": np.diag([-0.01, 0.0, 0.0])}, "not positive semi-definite"),
])
def test_a_bad_shared_part_is_refused_by_name(change, match):
    args = dict(cov_n=np.diag([0.05, 0.06, 0.1]), bias_cov_n=B_LASER, bias_tau_s=600.0)
    args.update(change)
    with pytest.raises(DecodeError, match=match):
        make_fix(**args)
    d = to_dict(make_fix())
    for k, v in args.items():
        if k.startswith("bias") and v is not None:
            d[k] = v.ravel().tolist() if isinstance(v, np.ndarray) else v
    d["cov_n"] = args["cov_n"].ravel().tolist()
    with pytest.raises(DecodeError, match=match):
        from_dict(d)


# ---------------------------------------------------------------------- filter
def _ekf(n_bias: int, pos_std=0.05) -> InsEkf:
    traj = CircleClimb()
    ekf = InsEkf(ImuSpec.adis16488(), ORIGIN, layout=bias_layout(n_bias))
    ekf.initialize(0.0, traj.p_n(0.0), traj.v_n(0.0), dcm_to_quat(traj.C_nb(0.0)),
                   pos_std_m=pos_std, vel_std_m_s=0.05, att_std_rad=0.005,
                   extra_std=dict.fromkeys(bias_slots(ekf.layout), 0.0))
    return ekf


def _samples(t1: float, seed: int = 0):
    return list(measured_imu(CircleClimb(), ORIGIN, ImuSpec.adis16488(), 0.0, t1,
                             np.random.default_rng(seed)))


def test_a_bias_block_is_gauss_markov_with_its_declared_stationary_covariance():
    ekf = _ekf(1)
    B = np.diag([0.04, 0.01, 0.09])
    assert ekf.start_bias(0.0, "bias0", B, 2.0)
    for s in _samples(6.0):
        ekf.propagate(s.t, s.w_ib_b, s.f_b)
    _, cov = ekf.bias("bias0")
    np.testing.assert_allclose(cov, B, rtol=1e-9, atol=1e-15)
    # A bias learnt from a fix decays with exp(-t / tau) while nothing observes it.
    ekf.fuse_position(ekf.t, ekf.p_n + [0.3, 0.0, 0.0], np.eye(3) * 1e-4, bias="bias0")
    b0 = ekf.bias("bias0")[0]
    t0 = ekf.t
    for s in _samples(8.0)[len(_samples(6.0)):]:
        ekf.propagate(s.t, s.w_ib_b, s.f_b)
    np.testing.assert_allclose(ekf.bias("bias0")[0], b0 * math.exp(-(ekf.t - t0) / 2.0),
                               rtol=1e-6)


def test_a_bias_started_in_the_past_is_replayed_like_a_fix():
    samples = _samples(4.0, seed=3)
    rng = np.random.default_rng(5)
    fixes = {k: samples[k].t for k in range(100, len(samples) - 30, 40)}
    truth = CircleClimb()
    z = {k: truth.p_n(t) + [0.2, -0.1, 0.05] + rng.normal(0, 0.05, 3) for k, t in fixes.items()}
    a, b = _ekf(2), _ekf(2)
    for k, s in enumerate(samples):
        a.propagate(s.t, s.w_ib_b, s.f_b)
        b.propagate(s.t, s.w_ib_b, s.f_b)
        if k == 100:
            a.start_bias(s.t, "bias1", B_LASER, 600.0)
        if k in fixes:
            a.fuse_position(fixes[k], z[k], np.eye(3) * 0.0025, bias="bias1")
        if k - 30 == 100:      # b hears of the source 30 samples (0.15 s) late
            b.start_bias(samples[100].t, "bias1", B_LASER, 600.0)
        if k - 30 in fixes:
            b.fuse_position(fixes[k - 30], z[k - 30], np.eye(3) * 0.0025, bias="bias1")
    np.testing.assert_allclose(a.p_n, b.p_n, atol=1e-9)
    np.testing.assert_allclose(a.P, b.P, atol=1e-12)


def test_bias_names_are_checked():
    ekf = _ekf(1)
    with pytest.raises(InputError, match="not a source-bias block"):
        ekf.fuse_position(0.0, ekf.p_n, np.eye(3), bias="bias7")
    with pytest.raises(InputError, match="tau_s"):
        ekf.start_bias(0.0, "bias0", np.eye(3), math.inf)


# --------------------------------------------------------------------- manager
_CONFIG = AidingConfig(kinds=("radio", "laser"), sources={
    "radio": SourceConfig(stale_after_s=0.5, max_rate_hz=20.0, trusted=True),
    "laser": SourceConfig(stale_after_s=3.0, max_rate_hz=40.0)})


def _flight(offsets: dict[tuple[str, str], np.ndarray], t1: float = 30.0, seed: int = 1,
            n_bias: int = 4, declare: bool = True):
    """Fly `CircleClimb` with fixes of the given senders (kind, src) -> true shared offset.

    Radio fixes at 10 Hz, laser at 2 Hz, every fix's own noise 5 cm, every sender declaring
    B = (0.2 m)^2 per axis. Returns the manager."""
    truth = CircleClimb()
    ekf = _ekf(n_bias)
    mgr = AidingManager(ekf, _CONFIG, own_id="uav1")
    rng = np.random.default_rng(seed)
    own, B = 0.05**2 * np.eye(3), 0.2**2 * np.eye(3)
    seq = dict.fromkeys(offsets, 0)
    for k, s in enumerate(_samples(t1, seed)):
        ekf.propagate(s.t, s.w_ib_b, s.f_b)
        for (kind, src), off in offsets.items():
            every = 20 if kind == "radio" else 100
            if k % every or s.t < 1.0:
                continue
            z = truth.p_n(s.t) + off + rng.normal(0, 0.05, 3)
            bias = dict(bias_cov_n=B, bias_tau_s=600.0) if declare else {}
            mgr.on_fix(make_fix(src=src, kind=kind, seq=seq[(kind, src)], t=s.t, p_n=z,
                                cov_n=own + B, **bias))
            seq[(kind, src)] += 1
        mgr.update(s.t)
    err = float(np.linalg.norm(ekf.p_n - truth.p_n(ekf.t)))
    return mgr, err


def _flagged(mgr):
    return {(kind, src) for _, kind, src, event, _ in mgr.bias_events if event == "flagged"}


@pytest.mark.parametrize("biased", [("radio", "as4-x"), ("laser", "ugv1")])
def test_of_two_disagreeing_sources_the_biased_one_is_flagged_and_the_estimate_follows_the_other(
        biased):
    """Given a radio and a rover laser declaring the same shared covariance (0.2 m), one of
    them 1 m off (5 sigma, inside the innovation gate), when the UAV flies 30 s from a
    known take-off point, then that one is flagged, the other is not, and the estimate
    stays with the honest one."""
    offsets = {("radio", "as4-x"): np.zeros(3), ("laser", "ugv1"): np.zeros(3)}
    offsets[biased] = np.array([1.0, 0.0, 0.0])
    mgr, err = _flight(offsets)
    assert _flagged(mgr) == {biased}
    assert mgr.health_summary()[f"{biased[0]}"] == "degraded"
    assert err < 0.15, err
    b = {(k, s): bias for k, s, bias, _, _ in mgr.biases()}
    assert np.linalg.norm(b[biased] - offsets[biased]) < 0.15


def test_of_three_sources_the_outvoted_one_is_excluded():
    offsets = {("radio", "as4-x"): np.array([0.0, 1.0, 0.0]),
               ("laser", "ugv1"): np.zeros(3), ("laser", "ugv2"): np.zeros(3)}
    mgr, err = _flight(offsets)
    excluded = {(k, s) for _, k, s, event, _ in mgr.bias_events if event == "excluded"}
    assert excluded == {("radio", "as4-x")}
    assert [k for k, *_ in mgr.biases()] == ["laser", "laser"]     # still out at the end
    # The lasers' own biases (0.2 m each, unobservable) bound the error, not the radio's 1 m.
    e = mgr.ekf.p_n - CircleClimb().p_n(mgr.ekf.t)
    assert err < 0.3 and e @ np.linalg.solve(mgr.ekf.pos_cov_n, e) < 11.34, err


def test_a_source_that_joins_moves_its_bias_not_the_estimate():
    """Given a rover whose fixes sit 0.3 m off (its own position error, inside its declared
    0.2 m... 1.5 sigma), when it joins a flight on radio, the estimate's jump at its first
    fix is far below the chi-square(3) 99 % point."""
    offsets = {("radio", "as4-x"): np.zeros(3), ("laser", "ugv1"): np.array([0.3, 0.0, 0.0])}
    mgr, _ = _flight(offsets, t1=10.0)
    joins = [d2 for _, event, kind, _, d2 in mgr.jumps if event == "join" and kind == "laser"]
    assert joins and max(joins) < 11.34


def test_fixes_without_the_new_fields_fuse_exactly_as_before():
    """Given the same undeclared fixes, a filter with bias blocks and one without give the
    same core estimate, the same covariance to rounding (products of matrices of another
    size may round differently in the last bit, by NumPy version and CPU), and the same
    aiding decisions."""
    offsets = {("radio", "as4-x"): np.zeros(3), ("laser", "ugv1"): np.array([0.1, 0, 0])}
    with_blocks, e1 = _flight(offsets, t1=8.0, declare=False)
    without, e2 = _flight(offsets, t1=8.0, declare=False, n_bias=0)
    assert without.ekf.layout.names == CORE_LAYOUT.names
    n = CORE_LAYOUT.size
    np.testing.assert_array_equal(with_blocks.ekf.p_n, without.ekf.p_n)
    np.testing.assert_allclose(with_blocks.ekf.P[:n, :n], without.ekf.P, rtol=1e-12,
                               atol=1e-12 * float(np.abs(without.ekf.P).max()))
    assert with_blocks.fused == without.fused and with_blocks.timeline == without.timeline
    assert with_blocks.fused["laser"] == 0          # standby kind: tested, not fused
    assert e1 == e2


def test_more_senders_than_bias_states_take_the_longest_silent_ones_state():
    offsets = {("laser", f"ugv{i}"): np.zeros(3) for i in range(1, 4)}
    mgr, err = _flight(offsets, t1=6.0, n_bias=2)
    assert len(mgr.biases()) == 2 and err < 0.2
    assert sum(mgr.fused.values()) > 20


def test_a_run_scores_each_source_bias_against_the_truth_and_plots_it(tmp_path):
    """Given a UavMetrics fed with one source's bias, the metrics hold its error statistics,
    the series its 1 Hz samples, and bias_plots draws one figure per UAV with sources."""
    from swarm_relnav.sim.metrics import UavMetrics, build_series
    from swarm_relnav.sim.plots import bias_plots

    m = UavMetrics(("radio", "laser"))
    for k in range(30):
        t = 0.5 * k
        m.add_sample(t, [0, 0, 0], [0.01, 0, 0], np.eye(3) * 1e-4)
        m.add_source_sample(t, "laser/ugv1", [0.05, 0.0, 0.0], B_LASER, [0.04, 0.0, 0.0],
                            flagged=k > 25)
    m.add_jump(2.0)
    d = m.to_dict()
    src = d["sources"]["laser/ugv1"]
    assert src["samples"] == 30 and src["bias_err_rms_m"] == pytest.approx(0.01)
    assert src["bias_nees_in95_frac"] == 1.0 and src["flagged_frac"] == pytest.approx(4 / 30)
    assert d["anees_pos"] == pytest.approx(1.0) and d["source_jumps"]["count"] == 1
    series = build_series({"uav1": m})
    assert len(series["uavs"]["uav1"]["sources"]["laser/ugv1"]["t_s"]) == 15
    paths = bias_plots(series, tmp_path, "test")
    assert [p.name for p in paths] == ["source_bias_uav1.png"] and paths[0].stat().st_size > 0


def test_the_autopilot_gets_the_total_position_covariance():
    """With source biases in the state, what goes to MAVLink is P[p, p]: the uncertainty of
    the true position (the shared errors are states, so it includes them)."""
    from swarm_relnav.mavlink import NavEstimate

    offsets = {("radio", "as4-x"): np.zeros(3), ("laser", "ugv1"): np.zeros(3)}
    mgr, _ = _flight(offsets, t1=4.0)
    est = NavEstimate.from_ekf(mgr.ekf, aiding=mgr.mode)
    np.testing.assert_allclose(est.P_pos_n, mgr.ekf.pos_cov_n, rtol=1e-12, atol=1e-18)
    # Two sources each declaring (0.2 m)^2 shared: the position cannot be known better
    # than what one fix's shared part and the take-off prior leave.
    assert np.all(np.sqrt(np.diag(est.P_pos_n)) > 0.02)


def test_a_reset_to_a_declaring_fix_keeps_the_shared_part_in_the_position_covariance():
    """Given a trusted radio 10 m off the estimate (rejected for more than 1 s, alive, no
    other source), when it resets the filter, then the position covariance holds the fix's
    whole covariance: own noise and shared part, not the own noise alone."""
    from swarm_relnav.bus.liveliness import AliveEvent

    truth = CircleClimb()
    ekf = _ekf(2)
    mgr = AidingManager(ekf, _CONFIG, own_id="uav1")
    own, B = 0.05**2 * np.eye(3), 0.2**2 * np.eye(3)
    mgr.on_alive(AliveEvent("join", "radio", "as4-x", "alive/radio/as4-x", 0.0))
    reset_at, seq = None, 0
    for k, s in enumerate(_samples(4.0)):
        ekf.propagate(s.t, s.w_ib_b, s.f_b)
        if k % 20 or s.t < 1.0:
            continue
        out = mgr.on_fix(make_fix(src="as4-x", kind="radio", seq=seq, t=s.t,
                                  p_n=truth.p_n(s.t) + [10.0, 0.0, 0.0], cov_n=own + B,
                                  bias_cov_n=B, bias_tau_s=30.0))
        seq += 1
        if out.result is not None and out.result.reset:
            reset_at = s.t
            break
    assert reset_at is not None
    assert np.all(np.diag(ekf.pos_cov_n) >= np.diag(own + B) - 1e-12)
