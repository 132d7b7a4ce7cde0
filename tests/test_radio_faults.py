"""Radio faults: silent, stuck, biased; a member as mover or anchor, or the whole subsystem."""

from __future__ import annotations

import numpy as np
import pytest

from swarm_relnav.errors import InputError
from swarm_relnav.radio import RadioFault, RadioFaults, RangingConfig, RangingModel

ANCHORS = ["b1", "b2", "b3", "b4"]
P_ANCHORS = np.array([[20.0, 0, 0], [0, 20, 0], [-20, 0, 0], [0, -20, -10]])


def _track(t):
    return np.array([0.5 * t, 0.2 * t, -10.0])


T = np.arange(0.0, 10.0, 0.5)


def _run(faults, seed=1, mover="uav1"):
    model = RangingModel(RangingConfig(sigma_m=0.05), np.random.default_rng(seed), faults=faults)
    return np.array([model.measure(t, mover, _track(t), ANCHORS, P_ANCHORS) for t in T]), model

ON = (T >= 3.0) & (T < 6.0)


def test_silent_member_as_mover_and_as_anchor():
    clean, _ = _run(RadioFaults())
    faulty, model = _run(RadioFaults([RadioFault(3.0, 6.0, "uav1", "silent")]))
    assert np.isnan(faulty[ON]).all()
    np.testing.assert_array_equal(faulty[~ON], clean[~ON])
    assert model.counters["fault_silent"] == ON.sum() * 4
    faulty, _ = _run(RadioFaults([RadioFault(3.0, 6.0, "b2", "silent")]))
    assert np.isnan(faulty[ON, 1]).all()
    np.testing.assert_array_equal(faulty[:, [0, 2, 3]], clean[:, [0, 2, 3]])
    np.testing.assert_array_equal(faulty[~ON], clean[~ON])


def test_stuck_repeats_last_ranges_before_fault():
    clean, _ = _run(RadioFaults())
    faulty, _ = _run(RadioFaults([RadioFault(3.0, 6.0, "uav1", "stuck")]))
    last_good = clean[np.flatnonzero(T < 3.0)[-1]]
    np.testing.assert_array_equal(faulty[ON], np.broadcast_to(last_good, faulty[ON].shape))
    np.testing.assert_array_equal(faulty[~ON], clean[~ON])
    # The mover keeps moving, so the true ranges change: stuck ranges are wrong.
    assert np.abs(clean[ON][-1] - last_good).max() > 0.5


def test_stuck_without_history_gives_nan():
    faulty, _ = _run(RadioFaults([RadioFault(0.0, None, "b3", "stuck")]))
    assert np.isnan(faulty[:, 2]).all() and np.isfinite(faulty[:, [0, 1, 3]]).all()


def test_biased_adds_step_only_while_active():
    clean, _ = _run(RadioFaults())
    faulty, model = _run(RadioFaults.from_entries([(3.0, 6.0, "uav1", "biased", {"bias_m": 2.0})]))
    np.testing.assert_allclose(faulty[ON] - clean[ON], 2.0, atol=1e-12)
    np.testing.assert_array_equal(faulty[~ON], clean[~ON])
    assert model.counters["fault_biased"] == ON.sum() * 4


def test_whole_subsystem_and_precedence():
    faults = RadioFaults.from_entries([
        (3.0, 6.0, "*", "silent", None),
        (0.0, None, "b1", "biased", {"bias_m": 1.0}),
        (0.0, None, "uav1", "biased", {"bias_m": 0.5})])
    clean, _ = _run(RadioFaults())
    faulty, _ = _run(faults)
    assert np.isnan(faulty[ON]).all()
    np.testing.assert_allclose(faulty[~ON, 0] - clean[~ON, 0], 1.5, atol=1e-12)
    np.testing.assert_allclose(faulty[~ON, 1:] - clean[~ON, 1:], 0.5, atol=1e-12)
    assert faults.subsystem_failed(4.0) and not faults.subsystem_failed(6.0)
    other, _ = _run(RadioFaults([RadioFault(3.0, 6.0, "uav9", "silent")]), mover="uav2")
    assert np.isfinite(other).all()


def test_fault_schedule_is_deterministic():
    faults = RadioFaults.from_entries([(2.0, 4.0, "uav1", "stuck", {}),
                                       (5.0, None, "b4", "biased", {"bias_m": -1.0})])
    a, _ = _run(faults, seed=9)
    b, _ = _run(faults, seed=9)
    np.testing.assert_array_equal(a, b)


def test_fault_validation():
    with pytest.raises(InputError, match="RadioFault.mode"):
        RadioFault(0.0, None, "uav1", "broken")
    with pytest.raises(InputError, match="RadioFault.t_end_s"):
        RadioFault(5.0, 5.0, "uav1", "silent")
    with pytest.raises(InputError, match="RadioFault.member"):
        RadioFault(0.0, None, "uav 1", "silent")
    with pytest.raises(InputError, match="RadioFault.bias_m"):
        RadioFault(0.0, None, "uav1", "silent", bias_m=1.0)
    with pytest.raises(InputError, match="needs params.bias_m"):
        RadioFaults.from_entries([(0.0, None, "uav1", "biased", {})])
    with pytest.raises(InputError, match="unknown params"):
        RadioFaults.from_entries([(0.0, None, "uav1", "biased", {"bias": 1.0})])
    fault = RadioFault(30.0, 90.0, "uav1", "silent")
    assert [fault.active(t) for t in (29.9, 30.0, 89.9, 90.0)] == [False, True, True, False]
