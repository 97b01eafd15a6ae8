"""The sample grid against DESIGN.md's formulas computed independently (tests/_design_oracle.py,
from the camera's parameters only): ray directions, slice depths and every sample the
rasterizer writes for a known tetrahedron, on a non-square image seen off-axis.

What these catch: a field of view off by 2 % (a sample 0.7 units off-axis moves by
0.014, its linear-field value by ~0.02 against a float32 tolerance of ~1e-6); a
half-pixel shift of the rays (a value off by half a pixel's footprint, ~0.02); slices
shifted by half a slice; a wrong aspect ratio (W != H here)."""
import numpy as np
import pytest

import hybridvr
from _design_oracle import FLOAT32_EPS, sample_grid
from _fixtures import TET, Mesh, rasterize

WIDTH, HEIGHT, SAMPLES = 29, 17, 23  # non-square, odd: no symmetry hides an offset
TET_POINTS = np.array([[-0.45, -0.30, -0.25], [0.62, -0.18, 0.05], [0.05, 0.58, -0.12], [0.10, 0.07, 0.66]])
GRADIENT, CONSTANT = np.array([1.0, -2.0, 0.5]), 3.0  # node field g . x + c: linear, so exact in a tet


def _camera(parallel):
    # Off-axis: the focal point is off the tet's centre, view_up is not perpendicular to
    # the view direction, and no axis lines up with the image.
    position, focal = np.array([3.1, -2.3, 1.7]), np.array([0.35, 0.2, -0.05])
    forward = (focal - position) / np.linalg.norm(focal - position)
    depths = (TET_POINTS - position) @ forward
    clipping = (float(depths.min()) - 0.13, float(depths.max()) + 0.21)
    return hybridvr.Camera(tuple(position), tuple(focal), view_up=(0.1, 0.3, 1.0), view_angle=21.0,
                           clipping_range=clipping, parallel_projection=parallel, parallel_scale=0.7)


def _frame(camera):
    return camera.frame((-1.0, 1.0, -1.0, 1.0, -1.0, 1.0), WIDTH, HEIGHT, SAMPLES)


def _design_points(camera):
    near, far = camera.clipping_range
    points, _, _ = sample_grid(camera, WIDTH, HEIGHT, SAMPLES, near, far)
    return points  # (H, W, S, 3)


@pytest.mark.parametrize("parallel", [False, True], ids=["perspective", "parallel"])
def test_view_frame_follows_the_design_formulas(parallel):
    camera = _camera(parallel)
    frame = _frame(camera)
    points = _design_points(camera)
    h, w, s = np.meshgrid(np.arange(HEIGHT), np.arange(WIDTH), np.arange(SAMPLES), indexing="ij")
    scale = np.abs(points).max()
    np.testing.assert_allclose(frame.sample_points(w, h, s), points, rtol=0, atol=1e-12 * scale)
    screen = frame.camera_to_screen(frame.world_to_camera(points.reshape(-1, 3))).reshape(points.shape)
    np.testing.assert_allclose(screen, np.stack([w, h, s], axis=-1), rtol=0, atol=1e-9)
    near, far = camera.clipping_range
    np.testing.assert_allclose(frame.slice_depths(), near + (np.arange(SAMPLES) + 0.5) * (far - near) / SAMPLES,
                               rtol=0, atol=1e-13 * far)
    if not parallel:
        directions = points[:, :, 1] - points[:, :, 0]
        directions /= np.linalg.norm(directions, axis=-1, keepdims=True)
        np.testing.assert_allclose(frame.ray_directions(), directions, rtol=0, atol=1e-12)


def _barycentric(points):
    """Barycentric coordinates (..., 4) of points in TET_POINTS."""
    a = TET_POINTS[0]
    m = (TET_POINTS[1:] - a).T
    lam = np.linalg.solve(m, (points - a).reshape(-1, 3).T).T.reshape(points.shape)
    return np.concatenate([1.0 - lam.sum(axis=-1, keepdims=True), lam], axis=-1)


@pytest.mark.parametrize("parallel", [False, True], ids=["perspective", "parallel"])
def test_every_sample_of_a_tet_is_where_the_design_puts_it(parallel):
    camera = _camera(parallel)
    frame = _frame(camera)
    points = _design_points(camera)
    mesh = Mesh(TET_POINTS, np.arange(4, dtype=np.int64), np.array([0, 4], dtype=np.int64),
                np.array([TET], dtype=np.uint8))
    field = TET_POINTS @ GRADIENT + CONSTANT
    raster = rasterize(frame, mesh, [field], [True])
    written = np.zeros((HEIGHT, WIDTH, SAMPLES), dtype=bool)
    got = np.full((HEIGHT, WIDTH, SAMPLES), np.nan)
    w, h, s = raster.where.T
    written[h, w, s] = True
    got[h, w, s] = raster.values[:, 0]

    lam = _barycentric(points)
    inside, outside = (lam > 1e-9).all(axis=-1), (lam < -1e-9).any(axis=-1)
    assert inside.sum() > 200, "the tet should cover a good part of the grid"
    assert written[inside].all(), f"{np.count_nonzero(inside & ~written)} samples inside the tet not written"
    assert not written[outside].any(), f"{np.count_nonzero(outside & written)} samples outside the tet written"
    # Each value is the linear field at the design's sample position, to float32 rounding.
    want = points @ GRADIENT + CONSTANT
    tolerance = 4 * FLOAT32_EPS * np.abs(want[written]).max()
    error = np.abs(got[written] - want[written])
    assert error.max() <= tolerance, f"sample values off by up to {error.max():.3g} (float32: {tolerance:.3g})"
