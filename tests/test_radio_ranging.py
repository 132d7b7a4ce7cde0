"""Two-way ranging model: noise statistics, dropouts, outliers, occlusion, seeding, config."""

from __future__ import annotations

import numpy as np
import pytest

from swarm_relnav.config import read_config
from swarm_relnav.errors import ConfigError, InputError
from swarm_relnav.radio import (
    OcclusionBox,
    RangingConfig,
    RangingModel,
    segments_blocked,
)
from swarm_relnav.rotation import rot_z

ANCHORS = ["b1", "b2", "b3", "b4", "b5"]
P_ANCHORS = np.array([[20.0, 0, 0], [0, 20, 0], [-20, 0, 0], [0, -20, 0], [0, 0, -40]])
P_MOVER = np.array([1.0, 2.0, -10.0])
TRUE_M = np.linalg.norm(P_ANCHORS - P_MOVER, axis=1)


def _rounds(cfg, n, seed=0, **kw):
    model = RangingModel(cfg, np.random.default_rng(seed), **kw)
    r = np.array([model.measure(0.1 * i, "uav1", P_MOVER, ANCHORS, P_ANCHORS) for i in range(n)])
    return r, model


def test_noise_and_bias_statistics():
    r, model = _rounds(RangingConfig(sigma_m=0.2, bias_m=0.3), 4000)
    err = r - TRUE_M
    np.testing.assert_allclose(err.mean(axis=0), 0.3, atol=4 * 0.2 / np.sqrt(4000))
    np.testing.assert_allclose(err.std(axis=0), 0.2, rtol=0.05)
    assert model.counters["requested"] == model.counters["delivered"] == 4000 * 5


def test_max_range_and_dropout():
    cfg = RangingConfig(sigma_m=0.0, max_range_m=25.0, dropout_prob=0.25)
    r, model = _rounds(cfg, 4000)
    far = TRUE_M > 25.0
    assert far.any() and not far.all()
    assert np.isnan(r[:, far]).all()
    lost = np.isnan(r[:, ~far]).mean()
    assert lost == pytest.approx(0.25, abs=0.02)
    assert model.counters["out_of_range"] == 4000 * far.sum()
    assert model.counters["dropout"] == np.isnan(r[:, ~far]).sum()
    np.testing.assert_allclose(r[:, ~far][~np.isnan(r[:, ~far])],
                               np.broadcast_to(TRUE_M[~far], r[:, ~far].shape)[
                                   ~np.isnan(r[:, ~far])])


def test_nlos_outliers_positive_with_configured_mean():
    cfg = RangingConfig(sigma_m=0.0, outlier_prob=0.1, outlier_model="nlos", outlier_scale_m=2.0)
    r, model = _rounds(cfg, 4000)
    excess = (r - TRUE_M).ravel()
    hit = excess > 1e-9
    assert np.all(excess >= -1e-9)
    assert hit.mean() == pytest.approx(0.1, abs=0.01)
    assert excess[hit].mean() == pytest.approx(2.0, rel=0.08)
    assert model.counters["outlier"] == hit.sum()


def test_uniform_outliers_symmetric_and_bounded():
    cfg = RangingConfig(sigma_m=0.0, outlier_prob=0.5, outlier_model="uniform", outlier_scale_m=3.0)
    r, _ = _rounds(cfg, 2000)
    excess = (r - TRUE_M).ravel()
    assert np.all(np.abs(excess) <= 3.0)
    assert excess.min() < -2.5 and excess.max() > 2.5


def test_occlusion_box_blocks_only_crossing_lines():
    box = OcclusionBox(centre_n=np.array([10.0, 1.0, -5.0]), half_size_m=np.array([1.0, 1.0, 1.0]),
                       C_nb=rot_z(0.3))
    r, model = _rounds(RangingConfig(sigma_m=0.0), 10, boxes=[box])
    blocked = segments_blocked(P_MOVER, P_ANCHORS, box.centre_n[None], box.half_size_m[None],
                               box.C_nb[None])
    assert blocked.tolist() == [True, False, False, False, False]
    assert np.isnan(r[:, 0]).all() and np.isfinite(r[:, 1:]).all()
    assert model.counters["occluded"] == 10


def test_segment_box_cases():
    c = np.zeros((1, 3))
    h = np.ones((1, 3))
    C = np.eye(3)[None]
    p = np.array([-5.0, 0.0, 0.0])
    ends = np.array([[5.0, 0, 0],      # through the box
                     [-2.0, 0, 0],     # stops short of it
                     [5.0, 3, 0],      # passes beside it
                     [-5.0, 0, 5]])    # parallel to x slab, outside
    assert segments_blocked(p, ends, c, h, C).tolist() == [True, False, False, False]
    # A 45 degree rotated box reaches sqrt(2) along x: a line at y = 1.2 grazes it.
    rot = rot_z(np.pi / 4)[None]
    q = np.array([[5.0, 1.2, 0.0]])
    assert segments_blocked(np.array([-5.0, 1.2, 0.0]), q, c, h, C).tolist() == [False]
    assert segments_blocked(np.array([-5.0, 1.2, 0.0]), q, c, h, rot).tolist() == [True]


def test_same_seed_same_ranges_other_seed_differs():
    cfg = RangingConfig(sigma_m=0.1, outlier_prob=0.05, dropout_prob=0.1)
    r1, _ = _rounds(cfg, 50, seed=4)
    r2, _ = _rounds(cfg, 50, seed=4)
    r3, _ = _rounds(cfg, 50, seed=5)
    np.testing.assert_array_equal(r1, r2)
    assert not np.allclose(np.nan_to_num(r1), np.nan_to_num(r3))


def test_config_validation_names_field():
    for kw, field in [({"sigma_m": -0.1}, "sigma_m"), ({"rate_hz": 0.0}, "rate_hz"),
                      ({"outlier_prob": 1.5}, "outlier_prob"),
                      ({"max_range_m": 0.0}, "max_range_m"),
                      ({"outlier_model": "cauchy"}, "outlier_model"),
                      ({"dropout_prob": float("nan")}, "dropout_prob"),
                      ({"bias_m": "1"}, "bias_m")]:
        with pytest.raises(ConfigError, match=f"RangingConfig.{field}"):
            RangingConfig(**kw)


def test_from_mapping_unknown_key_and_bad_value_name_where():
    cfg = read_config(RangingConfig, {"sigma_m": 0.05, "rate_hz": 20}, "s.toml [radio.ranging]")
    assert cfg.sigma_m == 0.05 and cfg.rate_hz == 20
    with pytest.raises(ConfigError, match=r"s.toml \[radio.ranging\]: sigma: unknown key"):
        read_config(RangingConfig, {"sigma": 0.05}, "s.toml [radio.ranging]")
    with pytest.raises(ConfigError, match=r"s.toml \[radio.ranging\]: rate_hz: must be"):
        read_config(RangingConfig, {"rate_hz": -1}, "s.toml [radio.ranging]")


def test_measure_shape_errors():
    model = RangingModel(RangingConfig(), np.random.default_rng(0))
    with pytest.raises(InputError, match="p_anchors_n"):
        model.measure(0.0, "uav1", P_MOVER, ANCHORS, P_ANCHORS[:3])
    with pytest.raises(InputError, match="rng"):
        RangingModel(RangingConfig(), 3)
    with pytest.raises(InputError, match="half_size_m"):
        OcclusionBox(np.zeros(3), np.array([1.0, 0.0, 1.0]))
