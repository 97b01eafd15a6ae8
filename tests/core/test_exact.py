"""The exact orientation predicate against rational arithmetic, on configurations where
floating point cannot decide (points on or within rounding of a plane)."""

from fractions import Fraction

import numpy as np
import pytest

from hybridvr import _core


def exact_sign(points):
    a, b, c, d = ([Fraction(float(x)) for x in p] for p in points)
    u, v, w = ([q[i] - a[i] for i in range(3)] for q in (b, c, d))
    det = u[0] * (v[1] * w[2] - v[2] * w[1]) - u[1] * (v[0] * w[2] - v[2] * w[0]) + u[2] * (v[0] * w[1] - v[1] * w[0])
    return (det > 0) - (det < 0)


@pytest.mark.parametrize("offset", [0.0, 1e-17, 1e-15, 1e-12, 1e6])
def test_nearly_coplanar_points(offset):
    rng = np.random.default_rng(7)
    for _ in range(400):
        a, b, c = rng.uniform(-3, 3, size=(3, 3)) + offset
        s, t = rng.uniform(-1, 2, size=2)
        d = a + s * (b - a) + t * (c - a)  # on the plane up to rounding
        d = d + rng.choice([0.0, 1e-16, -1e-16, 3e-15]) * rng.normal(size=3)
        points = np.array([a, b, c, d])
        assert _core.orient3d_sign(points) == exact_sign(points), points.tolist()


def test_exactly_coplanar_and_general_points():
    rng = np.random.default_rng(8)
    for _ in range(200):
        grid = rng.integers(-4, 5, size=(4, 3)) * 0.5
        grid[3] = grid[0] + (grid[1] - grid[0]) * 2 - (grid[2] - grid[0])  # coplanar, exact in binary
        assert _core.orient3d_sign(grid) == exact_sign(grid) == 0
        general = rng.normal(size=(4, 3))
        assert _core.orient3d_sign(general) == exact_sign(general)
