"""Leap-frog schedule: periodic swaps, early swaps on goal reports, fixed anchors, errors."""

from __future__ import annotations

import math

import pytest

from swarm_relnav.errors import ConfigError, InputError
from swarm_relnav.radio import LeapfrogSchedule

A = ["uav1", "uav2"]
B = ["uav3", "uav4"]


def test_roles_swap_every_period():
    s = LeapfrogSchedule([A, B], 10.0, fixed_anchors=["beacon1"], t0_s=5.0)
    assert s.roles_at(5.0) == {"uav1": "mover", "uav2": "mover", "uav3": "anchor",
                               "uav4": "anchor", "beacon1": "anchor"}
    assert s.roles_at(14.999)["uav1"] == "mover"
    r = s.roles_at(15.0)
    assert r["uav1"] == r["uav2"] == "anchor" and r["uav3"] == r["uav4"] == "mover"
    assert r["beacon1"] == "anchor"
    assert s.leg_at(25.0).index == 2 and s.leg_at(25.0).movers == tuple(A)
    assert s.boundaries(40.0) == [5.0, 15.0, 25.0, 35.0]
    with pytest.raises(InputError, match="before t0_s"):
        s.leg_at(4.0)


def test_three_groups_rotate():
    s = LeapfrogSchedule([["a"], ["b"], ["c"]], 1.0)
    assert [s.leg_at(t).movers for t in (0.5, 1.5, 2.5, 3.5)] == [("a",), ("b",), ("c",), ("a",)]
    assert s.leg_at(1.5).anchors == ("a", "c")


def test_anchor_sets_are_every_legs_anchors_known_in_advance():
    s = LeapfrogSchedule([["a"], ["b"], ["c"]], 1.0, fixed_anchors=["z"])
    assert s.anchor_sets() == (("b", "c", "z"), ("a", "c", "z"), ("a", "b", "z"))
    s.goal_reached("a", 0.5)                               # an early leg change
    legs = {s.leg_at(t).anchors for t in (0.2, 0.7, 1.6, 2.6, 3.6)}
    assert legs == set(s.anchor_sets())
    assert LeapfrogSchedule([A], 1.0).anchor_sets() == ((),)   # one group: nobody anchors


def test_goal_reports_end_leg_when_all_movers_arrive():
    s = LeapfrogSchedule([A, B], 10.0)
    assert s.goal_reached("uav1", 3.0) is False
    assert s.leg_at(3.5).index == 0                      # one of two movers only
    assert s.goal_reached("uav3", 3.6) is False          # an anchor's report changes nothing
    assert s.goal_reached("uav2", 4.0) is True
    leg0, leg1 = s.leg_at(3.9), s.leg_at(4.0)
    assert (leg0.index, leg0.t_start_s, leg0.t_end_s) == (0, 0.0, 4.0)
    assert (leg1.index, leg1.t_start_s, leg1.t_end_s) == (1, 4.0, 14.0)
    assert leg1.movers == tuple(B)
    assert s.boundaries(30.0) == [0.0, 4.0, 14.0, 24.0]
    # Reports of the previous leg's movers do not count towards the new leg.
    assert s.goal_reached("uav1", 5.0) is False
    assert s.goal_reached("uav3", 6.0) is False
    assert s.goal_reached("uav4", 7.0) is True
    assert s.leg_at(7.0).movers == tuple(A) and s.leg_at(6.99).movers == tuple(B)
    assert s.boundaries(20.0) == [0.0, 4.0, 7.0, 17.0]


def test_reports_reset_at_periodic_boundary():
    s = LeapfrogSchedule([A, B], 10.0)
    s.goal_reached("uav1", 9.0)
    assert s.goal_reached("uav2", 21.0) is False        # leg 2: uav1's leg-0 report is stale
    assert s.leg_at(21.5).index == 2


def test_without_period_only_goals_end_legs():
    s = LeapfrogSchedule([A, B], None)
    assert s.leg_at(1e6).index == 0 and s.leg_at(0.0).t_end_s == math.inf
    s.goal_reached("uav1", 50.0)
    s.goal_reached("uav2", 60.0)
    assert s.leg_at(59.0).t_end_s == 60.0 and s.leg_at(1e6).movers == tuple(B)


def test_same_events_same_schedule():
    def build():
        s = LeapfrogSchedule([A, B], 10.0)
        for m, t in [("uav1", 2.0), ("uav2", 3.0), ("uav3", 8.0), ("uav4", 9.5)]:
            s.goal_reached(m, t)
        return [s.roles_at(t) for t in (0.0, 2.5, 3.0, 9.0, 9.5, 19.4, 19.5)]
    assert build() == build()


def test_errors():
    with pytest.raises(ConfigError, match="appears twice"):
        LeapfrogSchedule([A, ["uav1"]], 10.0)
    with pytest.raises(ConfigError, match=r"groups\[1\]: empty"):
        LeapfrogSchedule([A, []], 10.0)
    with pytest.raises(ConfigError, match="period_s"):
        LeapfrogSchedule([A, B], 0.0)
    with pytest.raises(ConfigError, match="not a valid id"):
        LeapfrogSchedule([["uav/1"]], 1.0)
    s = LeapfrogSchedule([A, B], 10.0)
    with pytest.raises(InputError, match="unknown member"):
        s.goal_reached("uav9", 1.0)
    s.goal_reached("uav1", 5.0)
    with pytest.raises(InputError, match="before the previous report"):
        s.goal_reached("uav2", 4.0)
