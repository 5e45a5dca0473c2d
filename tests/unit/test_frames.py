"""companion.frames: rotations against scipy's, round trips on seeded random attitudes, angle wrapping."""

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from companion import frames as fr

RNG_SEED = 1


def _random_rotations(n: int) -> list[Rotation]:
    rng = np.random.default_rng(RNG_SEED)
    return [Rotation.random(random_state=rng) for _ in range(n)]


def test_matrices_agree_with_scipy() -> None:
    for r in _random_rotations(50):
        x, y, z, w = r.as_quat()
        np.testing.assert_allclose(fr.matrix_from_quaternion([w, x, y, z]), r.as_matrix(), atol=1e-12)
        yaw, pitch, roll = r.as_euler("ZYX")
        np.testing.assert_allclose(fr.matrix_from_euler_zyx(roll, pitch, yaw), r.as_matrix(), atol=1e-12)
        q = fr.quaternion_from_euler_zyx(roll, pitch, yaw)
        np.testing.assert_allclose(q, np.sign(w) * np.array([w, x, y, z]), atol=1e-12)


def test_round_trips() -> None:
    for r in _random_rotations(50):
        x, y, z, w = r.as_quat()
        q = np.sign(w) * np.array([w, x, y, z])
        np.testing.assert_allclose(fr.quaternion_from_matrix(fr.matrix_from_quaternion(q)), q, atol=1e-12)
        R = r.as_matrix()
        np.testing.assert_allclose(fr.matrix_from_euler_zyx(*fr.euler_zyx_from_matrix(R)), R, atol=1e-12)


def test_unnormalised_quaternion_is_normalised_and_bad_ones_refused() -> None:
    np.testing.assert_allclose(fr.matrix_from_quaternion([2.0, 0, 0, 0]), np.eye(3))
    for bad in ([0, 0, 0, 0], [math.nan, 0, 0, 1], [math.inf, 0, 0, 0]):
        with pytest.raises(ValueError):
            fr.matrix_from_quaternion(bad)


def test_skew_cross_norm_and_wrap() -> None:
    rng = np.random.default_rng(RNG_SEED)
    for _ in range(20):
        w, p = rng.normal(size=3), rng.normal(size=3)
        np.testing.assert_allclose(fr.skew(w) @ p, np.cross(w, p), atol=1e-12)
        np.testing.assert_allclose(fr.cross3(w, p), np.cross(w, p), atol=1e-12)
        assert fr.norm3(w) == pytest.approx(float(np.linalg.norm(w)))
    for a in np.linspace(-20.0, 20.0, 401):
        b = fr.wrap_pi(float(a))
        assert -math.pi < b <= math.pi
        assert math.isclose(math.cos(a), math.cos(b), abs_tol=1e-9) and math.isclose(math.sin(a), math.sin(b), abs_tol=1e-9)
    assert fr.wrap_pi(math.pi) == pytest.approx(math.pi) and fr.wrap_pi(-math.pi) == pytest.approx(math.pi)
