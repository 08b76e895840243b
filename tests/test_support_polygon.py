"""Signed margins of the support polygon (eqs. (10), (11)) on hand-made shapes."""

from __future__ import annotations

import numpy as np
import pytest

from hybridkit import support_margin

SQUARE = np.array([[0.0, 0.0], [2.0, 0.0], [2.0, 2.0], [0.0, 2.0], [1.0, 1.0]])


@pytest.mark.parametrize(
    ("point", "expected"),
    [
        ((1.0, 1.0), 1.0),  # centre: 1 m from every edge
        ((0.5, 1.0), 0.5),
        ((1.9, 0.2), 0.1),
        ((3.0, 1.0), -1.0),  # outside, nearest to the right edge
        ((3.0, 3.0), -np.sqrt(2.0)),  # outside, nearest to a corner
        ((2.0, 1.0), 0.0),  # on the boundary
    ],
)
def test_square(point, expected):
    assert support_margin(np.array(point), SQUARE) == pytest.approx(expected, abs=1e-12)


def test_triangle_inradius():
    triangle = np.array([[0.0, 0.0], [3.0, 0.0], [0.0, 4.0]])
    incentre = np.array([1.0, 1.0])  # inradius of the 3-4-5 triangle is 1
    assert support_margin(incentre, triangle) == pytest.approx(1.0, abs=1e-12)


def test_degenerate_polygons_have_no_interior():
    segment = np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0]])
    assert support_margin(np.array([1.0, 0.0]), segment) == pytest.approx(0.0, abs=1e-12)
    assert support_margin(np.array([1.0, 0.5]), segment) == pytest.approx(-0.5, abs=1e-12)
    assert support_margin(np.array([3.0, 0.0]), segment) == pytest.approx(-1.0, abs=1e-12)
    assert support_margin(np.array([0.0, 1.0]), np.array([[0.0, 0.0]])) == pytest.approx(-1.0)
    assert support_margin(np.array([0.0, 0.0]), np.empty((0, 2))) == -np.inf


from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402
from hypothesis.extra.numpy import arrays  # noqa: E402

from hybridkit.kinematics.support_polygon import support_margins_batch  # noqa: E402


@settings(max_examples=300, deadline=None)
@given(
    arrays(float, (6, 2), elements=st.floats(-1, 1)),
    arrays(bool, (6,)),
    arrays(float, (2,), elements=st.floats(-1.5, 1.5)),
)
def test_batched_margins_equal_the_hull_margins(points, active, centre):
    expected = support_margin(centre, points[active])
    found = support_margins_batch(points[None], active[None], centre[None])[0]
    if np.isinf(expected):
        assert found == expected
    else:
        assert found == pytest.approx(expected, abs=1e-9)


def test_batched_margins_on_the_square():
    centres = np.array([[1.0, 1.0], [3.0, 3.0], [2.0, 1.0]])
    points = np.repeat(SQUARE[None], 3, axis=0)
    found = support_margins_batch(points, np.ones((3, 5), dtype=bool), centres)
    np.testing.assert_allclose(found, [1.0, -np.sqrt(2.0), 0.0], atol=1e-12)


from hybridkit.kinematics.support_polygon import support_margins_by_directions  # noqa: E402


@settings(max_examples=200, deadline=None)
@given(
    arrays(float, (4, 16, 2), elements=st.integers(-4, 4).map(lambda k: k / 4.0)),
    arrays(bool, (4, 16)),
    arrays(float, (4, 2), elements=st.floats(-1.5, 1.5)),
)
def test_gift_wrapping_equals_hulls_on_grids_with_collinear_and_repeated_points(
    points, active, centres
):
    found = support_margins_batch(points, active, centres)
    by_directions = support_margins_by_directions(points, active, centres)
    for i in range(4):
        expected = support_margin(centres[i], points[i][active[i]])
        assert found[i] == pytest.approx(expected, abs=1e-9)
        assert by_directions[i] == pytest.approx(expected, abs=1e-9)


def test_gift_wrapping_on_many_points():
    rng = np.random.default_rng(7)
    points = rng.normal(size=(50, 38, 2))
    active = rng.random((50, 38)) < 0.6
    centres = rng.normal(scale=1.5, size=(50, 2))
    found = support_margins_batch(points, active, centres)
    expected = [support_margin(centres[i], points[i][active[i]]) for i in range(50)]
    np.testing.assert_allclose(found, expected, atol=1e-12)
    assert (found > 0).sum() >= 10  # both sides exercised
    assert (found < 0).sum() >= 10
