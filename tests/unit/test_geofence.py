"""Geofence geometry (``sitl.autopilot.geofence``) on known answers: a square, a concave polygon, circles,
inclusion and exclusion together, an empty fence; fence items projected from latitude/longitude onto home's plane."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sitl.autopilot import geofence as gf
from sitl.geo import NedFrame, radii_of_curvature_m
from sitl.mavlink.mission import FENCE, FRAME_GLOBAL_INT, MissionItem

SQUARE = np.array([[-10.0, -10.0], [10.0, -10.0], [10.0, 10.0], [-10.0, 10.0]])  # north/east m
# a U opening north: the notch n 0..20, e -5..5 is outside
U_SHAPE = np.array([[-10.0, -15.0], [20.0, -15.0], [20.0, -5.0], [0.0, -5.0], [0.0, 5.0], [20.0, 5.0],
                    [20.0, 15.0], [-10.0, 15.0]])


@pytest.mark.parametrize("n,e,inside", [(0, 0, True), (9.9, -9.9, True), (10.1, 0, False), (0, -10.1, False),
                                        (-30, 30, False)])
def test_square(n, e, inside):
    assert gf.point_in_polygon(n, e, SQUARE) is inside
    assert gf.point_in_polygon(n, e, SQUARE[::-1]) is inside  # either vertex order


@pytest.mark.parametrize("n,e,inside", [(-5, 0, True), (10, 0, False), (10, -10, True), (10, 10, True),
                                        (19.9, 14.9, True), (25, 0, False), (10, 4.9, False), (10, 5.1, True)])
def test_concave_polygon(n, e, inside):
    assert gf.point_in_polygon(n, e, U_SHAPE) is inside


def test_circles_and_the_combined_rule():
    inc = gf.FenceCircle(0.0, 0.0, 30.0, inclusion=True)
    exc = gf.FenceCircle(10.0, 0.0, 5.0, inclusion=False)
    assert inc.contains(0.0, 29.9) and not inc.contains(0.0, 30.1)
    fence = gf.Fence((inc, exc))
    assert fence.contains(0.0, 0.0)
    assert not fence.contains(10.0, 4.0)  # inside the inclusion but in the exclusion
    assert not fence.contains(40.0, 0.0)  # outside the only inclusion
    # two inclusions: inside either is enough
    two = gf.Fence((gf.FencePolygon(SQUARE, True), gf.FencePolygon(SQUARE + [100.0, 0.0], True)))
    assert two.contains(0.0, 0.0) and two.contains(100.0, 0.0) and not two.contains(50.0, 0.0)
    # exclusions only: everything outside them is allowed
    only_exc = gf.Fence((gf.FencePolygon(SQUARE, False),))
    assert not only_exc.contains(0.0, 0.0) and only_exc.contains(1000.0, -1000.0)


def test_empty_fence_constrains_nothing():
    assert gf.Fence().empty and gf.Fence().contains(1e6, -1e6)
    assert gf.fence_from_items([], NedFrame(47.0, 8.0, 488.0)).empty


def item(seq: int, command: int, p1: float, lat: float, lon: float) -> MissionItem:
    return MissionItem(seq, FRAME_GLOBAL_INT, command, 0, 1, p1, 0.0, 0.0, 0.0, round(lat * 1e7), round(lon * 1e7),
                       0.0, FENCE)


def test_items_projected_onto_home_plane():
    home = NedFrame(47.0, 8.0, 488.0)
    m_r, n_r = radii_of_curvature_m(47.0)
    dlat, dlon = math.degrees(20.0 / m_r), math.degrees(20.0 / (n_r * math.cos(math.radians(47.0))))  # 20 m
    square = [item(i, gf.FENCE_POLYGON_INCLUSION, 4, 47.0 + a * dlat, 8.0 + b * dlon)
              for i, (a, b) in enumerate(((-1, -1), (1, -1), (1, 1), (-1, 1)))]
    items = [item(0, gf.FENCE_RETURN_POINT, 0, 47.0, 8.0)] + square + \
        [item(5, gf.FENCE_CIRCLE_EXCLUSION, 5.0, 47.0 + 0.5 * dlat, 8.0)]
    fence = gf.fence_from_items(items, home)
    assert len(fence.areas) == 2  # the return point is no area
    np.testing.assert_allclose(np.abs(fence.areas[0].vertices_ne_m), 20.0, atol=0.01)
    assert fence.areas[1].north_m == pytest.approx(10.0, abs=0.01) and fence.areas[1].radius_m == 5.0
    assert fence.contains(0.0, 0.0) and fence.contains(-19.0, 19.0)
    assert not fence.contains(21.0, 0.0) and not fence.contains(12.0, 0.0)


def test_two_inclusion_areas_px4_union_ardupilot_intersection():
    a = gf.FencePolygon(SQUARE, inclusion=True)  # n, e -10..10
    b = gf.FenceCircle(15.0, 0.0, 10.0, inclusion=True)  # n 5..25 on e 0
    fence = gf.Fence((a, b))
    for n, e, union, both in [(0.0, 0.0, True, False), (8.0, 0.0, True, True), (20.0, 0.0, True, False),
                              (30.0, 0.0, False, False)]:
        assert fence.contains(n, e) is union, (n, e)
        assert fence.contains(n, e, inclusion_union=False) is both, (n, e)
    assert gf.Fence((a, gf.FenceCircle(8.0, 0.0, 1.0, inclusion=False))).contains(8.0, 0.0, False) is False
