"""PoseBuffer: a frame's pose interpolated from telemetry samples (companion/estimation/pose.py).

Independent answers: linear interpolation written out by hand, scipy's Slerp for the attitude, the velocity times
the gap for the extrapolation.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation, Slerp

from companion.estimation.pose import Pose, PoseBuffer, slerp


def _q_wxyz(rot: Rotation) -> np.ndarray:
    x, y, z, w = rot.as_quat()
    return np.array([w, x, y, z])


def _rot(q_wxyz: np.ndarray) -> Rotation:
    w, x, y, z = q_wxyz
    return Rotation.from_quat([x, y, z, w])


def _pose(t: float, pos, vel, rot: Rotation, rates=(0.0, 0.0, 0.0)) -> Pose:
    return Pose(t, np.array(pos, dtype=float), np.array(vel, dtype=float), _q_wxyz(rot), np.array(rates, float))


def _same_rotation(q_a: np.ndarray, q_b: np.ndarray, tol_rad: float = 1e-9) -> bool:
    return (_rot(q_a).inv() * _rot(q_b)).magnitude() < tol_rad


def test_interpolation_between_two_samples_matches_lerp_and_scipy_slerp():
    r0 = Rotation.from_euler("ZYX", [0.3, 0.05, -0.08])  # yaw, pitch, roll
    r1 = Rotation.from_euler("ZYX", [1.1, -0.12, 0.2])
    a = _pose(10.00, (1.0, 2.0, -5.0), (0.5, -1.0, 0.2), r0, (0.1, 0.0, -0.3))
    b = _pose(10.10, (2.0, 0.0, -6.0), (1.5, 1.0, -0.2), r1, (0.3, 0.2, 0.1))
    buf = PoseBuffer(maxlen=10, max_extrapolation_s=0.05)
    assert buf.add(a) and buf.add(b)
    ref = Slerp([0.0, 1.0], Rotation.concatenate([r0, r1]))
    for stamp in (10.0, 10.013, 10.05, 10.0999):
        f = (stamp - 10.0) / 0.1
        p = buf.at(stamp)
        assert p is not None and p.stamp_s == stamp
        np.testing.assert_allclose(p.pos_ned_m, [1.0 + f, 2.0 - 2.0 * f, -5.0 - f], atol=1e-12)
        np.testing.assert_allclose(p.vel_ned_mps, [0.5 + f, -1.0 + 2.0 * f, 0.2 - 0.4 * f], atol=1e-12)
        np.testing.assert_allclose(p.rates_frd_radps, [0.1 + 0.2 * f, 0.2 * f, -0.3 + 0.4 * f], atol=1e-12)
        assert abs(np.linalg.norm(p.q_wxyz) - 1.0) < 1e-12
        assert _same_rotation(p.q_wxyz, _q_wxyz(ref([f])[0]))
    # the midpoint lies half the relative angle from each end (a lerp of quaternions would too, but not at 0.13)
    mid = buf.at(10.05)
    ang = (r0.inv() * r1).magnitude()
    assert (r0.inv() * _rot(mid.q_wxyz)).magnitude() == pytest.approx(ang / 2, abs=1e-9)


def test_slerp_takes_the_short_arc_and_handles_near_identical_quaternions():
    r0 = Rotation.from_euler("z", 170, degrees=True)
    r1 = Rotation.from_euler("z", -170, degrees=True)  # 20 deg apart through 180
    q1 = -_q_wxyz(r1)  # the same rotation with the sign that points the long way
    ref = Slerp([0.0, 1.0], Rotation.concatenate([r0, r1]))
    for f in (0.25, 0.5, 0.9):
        assert _same_rotation(slerp(_q_wxyz(r0), q1, f), _q_wxyz(ref([f])[0]))
    yaw_mid = _rot(slerp(_q_wxyz(r0), q1, 0.5)).as_euler("ZYX", degrees=True)[0]
    assert abs(yaw_mid) == pytest.approx(180.0, abs=1e-7)  # through 180, not through 0
    near = Rotation.from_euler("x", 1e-3, degrees=True) * r0  # dot > 0.9995: the normalised-lerp branch
    got = slerp(_q_wxyz(r0), _q_wxyz(near), 0.5)
    assert _same_rotation(got, _q_wxyz(Slerp([0, 1], Rotation.concatenate([r0, near]))([0.5])[0]), 1e-9)


def test_before_the_buffer_or_too_far_after_gives_none():
    buf = PoseBuffer(maxlen=10, max_extrapolation_s=0.05)
    assert buf.at(1.0) is None  # empty
    buf.add(_pose(1.0, (0, 0, -5), (1, 0, 0), Rotation.identity()))
    buf.add(_pose(1.1, (0.1, 0, -5), (1, 0, 0), Rotation.identity()))
    assert buf.at(0.9999) is None
    assert buf.at(1.1 + 0.0501) is None
    assert buf.at(math.nan) is None
    assert buf.at(1.0) is not None and buf.at(1.1) is not None


def test_small_extrapolation_uses_the_velocity():
    r = Rotation.from_euler("ZYX", [0.7, 0.02, 0.01])
    buf = PoseBuffer(maxlen=10, max_extrapolation_s=0.05)
    buf.add(_pose(2.0, (0.0, 0.0, -5.0), (9.0, 9.0, 9.0), Rotation.identity()))
    buf.add(_pose(2.1, (3.0, -1.0, -5.0), (2.0, -4.0, 0.5), r, (0.1, 0.2, 0.3)))
    p = buf.at(2.14)
    assert p is not None and p.stamp_s == 2.14
    np.testing.assert_allclose(p.pos_ned_m, [3.0 + 2.0 * 0.04, -1.0 - 4.0 * 0.04, -5.0 + 0.5 * 0.04], atol=1e-12)
    np.testing.assert_allclose(p.vel_ned_mps, [2.0, -4.0, 0.5])
    assert _same_rotation(p.q_wxyz, _q_wxyz(r))
    np.testing.assert_allclose(p.rates_frd_radps, [0.1, 0.2, 0.3])
    # exactly the last stamp: the last sample itself
    np.testing.assert_allclose(buf.at(2.1).pos_ned_m, [3.0, -1.0, -5.0])


def test_out_of_order_repeated_and_non_finite_samples_are_refused():
    buf = PoseBuffer(maxlen=10)
    ident = Rotation.identity()
    assert buf.add(_pose(1.0, (0, 0, 0), (0, 0, 0), ident))
    assert not buf.add(_pose(0.5, (9, 9, 9), (0, 0, 0), ident))  # older
    assert not buf.add(_pose(1.0, (9, 9, 9), (0, 0, 0), ident))  # repeated stamp
    assert not buf.add(_pose(1.5, (math.nan, 0, 0), (0, 0, 0), ident))
    assert not buf.add(Pose(1.5, np.zeros(3), np.zeros(3), np.array([math.nan, 0, 0, 1.0]), np.zeros(3)))
    assert not buf.add(_pose(math.nan, (0, 0, 0), (0, 0, 0), ident))
    assert not buf.add(_pose(math.inf, (0, 0, 0), (0, 0, 0), ident))
    assert len(buf) == 1 and buf.latest.stamp_s == 1.0
    np.testing.assert_allclose(buf.latest.pos_ned_m, 0.0)
    assert buf.add(_pose(2.0, (2, 0, 0), (0, 0, 0), ident))
    np.testing.assert_allclose(buf.at(1.5).pos_ned_m, [1.0, 0.0, 0.0])  # the refused samples left no trace


def test_maxlen_is_honoured_and_the_oldest_drop_out():
    buf = PoseBuffer(maxlen=5, max_extrapolation_s=0.05)
    for k in range(12):  # stamps k/8 s: exact in binary
        assert buf.add(_pose(0.125 * k, (float(k), 0, 0), (0, 0, 0), Rotation.identity()))
    assert len(buf) == 5
    assert buf.latest.stamp_s == 1.375
    assert buf.at(0.874) is None  # sample 6 dropped: 7..11 remain
    assert buf.at(0.875) is not None
    np.testing.assert_allclose(buf.at(0.9375).pos_ned_m, [7.5, 0.0, 0.0], atol=1e-9)
    np.testing.assert_allclose(buf.at(1.3125).pos_ned_m, [10.5, 0.0, 0.0], atol=1e-9)


def test_covers_says_whether_a_stamp_is_interpolated():
    buf = PoseBuffer(maxlen=10)
    assert not buf.covers(1.0)
    buf.add(_pose(1.0, (0, 0, -5), (1, 0, 0), Rotation.identity()))
    assert buf.covers(0.5) and buf.covers(1.0) and not buf.covers(1.01)
