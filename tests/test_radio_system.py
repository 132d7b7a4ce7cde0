"""RadioSystem: due fixes at the ranging rate, anchors inheriting previous-leg estimates,
error accumulation, faults, RelativeFix fields, determinism."""

from __future__ import annotations

import re

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from swarm_relnav import wire
from swarm_relnav.bus import fix_key
from swarm_relnav.errors import InputError
from swarm_relnav.radio import (
    LeapfrogSchedule,
    MultilatConfig,
    RadioFaults,
    RadioSystem,
    RangingConfig,
    RangingModel,
    anchor_set_id,
)

A = ["uav1", "uav2", "uav3", "uav4"]
B = ["uav5", "uav6", "uav7", "uav8"]
BEACONS = ["beacon1", "beacon2"]
TRUTH = {
    "uav1": np.array([15.0, 0, -10]), "uav2": np.array([0.0, 15, -20]),
    "uav3": np.array([-15.0, 0, -5]), "uav4": np.array([0.0, -15, -15]),
    "uav5": np.array([15.0, 15, -3]), "uav6": np.array([-15.0, 15, -18]),
    "uav7": np.array([-15.0, -15, -8]), "uav8": np.array([15.0, -15, -25]),
    "beacon1": np.array([30.0, 0, 0]), "beacon2": np.array([-30.0, 5, -1]),
}
COV_SMALL = 0.01**2 * np.eye(3)
NO_OFFSET = np.zeros(3)


def _system(sigma_m=0.05, seed=3, faults=None, beacons=(), multilat=None, rate_hz=10.0):
    schedule = LeapfrogSchedule([A, B], 10.0, fixed_anchors=list(beacons))
    ranging = RangingModel(RangingConfig(sigma_m=sigma_m, rate_hz=rate_hz),
                           np.random.default_rng(seed), faults=faults)
    return RadioSystem(schedule, ranging, multilat)


def _estimates(offset_n=NO_OFFSET, cov=COV_SMALL):
    return {k: (v + offset_n, cov) for k, v in TRUTH.items()}


def test_fixes_at_ranging_rate_for_each_mover():
    rs = _system(rate_hz=10.0)
    fixes = []
    for j in range(100):                                   # 1 s at 100 Hz
        fixes += rs.step(0.01 * j, TRUTH, _estimates())
    assert rs.counters["attempts"] == 40
    assert sorted({f.target for f in fixes}) == A
    per_target = {m: [f.t for f in fixes if f.target == m] for m in A}
    for m, times in per_target.items():
        assert len(times) == 10, m
        np.testing.assert_allclose(np.diff(times), 0.1, atol=1e-9)
        assert [f.seq for f in fixes if f.target == m] == list(range(10))
    assert sum(rs.reasons.values()) == 0


def test_fix_fields_follow_the_wire_contract():
    rs = _system()
    (f, *_) = rs.step(0.0, TRUTH, _estimates())
    assert (f.kind, f.method, f.n_scans, f.n_rays) == ("radio", "multilateration", 1, 4)
    assert f.src == rs.anchor_set == anchor_set_id(B)
    assert fix_key(f.kind, f.src, f.target) == f"relnav/default/fix/radio/{f.src}/{f.target}"
    centroid = np.mean([TRUTH[b] for b in B], axis=0)
    np.testing.assert_allclose(f.obs_p_n, centroid)
    np.testing.assert_allclose(f.rel_g, f.p_n - f.obs_p_n)
    assert np.linalg.norm(f.p_n - TRUTH[f.target]) < 0.5
    assert 0.0 < f.quality <= 1.0
    assert wire.decode(wire.encode(f)) == f


def test_sender_ids_are_known_before_the_run_and_cover_every_fix():
    rs = _system(beacons=BEACONS)
    ids = rs.sender_ids()
    assert ids == (anchor_set_id(B + BEACONS), anchor_set_id(A + BEACONS))
    srcs = {f.src for j in range(300) for f in rs.step(0.1 * j, TRUTH, _estimates())}
    assert srcs == set(ids)                                # 30 s: three legs, both sets


def test_anchors_inherit_estimates_of_the_moment_they_stop():
    rs = _system(sigma_m=1e-4)
    est0 = _estimates(offset_n=np.array([1.0, 0.0, 0.0]))   # B believe they are 1 m north
    fixes = rs.step(0.0, TRUTH, est0)
    frozen = rs.anchor_positions()
    assert sorted(frozen) == B
    for b in B:
        np.testing.assert_array_equal(frozen[b][0], est0[b][0])
    # Later estimates of the standing anchors are ignored for the rest of the leg.
    fixes += rs.step(5.0, TRUTH, _estimates(offset_n=np.array([0.0, 7.0, 0.0])))
    for b in B:
        np.testing.assert_array_equal(rs.anchor_positions()[b][0], est0[b][0])
    # The movers inherit the anchors' common error (ranges come from the truth).
    for f in fixes:
        np.testing.assert_allclose(f.p_n - TRUTH[f.target], [1.0, 0.0, 0.0], atol=2e-3)
    # Leg 1: the former movers stop; their estimate then (their own radio fixes)
    # becomes their anchor position, the leg-0 anchors' entries are dropped.
    last_fix = {f.target: f for f in fixes}
    est1 = _estimates(offset_n=np.array([0.0, 3.0, 0.0]))
    est1.update({m: (last_fix[m].p_n, last_fix[m].cov_n) for m in A})
    fixes1 = rs.step(10.0, TRUTH, est1)
    frozen = rs.anchor_positions()
    assert sorted(frozen) == A
    for m in A:
        np.testing.assert_array_equal(frozen[m][0], last_fix[m].p_n)
        np.testing.assert_array_equal(frozen[m][1], last_fix[m].cov_n)
    assert {f.target for f in fixes1} == set(B)
    for f in fixes1:
        np.testing.assert_allclose(f.p_n - TRUTH[f.target], [1.0, 0.0, 0.0], atol=5e-3)
        assert f.src == anchor_set_id(A)


def test_anchor_uncertainty_accumulates_into_fix_covariance():
    exact = _system().step(0.0, TRUTH, _estimates(cov=np.zeros((3, 3))))
    loose = _system().step(0.0, TRUTH, _estimates(cov=0.3**2 * np.eye(3)))
    for fe, fl in zip(exact, loose, strict=True):
        assert np.trace(fl.cov_n) > 10 * np.trace(fe.cov_n)


def test_fixed_beacons_stay_anchors_and_keep_their_position():
    rs = _system(beacons=BEACONS)
    f0 = rs.step(0.0, TRUTH, _estimates())
    assert all(f.n_rays == 6 for f in f0)
    moved = _estimates(offset_n=np.array([0.0, 0.0, 2.0]))
    rs.step(10.0, TRUTH, moved)
    frozen = rs.anchor_positions()
    for b in BEACONS:
        np.testing.assert_array_equal(frozen[b][0], TRUTH[b])        # from leg 0
    for m in A:
        np.testing.assert_array_equal(frozen[m][0], moved[m][0])     # from leg 1


def test_subsystem_fault_gives_no_fixes_and_counts_reason():
    faults = RadioFaults.from_entries([(0.25, 0.55, "*", "silent", None)])
    rs = _system(faults=faults)
    got = {}
    for j in range(100):
        t = 0.01 * j
        got[round(t, 2)] = rs.step(t, TRUTH, _estimates())
    silent_ticks = [t for t in got if t in (0.3, 0.4, 0.5)]
    assert silent_ticks and all(got[t] == [] for t in silent_ticks)
    assert len(got[0.2]) == 4 and len(got[0.6]) == 4
    assert rs.reasons["too_few_anchors"] == 12


def test_biased_anchor_caught_by_residual_test():
    faults = RadioFaults.from_entries([(0.0, None, "uav6", "biased", {"bias_m": 2.0})])
    rs = _system(faults=faults, beacons=BEACONS)
    fixes = []
    for j in range(20):
        fixes += rs.step(0.1 * j, TRUTH, _estimates())
    assert rs.reasons["residual"] >= 0.9 * rs.counters["attempts"]
    clean = _system(beacons=BEACONS)
    for j in range(20):
        clean.step(0.1 * j, TRUTH, _estimates())
    assert clean.reasons["residual"] <= 1


def test_missing_anchor_estimate_counted_and_gdop_limit_counted():
    est = _estimates()
    del est["uav5"]
    rs = _system()
    assert rs.step(0.0, TRUTH, est) == []
    assert rs.reasons["no_anchor_estimate"] == 4 and rs.reasons["too_few_anchors"] == 4
    rs = _system(multilat=MultilatConfig(gdop_max=1.0))
    assert rs.step(0.0, TRUTH, _estimates()) == []
    assert rs.reasons["gdop"] == 4


def test_same_seed_same_fixes():
    def run(seed):
        rs = _system(sigma_m=0.1, seed=seed)
        out = []
        for j in range(300):
            out += rs.step(0.1 * j, TRUTH, _estimates())
        return out
    a, b, c = run(1), run(1), run(2)
    assert len(a) == len(b) > 100 and all(x == y for x, y in zip(a, b, strict=True))
    assert any(not np.array_equal(x.p_n, y.p_n) for x, y in zip(a, c, strict=False))


def test_anchor_set_id():
    pattern = re.compile(wire.ID_PATTERN)
    sid = anchor_set_id(["uav7", "uav5", "uav6", "uav8"])
    assert pattern.fullmatch(sid) and sid.startswith("as4-")
    assert sid == anchor_set_id(B) == anchor_set_id(B + ["uav5"])
    assert sid != anchor_set_id(A)
    many = [f"beacon{i:02d}_long_name" for i in range(40)]
    assert pattern.fullmatch(anchor_set_id(many))
    with pytest.raises(InputError, match="no anchors"):
        anchor_set_id([])
    with pytest.raises(InputError, match="not a valid id"):
        anchor_set_id(["a b"])


def test_missing_truth_is_an_input_error():
    truth = dict(TRUTH)
    del truth["uav1"]
    with pytest.raises(InputError, match="uav1"):
        _system().step(0.0, truth, _estimates())


def test_bad_anchor_estimate_is_an_input_error():
    est = _estimates()
    est["uav6"] = (np.array([1.0, 2.0, np.nan]), COV_SMALL)
    with pytest.raises(InputError, match="'uav6' is not finite"):
        _system().step(0.0, TRUTH, est)
    est["uav6"] = (np.zeros(2), COV_SMALL)
    with pytest.raises(InputError, match="uav6"):
        _system().step(0.0, TRUTH, est)


_ids = st.from_regex(r"[A-Za-z0-9_-]{1,32}", fullmatch=True)


@given(st.lists(_ids, min_size=1, max_size=40), st.randoms())
def test_anchor_set_id_property(ids, rnd):
    sid = anchor_set_id(ids)
    assert re.fullmatch(wire.ID_PATTERN, sid)
    shuffled = list(ids)
    rnd.shuffle(shuffled)
    assert anchor_set_id(shuffled + ids[:1]) == sid
    assert sid.startswith(f"as{len(set(ids))}-")
