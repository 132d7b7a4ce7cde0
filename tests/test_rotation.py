"""Rotations: analytic cases and round trips."""

import numpy as np
import pytest

from swarm_relnav import rotation as r


def _random_quats(n, seed=0):
    q = np.random.default_rng(seed).normal(size=(n, 4))
    return [r.quat_normalize(x) for x in q]


def test_elementary_rotations_follow_the_convention():
    # C_nb with yaw 90 deg takes the body's x (nose) to north-east-down "east".
    C = r.euler_to_dcm(0.0, 0.0, np.pi / 2)
    np.testing.assert_allclose(C @ [1, 0, 0], [0, 1, 0], atol=1e-15)
    # Pitch up 90 deg: nose points up, i.e. -D.
    C = r.euler_to_dcm(0.0, np.pi / 2, 0.0)
    np.testing.assert_allclose(C @ [1, 0, 0], [0, 0, -1], atol=1e-15)
    # Roll right 90 deg: the right wing points down.
    C = r.euler_to_dcm(np.pi / 2, 0.0, 0.0)
    np.testing.assert_allclose(C @ [0, 1, 0], [0, 0, 1], atol=1e-15)


def test_skew_is_the_cross_product():
    a, b = np.array([1.0, -2.0, 0.5]), np.array([0.3, 0.7, -1.1])
    np.testing.assert_allclose(r.skew(a) @ b, np.cross(a, b))


@pytest.mark.parametrize("q", _random_quats(20))
def test_quaternion_dcm_round_trip(q):
    np.testing.assert_allclose(r.dcm_to_quat(r.quat_to_dcm(q)), q, atol=1e-12)
    C = r.quat_to_dcm(q)
    np.testing.assert_allclose(C @ C.T, np.eye(3), atol=1e-12)
    assert np.linalg.det(C) == pytest.approx(1.0)


def test_quaternion_product_matches_dcm_product():
    qa, qb = _random_quats(2, seed=3)
    np.testing.assert_allclose(
        r.quat_to_dcm(r.quat_mul(qa, qb)), r.quat_to_dcm(qa) @ r.quat_to_dcm(qb), atol=1e-12
    )
    np.testing.assert_allclose(r.quat_mul(qa, r.quat_conj(qa)), [1, 0, 0, 0], atol=1e-12)


@pytest.mark.parametrize("rv", [np.array([0.3, -0.2, 1.0]), np.array([1e-7, 2e-7, -1e-7]),
                                np.array([0.0, 0.0, 3.0])])
def test_rotation_vector_round_trip_and_rodrigues(rv):
    np.testing.assert_allclose(r.quat_to_rotvec(r.rotvec_to_quat(rv)), rv, atol=1e-12)
    a = np.linalg.norm(rv)
    K = r.skew(rv / a)
    rodrigues = np.eye(3) + np.sin(a) * K + (1 - np.cos(a)) * K @ K
    np.testing.assert_allclose(r.rotvec_to_dcm(rv), rodrigues, atol=1e-12)


def test_euler_round_trip():
    rng = np.random.default_rng(5)
    for _ in range(50):
        e = np.array([rng.uniform(-3, 3), rng.uniform(-1.5, 1.5), rng.uniform(-3, 3)])
        np.testing.assert_allclose(r.dcm_to_euler(r.euler_to_dcm(*e)), e, atol=1e-10)
        np.testing.assert_allclose(r.quat_to_euler(r.euler_to_quat(*e)), e, atol=1e-10)


def test_orthonormalize_projects_onto_rotations():
    C = r.euler_to_dcm(0.1, 0.2, 0.3) + 1e-3 * np.random.default_rng(1).normal(size=(3, 3))
    R = r.orthonormalize(C)
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)
    assert np.linalg.det(R) == pytest.approx(1.0)


def test_zero_quaternion_is_an_error():
    with pytest.raises(ValueError):
        r.quat_normalize([0, 0, 0, 0])


def test_quaternion_rotation_of_a_vector_is_the_dcm_product():
    rng = np.random.default_rng(3)
    for _ in range(50):
        q = r.quat_normalize(rng.normal(size=4))
        v = rng.normal(size=3)
        assert np.allclose(r.quat_rotate_tuple(tuple(q), *v), r.quat_to_dcm(q) @ v,
                           rtol=0, atol=1e-14)
