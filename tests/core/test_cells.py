"""Per-shape math of the core (cells/*.h: shape functions, inverse isoparametric map),
checked through the rasterizer's sampled values: the core has no direct hook for it.

Every written sample of a single cell must carry the cell's own interpolation of the
node values at that sample (tests/_oracle.py: interpolate_in_cell), for fields that
the shape functions reproduce only as shape functions (x*y*z on a hex, ...), not as
linear functions.
"""
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.dirname(__file__)))

import numpy as np  # noqa: E402
import pytest  # noqa: E402

import _fixtures as fx  # noqa: E402
import _oracle  # noqa: E402
from _fixtures import HEX, PYRAMID, TET, TYPES, WEDGE  # noqa: E402
from hybridvr import Camera  # noqa: E402

RTOL, ATOL = 1e-5, 1e-6


def render_cell(ctype, pts, node_values, rng, perspective, size=(24, 20, 16)):
    mesh = fx.Mesh.single(ctype, pts)
    camera = Camera.fit(mesh.bounds, direction=rng.normal(size=3),
                        parallel_projection=not perspective).zoom(1.3)
    frame = camera.frame(mesh.bounds, *size)
    r = fx.rasterize(frame, mesh, [node_values], [True])
    X = frame.sample_points(*r.where.T)
    return mesh, frame, r, X


def affine_cell(rng, ctype, mirror=False):
    """The reference cell under a random affine map: planar faces, so the geometric
    cell and the isoparametric one are the same solid."""
    while True:
        A = rng.normal(size=(3, 3)) + 2 * np.eye(3)
        if abs(np.linalg.det(A)) > 0.5:
            break
    if mirror:
        A = A @ np.diag([-1.0, 1.0, 1.0])
    return np.array(fx.UNIT[ctype], float) @ A.T + rng.normal(size=3)


def pcoords(ctype, pts, X):
    return np.array([_oracle.invert_map(ctype, pts, x) for x in X])


def inside_reference(ctype, p, margin):
    """Parametric points inside the reference cell by more than `margin` (a pyramid's
    parameter space is the unit cube, its top face collapsed onto the apex)."""
    r, s, t = p.T
    if ctype == TET:
        return (p > margin).all(axis=1) & (r + s + t < 1 - margin)
    box = np.all((p > margin) & (p < 1 - margin), axis=1)
    if ctype == WEDGE:
        return box & (r + s < 1 - margin)
    return box


def nonlinear(points):
    x, y, z = np.asarray(points, float).T
    return x * y * z + 0.5 * x * x - y * z + 2.0


@pytest.mark.parametrize("perspective", [True, False])
@pytest.mark.parametrize("ctype", TYPES)
def test_affine_cell_nonlinear_field_is_the_shape_function_interpolant(ctype, perspective):
    rng = np.random.default_rng(100 + ctype + 7 * perspective)
    for mirror in (False, True):
        pts = affine_cell(rng, ctype, mirror)
        node_values = nonlinear(pts)
        mesh, frame, r, X = render_cell(ctype, pts, node_values, rng, perspective)
        assert len(X) > 100
        want = np.array([_oracle.interpolate_in_cell(ctype, pts, node_values, x) for x in X])
        np.testing.assert_allclose(r.values[:, 0], want, rtol=RTOL, atol=ATOL)
        if ctype != TET:  # the interpolant is not the field itself
            assert np.abs(want - nonlinear(X)).max() > 1e-3
        # Written samples are exactly those inside the reference cell (boundary band
        # ignored): the parametric view of the same containment.
        grid, _ = fx.sample_grid(frame)
        lo, hi = pts.min(axis=0) - 1e-6, pts.max(axis=0) + 1e-6
        near = np.all((grid >= lo) & (grid <= hi), axis=1)
        p = np.full((near.sum(), 3), np.nan)
        for i, x in enumerate(grid[near]):
            try:
                p[i] = _oracle.invert_map(ctype, pts, x)
            except RuntimeError:  # no preimage (beyond a pyramid's apex): outside
                assert fx.locate(mesh, x[None])[0][0] == -1
        written = r.dense(frame)[0].ravel()[near]
        strictly_in = inside_reference(ctype, p, 1e-7)
        strictly_out = ~inside_reference(ctype, p, -1e-7)  # NaN rows count as outside
        assert not (strictly_in & ~written).any()
        assert not (strictly_out & written).any()
        assert strictly_in.sum() == len(X) - (written & ~strictly_in).sum()


@pytest.mark.parametrize("ctype", [HEX, WEDGE, PYRAMID])
def test_distorted_cell_values_follow_the_inverse_map(ctype):
    # Non-planar faces and a non-affine map: the sample's parametric coordinates come
    # from Newton on the trilinear (or wedge / pyramid) map.
    rng = np.random.default_rng(200 + ctype)
    checked = 0
    for trial in range(6):
        pts = fx.random_cell(rng, ctype, jitter=0.15, inverted=("none", "order", "reflect")[trial % 3])
        if not fx.centroid_cones_consistent(ctype, pts):
            continue
        node_values = rng.normal(size=len(pts)) + nonlinear(pts)
        mesh, frame, r, X = render_cell(ctype, pts, node_values, rng, trial % 2 == 0)
        want = np.array([_oracle.interpolate_in_cell(ctype, pts, node_values, x) for x in X])
        # The core keeps interpolated values inside the node values' range, which only
        # matters in the thin band between the split faces and the curved cell.
        want = np.clip(want, node_values.min(), node_values.max())
        np.testing.assert_allclose(r.values[:, 0], want, rtol=RTOL, atol=ATOL)
        checked += len(X)
    assert checked > 500


@pytest.mark.parametrize("ctype", TYPES)
def test_values_stay_within_the_node_range(ctype):
    rng = np.random.default_rng(300 + ctype)
    pts = fx.random_cell(rng, ctype, jitter=0.12)
    node_values = rng.normal(size=len(pts)) * 10
    _, _, r, X = render_cell(ctype, pts, node_values, rng, True)
    assert len(X) > 50
    assert r.values.min() >= np.float32(node_values.min())
    assert r.values.max() <= np.float32(node_values.max())


@pytest.mark.parametrize("ctype", TYPES)
def test_each_node_value_is_its_shape_function(ctype):
    # A field that is 1 at one node and 0 at the others samples to that node's shape
    # function; summed over the nodes they give 1 (partition of unity).
    rng = np.random.default_rng(400 + ctype)
    pts = affine_cell(rng, ctype)
    n = len(pts)
    total = None
    for k in range(n):
        values = np.eye(n)[k]
        _, _, r, X = render_cell(ctype, pts, values, np.random.default_rng(1), False)
        p = pcoords(ctype, pts, X)
        want = np.array([_oracle.shape_functions(ctype, q)[k] for q in p])
        np.testing.assert_allclose(r.values[:, 0], want, rtol=RTOL, atol=ATOL)
        total = r.values[:, 0].astype(np.float64) if total is None else total + r.values[:, 0]
    np.testing.assert_allclose(total, 1.0, rtol=0, atol=1e-6)


def test_pyramid_near_its_apex():
    # The pyramid map is singular at the apex; samples close to it still get the
    # interpolant (which tends to the apex value).
    pts = np.array(fx.UNIT[PYRAMID], float)
    pts[4] = (0.3, 0.6, 1.0)
    values = np.array([1.0, 2.0, 3.0, 4.0, 10.0])
    camera = Camera((0.4, 0.5, 5.0), (0.4, 0.5, 0.0), view_up=(0, 1, 0),
                    parallel_projection=True, parallel_scale=0.6)
    mesh = fx.Mesh.single(PYRAMID, pts)
    frame = camera.frame(mesh.bounds, 24, 24, 40)
    r = fx.rasterize(frame, mesh, [values], [True])
    X = frame.sample_points(*r.where.T)
    p = pcoords(PYRAMID, pts, X)
    assert (p[:, 2] > 0.9).sum() >= 3
    want = np.array([_oracle.interpolate_in_cell(PYRAMID, pts, values, x) for x in X])
    np.testing.assert_allclose(r.values[:, 0], want, rtol=RTOL, atol=ATOL)
