"""Detector building blocks: breakpoints, minimum rays, confirmation, association, background."""

from __future__ import annotations

import numpy as np
import pytest

from swarm_relnav.errors import InputError
from swarm_relnav.laser.associate import AMBIGUOUS, NO_MATCH, associate
from swarm_relnav.laser.background import BackgroundModel
from swarm_relnav.laser.confirm import Confirmer
from swarm_relnav.laser.segment import min_rays, segment

DPHI = np.deg2rad(0.25)
LAM = np.deg2rad(10.0)


def test_adaptive_breakpoint_follows_borges_aldon():
    # Two returns one step apart at 10 m: D_max = 10 sin Δφ / sin(λ − Δφ) + 3σ.
    sigma = 0.03
    d_max = 10 * np.sin(DPHI) / np.sin(LAM - DPHI) + 3 * sigma
    # Put the second point radially behind the first so that |p1 − p0| is known.
    for extra, joined in ((-0.01, True), (0.01, False)):
        r1 = 10.0 * np.cos(DPHI) + np.sqrt(max(0, (d_max + extra) ** 2 - (10 * np.sin(DPHI)) ** 2))
        r = np.array([10.0, r1])
        segs = segment(r, np.ones(2, bool), DPHI, np.full(2, sigma), LAM, 1)
        assert (len(segs.start) == 1) is joined


def test_gaps_and_masks_split_segments():
    r = np.full(20, 5.0)
    mask = np.ones(20, bool)
    mask[[5, 11, 12]] = False              # one missing ray is tolerated, two are not
    segs = segment(r, mask, DPHI, np.full(20, 0.03), LAM, max_gap_rays=1)
    assert [segs.rays(k).tolist() for k in range(len(segs.start))] == \
        [list(range(0, 5)) + list(range(6, 11)), list(range(13, 20))]
    assert len(segment(r, np.zeros(20, bool), DPHI, np.full(20, 0.03), LAM, 1).start) == 0


def test_minimum_rays_shrink_with_range():
    # 0.25 m at 3 m covers 19 rays of 0.25°: half of them are required; floor 2 far out.
    np.testing.assert_array_equal(min_rays(np.array([3.0, 8.0, 20.0, 40.0]), DPHI, 0.25, 0.5, 2),
                                  [9, 3, 2, 2])


def test_m_of_n_confirmation():
    c = Confirmer(m=2, n=3, radius_m=1.0)
    p = np.array([[5.0, 0.0, -3.0]])
    (track, ok), = c.update(1, p)
    assert not ok
    (same, ok), = c.update(3, p + 0.3)
    assert same is track and ok                                   # seen in 2 of scans 1..3
    (other, ok), = c.update(4, p + 5.0)
    assert other is not track and not ok                          # too far: a new track
    (late, ok), = c.update(7, p + 0.3)
    assert late is not track and not ok                           # old track expired
    with pytest.raises(InputError, match="M <= N"):
        Confirmer(m=4, n=3)


def test_a_group_unlike_a_uav_stamps_its_track_without_counting_as_seen():
    c = Confirmer(m=2, n=3, radius_m=1.0)
    p = np.array([[5.0, 0.0, -3.0]])
    (track, _), = c.update(1, p)
    assert track.unlike_t_s == -np.inf
    assert c.update(2, np.empty((0, 3)), p + 0.2, t_s=0.05) == []   # a chord failure nearby
    assert track.unlike_t_s == 0.05 and track.seen == [1]
    assert track.p_n[0] == 5.2                   # carried along by the failure
    (same, ok), = c.update(3, p + 0.3, t_s=0.075)
    assert same is track and ok                  # still confirmed by scans 1 and 3
    c.update(4, np.empty((0, 3)), p + 3.0, t_s=0.1)                 # nowhere near: a new track
    assert len(c.tracks) == 2 and c.tracks[1].seen == [] and c.tracks[1].unlike_t_s == 0.1
    c.update(7, np.empty((0, 3)), np.empty((0, 3)), t_s=0.175)
    assert c.tracks == []                        # unmet for N scans: both dropped
    with pytest.raises(InputError, match="need the scan time"):
        c.update(8, np.empty((0, 3)), p)


def test_a_failure_after_a_pass_is_a_relapse_one_before_it_is_not():
    c = Confirmer(m=2, n=3, radius_m=1.0)
    p = np.array([[5.0, 0.0, -3.0]])
    c.update(1, np.empty((0, 3)), p, t_s=0.0)                       # entering: fails first
    (track, _), = c.update(2, p + 0.1, t_s=0.025)                   # then passes
    assert track.unlike_t_s == 0.0 and track.relapse_t_s == -np.inf
    c.update(3, np.empty((0, 3)), p + 0.3, t_s=0.05)                # fails again: a relapse
    assert track.relapse_t_s == 0.05 and track.unlike_t_s == 0.05
    for k in range(4, 12):                                          # walks on, failing
        c.update(k, np.empty((0, 3)), p + 0.2 * k, t_s=0.025 * k)
    (same, _), = c.update(12, p + 2.4, t_s=0.3)                     # 2.4 m on: the same track
    assert same is track and same.relapse_t_s == 0.275
    c.update(13, np.empty((0, 3)), p + 2.5, t_s=0.325, relapse=[False])  # not a relapse kind
    assert track.unlike_t_s == 0.325 and track.relapse_t_s == 0.275


def test_a_candidate_keeps_its_own_track_before_one_of_unlike_groups_alone():
    c = Confirmer(m=2, n=3, radius_m=1.0)
    p = np.array([[5.0, 0.0, -3.0]])
    (track, _), = c.update(1, p)
    c.update(2, np.empty((0, 3)), p + [1.2, 0.0, 0.0], t_s=0.05)   # clutter 1.2 m away
    assert len(c.tracks) == 2
    (same, ok), = c.update(3, p + [0.7, 0.0, 0.0], t_s=0.075)       # nearer the clutter's
    assert same is track and ok and same.unlike_t_s == -np.inf


def test_association_gate_assignment_and_ambiguity():
    I3 = np.eye(3)
    dets = np.array([[0.0, 0.0, 0.0], [10.0, 0.0, 0.0]])
    cov = np.array([0.01 * I3, 0.01 * I3])
    uavs = np.array([[10.2, 0.0, 0.0], [0.1, 0.0, 0.0], [50.0, 0, 0]])
    ucov = np.array([0.04 * I3] * 3)
    assert associate(dets, cov, uavs, ucov, 11.34, 4.0) == [1, 0]
    # d² = 0.6² / 0.05 = 7.2 < 11.34 would pass; 0.9² / 0.05 = 16.2 is gated out.
    assert associate(dets[:1], cov[:1], np.array([[0.6, 0, 0]]), ucov[:1], 11.34, 4.0) == [0]
    assert associate(dets[:1], cov[:1], np.array([[0.9, 0, 0]]), ucov[:1], 11.34,
                     4.0) == [NO_MATCH]
    # Two UAVs almost equally close: ambiguous (a fix to "unknown").
    twins = np.array([[0.1, 0, 0], [-0.12, 0, 0]])
    assert associate(dets[:1], cov[:1], twins, ucov[:2], 11.34, 4.0) == [AMBIGUOUS]
    # Two detections almost equally close to one UAV: neither is explained.
    pair = np.array([[0.0, 0.0, 0.0], [0.2, 0.0, 0.0]])
    assert associate(pair, cov, uavs[1:2], ucov[:1], 11.34, 4.0) == [NO_MATCH, NO_MATCH]
    assert associate(dets, cov, np.empty((0, 3)), np.empty((0, 3, 3)), 11.34,
                     4.0) == [NO_MATCH, NO_MATCH]
    # The gate grows with the UAV's σ: 3 m off is out at σ 0.2 m, in at σ 2 m (drift).
    off = np.array([[3.0, 0.0, 0.0]])
    assert associate(dets[:1], cov[:1], off, ucov[:1], 11.34, 4.0) == [NO_MATCH]
    assert associate(dets[:1], cov[:1], off, np.array([4.0 * I3]), 11.34, 4.0) == [0]


def test_background_learns_rejects_and_follows_changes():
    bg = BackgroundModel(n_rays=12, n_bins=8, learn_scans=5, alpha=0.5, margin_m=0.1)
    static = np.array([5.0] * 4 + [np.nan] * 4 + [10.0] * 4)
    k_sigma = np.full(12, 0.05)
    for i in range(5):
        scan = static.copy()
        if i == 2:
            scan[1] = 2.0                                          # a lone short reading
        assert bg.foreground(scan, 0.0, k_sigma) is None
    assert bg.ready(0.0) and not bg.ready(np.pi)                   # other turret bins unlearned
    now = static.copy()
    now[1] = 4.0                                                   # 1 m in front of the wall
    now[2] = 5.05                                                  # the wall, within the margin
    now[5] = 7.0                                                   # something in free space
    np.testing.assert_array_equal(np.flatnonzero(bg.foreground(now, 0.0, k_sigma)), [1, 5])
    # A neighbouring bin that saw the wall nearer (the plane turned) also counts.
    for _ in range(5):
        bg.foreground(np.where(np.arange(12) < 4, 4.05, static), 2 * np.pi / 8, k_sigma)
    np.testing.assert_array_equal(np.flatnonzero(bg.foreground(now, 0.0, k_sigma)), [5])
    assert bg.bin_of(-0.1) == 7 and bg.bin_of(2 * np.pi + 0.1) == 0


def test_background_absorbs_a_still_object_after_absorb_s_unless_protected():
    bg = BackgroundModel(n_rays=12, n_bins=1, learn_scans=2, alpha=0.0, margin_m=0.1,
                         absorb_s=2.0)
    wall = np.full(12, 8.0)
    k_sigma = np.full(12, 0.05)
    for t in (0.0, 0.025):
        assert bg.foreground(wall, 0.0, k_sigma, t_s=t) is None
    chair = np.where(np.arange(12) < 4, 3.0, wall)                 # put down at t = 1 s
    guard = np.arange(12) >= 8                                     # a UAV hovers at rays 8..11
    now = np.where(guard, 5.0, chair)
    seen = {}
    for k in range(200):                                           # 5 s at 40 Hz
        t = 1.0 + 0.025 * k
        jitter = 0.02 * np.sin(k)                                  # it sways, within the margin
        seen[round(t, 3)] = bg.foreground(now + jitter, 0.0, k_sigma, t_s=t, protect=guard)
    assert seen[2.975][:4].all()                                   # 1.975 s still: foreground
    assert not seen[3.0][:4].any() and not seen[5.975][:4].any()   # 2 s: background
    assert all(fg[8:].all() for fg in seen.values())               # the UAV never absorbed
    assert not any(fg[4:8].any() for fg in seen.values())          # the wall stays background
    # The chair is taken away: 2 s later the wall is the background again.
    for k in range(100):
        fg = bg.foreground(wall, 0.0, k_sigma, t_s=6.0 + 0.025 * k)
    probe = np.where(np.arange(12) < 4, 5.0, wall)                 # someone at 5 m
    assert bg.foreground(probe, 0.0, k_sigma, t_s=8.6)[:4].all()
    assert not fg.any()


def test_background_never_learns_a_protected_ray_while_learning():
    bg = BackgroundModel(n_rays=6, n_bins=1, learn_scans=3, margin_m=0.1)
    scan = np.array([4.0, 4.0, 2.0, 2.0, 4.0, 4.0])                # UAV at rays 2, 3
    guard = np.array([False, False, True, True, False, False])
    for k in range(3):
        bg.foreground(scan, 0.0, np.full(6, 0.05), t_s=0.025 * k, protect=guard)
    np.testing.assert_array_equal(bg.foreground(scan, 0.0, np.full(6, 0.05), t_s=0.1,
                                                protect=guard), guard)
    with pytest.raises(InputError, match="protect"):
        bg.foreground(scan, 0.0, np.full(6, 0.05), protect=guard[:5])
    with pytest.raises(InputError, match="absorb_s"):
        BackgroundModel(6, absorb_s=0.0)


def test_background_forgets_a_uav_seen_before_its_first_state_when_learning_ends():
    """A UAV on the ground in the plane before its first NavState: the first learning
    scans cannot protect it; the rays protected in the last one are learnt as no return."""
    bg = BackgroundModel(n_rays=6, n_bins=1, learn_scans=3, margin_m=0.1)
    scan = np.array([4.0, 4.0, 2.0, 2.0, 4.0, 4.0])                # UAV at rays 2, 3
    guard = np.array([False, False, True, True, False, False])
    for k, protect in enumerate((None, None, guard)):
        bg.foreground(scan, 0.0, np.full(6, 0.05), t_s=0.025 * k, protect=protect)
    np.testing.assert_array_equal(bg.foreground(scan, 0.0, np.full(6, 0.05), t_s=0.1,
                                                protect=guard), guard)


def test_section_width_is_the_uav_cut_across_the_line_of_sight():
    from swarm_relnav.fix import ObserverPose
    from swarm_relnav.laser.mount import TurretMount
    from swarm_relnav.laser.segment import section_width_m

    half = np.array([0.3, 0.3, 0.125])
    # Level plane: a level 0.6 m square, a (|cos δ| + |sin δ|) wide at δ off its edge; 12
    # yaws of 15° come within δ = 7.5° of the edge at any bearing.
    d = np.radians(7.5)
    for bearing in (0.0, 0.3, 1.0, 2.5):
        assert 0.6 - 1e-9 <= section_width_m(np.eye(3), bearing, half) <= 0.6 * (
            np.cos(d) + np.sin(d)) + 1e-9
    assert section_width_m(np.eye(3), 0.0, half) == pytest.approx(0.6, rel=1e-9)
    # Vertical plane: seen at elevation e the 0.6 × 0.25 rectangle is 0.6 sin e + 0.25 cos e.
    C_ns, _ = ObserverPose(np.zeros(3), np.eye(3)).scanner_pose(TurretMount())
    for e in (0.0, 20.0, 45.0, 90.0):
        w = 0.6 * np.sin(np.radians(e)) + 0.25 * np.cos(np.radians(e))
        assert section_width_m(C_ns, np.radians(e), half) == pytest.approx(w, rel=1e-9)
    with pytest.raises(InputError, match="half_m"):
        section_width_m(np.eye(3), 0.0, half[:2])


def test_free_standing_and_see_through():
    from swarm_relnav.laser.segment import free_standing, see_through_rays

    r = np.array([9.0, np.nan, 3.0, 3.0, 3.0, 3.0, np.nan, np.nan, 8.0])
    assert free_standing(r, 2, 5, 3, 0.15)                      # room behind, a dropout
    r_wall = r.copy()
    r_wall[1] = 3.05                                            # the surface goes on
    assert not free_standing(r_wall, 2, 5, 3, 0.15)
    assert free_standing(r_wall, 2, 5, 0, 0.15)                 # looked no farther than the end
    legs = np.array([3.0, 3.0, 6.0, 6.0, 6.0, 3.0, 3.0])
    assert see_through_rays(legs, 0, 6, 3.15) == 3
    one_random = np.array([3.0, 3.0, 25.0, 3.0, np.nan, 3.0, 3.0])
    assert see_through_rays(one_random, 0, 6, 3.15) == 1
    with pytest.raises(InputError, match="first <= last"):
        see_through_rays(legs, 5, 2, 3.0)
    with pytest.raises(InputError, match="first <= last"):
        free_standing(legs, 0, 7, 1, 0.1)


def test_section_span_bounds_the_cut_from_above():
    from swarm_relnav.fix import ObserverPose
    from swarm_relnav.laser.mount import TurretMount
    from swarm_relnav.laser.segment import section_span_m

    half = np.array([0.3, 0.3, 0.125])
    # Level plane: the 0.6 m square's diagonal; vertical plane: 0.85 m × 0.25 m at 45° yaw.
    assert section_span_m(np.eye(3), half) == pytest.approx(0.6 * np.sqrt(2.0), rel=1e-9)
    C_ns, _ = ObserverPose(np.zeros(3), np.eye(3)).scanner_pose(TurretMount())
    assert section_span_m(C_ns, half) == pytest.approx(np.hypot(0.6 * np.sqrt(2.0), 0.25),
                                                       rel=1e-9)


def test_behind_chord_finds_a_leg_behind_a_leg_not_a_box_corner():
    from swarm_relnav.laser.segment import behind_chord

    theta = np.radians(np.arange(40) * 0.35)
    cos_sin = np.array([np.cos(theta), np.sin(theta)])
    # A box corner seen from outside bulges towards the scanner: nothing behind the chord.
    corner = 3.0 + 0.004 * np.abs(np.arange(40) - 20.0)
    assert behind_chord(corner, cos_sin, np.arange(40), 0.09) == 0
    # A leg at 3 m, then the other 0.4 m behind it: the rear leg lies behind the chord.
    legs = np.where(np.arange(40) < 20, 3.0, 3.4)
    assert behind_chord(legs, cos_sin, np.arange(40), 0.09) >= 5
    with pytest.raises(InputError, match=">= 2 rays"):
        behind_chord(legs, cos_sin, np.array([3]), 0.09)


def test_a_wall_a_coarse_scanner_sees_only_now_and_then_stays_background_until_it_goes():
    """A far wall at 9 m that an RPLidar's rays return from in half the scans (13 Hz,
    σ 3 cm): its returns stay background for 30 s (each return at its range ends the streak
    of dropouts, which would otherwise re-seed the ray with a dropout after absorb_s); once
    the wall goes (no return at all for absorb_s), the ray is re-seeded to no return."""
    rng = np.random.default_rng(3)
    bg = BackgroundModel(n_rays=9, n_bins=1, learn_scans=20, margin_m=0.15, absorb_s=2.0)
    k_sigma = np.full(9, 0.12)
    dt = 1.0 / 13.0

    def wall(share):
        r = 9.0 + 0.03 * rng.standard_normal(9)
        return np.where(rng.random(9) < share, r, np.nan)

    k = 0
    while bg.foreground(wall(0.9), 0.0, k_sigma, t_s=k * dt) is None:   # learnt: mostly seen
        k += 1
    for _ in range(400):                                                # 30 s of flicker
        k += 1
        assert not bg.foreground(wall(0.5), 0.0, k_sigma, t_s=k * dt).any()
    for _ in range(30):                                                 # gone: 2.3 s
        k += 1
        bg.foreground(np.full(9, np.nan), 0.0, k_sigma, t_s=k * dt)
    assert bg.foreground(np.full(9, 9.0), 0.0, k_sigma, t_s=(k + 1) * dt).all()


def _foreground_after(learnt_m, return_m, seen, duration_s, after_s, n_rays=5):
    """A ray learnt at ``learnt_m`` over 3 scans at 13 Hz, then reading ``return_m`` in the
    scans ``seen(k)`` says and nothing in the others, for ``duration_s``: whether each
    return after ``after_s`` was foreground."""
    bg = BackgroundModel(n_rays=n_rays, n_bins=1, learn_scans=3, margin_m=0.15, absorb_s=2.0)
    k_sigma = np.full(n_rays, 0.12)
    dt = 1.0 / 13.0
    for k in range(3):
        bg.foreground(np.full(n_rays, learnt_m), 0.0, k_sigma, t_s=k * dt)
    late = []
    for k in range(3, 3 + round(13 * duration_s)):
        fg = bg.foreground(np.full(n_rays, return_m if seen(k) else np.nan), 0.0, k_sigma,
                           t_s=k * dt)
        if seen(k) and k * dt > after_s:
            late.append(bool(fg.any()))
    return late


def test_a_still_object_seen_in_only_some_scans_is_absorbed():
    """A crate at 5 m in front of a 10 m wall, returning in 4 scans of every 9 (dropouts of
    0.38 s, longer than the 0.25 s a streak survives other readings): a dropout is no news
    of a still object, so it becomes background after absorb_s."""
    late = _foreground_after(10.0, 5.0, lambda k: k % 9 < 4, duration_s=4.0, after_s=3.0)
    assert late and not any(late)


@pytest.mark.parametrize("phase", [0, 1, 2])
def test_background_gone_farther_is_re_seeded_with_the_streak_s_latest_return(phase):
    """A ray learnt nearer than its wall (8.88 m against 9.35 m, a neighbour's range through
    the learning median) reads farther for absorb_s, with a dropout every third scan: it is
    re-seeded with its latest return, not with a dropout, whatever scan the re-seed falls
    on, so the wall's returns are not foreground afterwards."""
    late = _foreground_after(8.88, 9.35, lambda k: (k + phase) % 3 != 0, duration_s=5.0,
                             after_s=2.5, n_rays=3)
    assert late and not any(late)


def test_a_partly_seen_group_keeps_a_track_that_failed_alive():
    """A walker fails a shape test, is seen only in pieces (too few rays) for longer than
    N scans, then passes: the pass joins the track that failed, with its stamp."""
    c = Confirmer(m=2, n=3, radius_m=1.0)
    p = np.array([[7.3, 0.2, 0.0]])
    c.update(0, np.empty((0, 3)), p, t_s=0.0)
    failed = c.tracks[0]
    for s in range(1, 6):
        c.update(s, np.empty((0, 3)), None, t_s=0.13 * s, keep_p_n=p - [0.1 * s, 0.0, 0.0])
    (track, _), = c.update(6, np.array([[6.5, 0.2, 0.0]]), t_s=0.8)
    assert track is failed and track.unlike_t_s == 0.0
    c2 = Confirmer(m=2, n=3, radius_m=1.0)
    c2.update(0, np.empty((0, 3)), p, t_s=0.0)
    for s in range(1, 6):
        c2.update(s, np.empty((0, 3)), None, t_s=0.13 * s)
    (track2, _), = c2.update(6, np.array([[6.5, 0.2, 0.0]]), t_s=0.8)
    assert track2.unlike_t_s == -np.inf
