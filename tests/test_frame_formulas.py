"""The frame's per-pixel formulas, bound from the core for Python (bind_frame.cpp,
bind_probe.cpp): pixel rays, the slices in front of background geometry and the
optical-depth table, against the camera's own inverse map (camera_to_screen), brute
force over the slices and -ln(1 - a) in numpy."""

import numpy as np
import pytest

import hybridvr
from hybridvr import _core

BOUNDS = (-1.0, 1.0, -2.0, 2.0, -1.0, 1.0)


def _frame(parallel, width=40, height=24, samples=60):
    camera = hybridvr.Camera.fit(BOUNDS, parallel_projection=parallel, aspect=width / height)
    return camera.frame(BOUNDS, width, height, samples)


def _pixels(frame):
    h, w = np.mgrid[0:frame.height, 0:frame.width]
    return w.ravel().astype(np.float64), h.ravel().astype(np.float64)


@pytest.mark.parametrize("parallel", [False, True])
def test_pixel_rays_pass_through_the_pixel_centres(parallel):
    frame = _frame(parallel)
    w, h = _pixels(frame)
    x0, y0, dx, dy, cos_theta = _core.pixel_rays(frame.core, w, h)
    for z in (frame.near, 0.5 * (frame.near + frame.far), frame.far):
        screen = frame.camera_to_screen(np.stack([x0 + dx * z, y0 + dy * z, np.full(w.size, z)], axis=1))
        np.testing.assert_allclose(screen[:, 0], w, rtol=0, atol=1e-9)
        np.testing.assert_allclose(screen[:, 1], h, rtol=0, atol=1e-9)
        np.testing.assert_allclose(screen[:, 2], (z - frame.near) / frame.dz - 0.5, rtol=0, atol=1e-9)
    if parallel:
        assert np.all(dx == 0) and np.all(dy == 0) and np.all(cos_theta == 1)
    else:
        assert np.all(x0 == 0) and np.all(y0 == 0)
        np.testing.assert_allclose(cos_theta, 1 / np.sqrt(1 + dx**2 + dy**2), rtol=1e-15)
        # The view direction: the image centre's ray (even sizes: between four pixels).
        assert np.abs(dx).min() == pytest.approx(frame.tan_half * frame.aspect / frame.width, rel=1e-12)
    np.testing.assert_array_equal(frame.cos_theta().ravel(), cos_theta)


@pytest.mark.parametrize("parallel", [False, True])
def test_slices_before_counts_the_slices_strictly_in_front(parallel):
    frame = _frame(parallel)
    w, h = _pixels(frame)
    cos_theta = _core.pixel_rays(frame.core, w, h)[4]
    rng = np.random.default_rng(3)
    along = frame.slice_depths()[None, :] / cos_theta[:, None]  # (pixels, slices) distances
    distance = rng.uniform(frame.near - frame.dz, frame.far + frame.dz, w.size) / cos_theta
    ties = rng.integers(0, frame.samples, w.size)
    exact = rng.uniform(size=w.size) < 0.3
    special = [np.inf, -np.inf, np.nan, 0.0, 1e300, -1e300]
    exact[:len(special)] = False
    distance[exact] = along[exact, ties[exact]]  # exactly at a slice: that slice is dropped
    distance[:len(special)] = special
    got = _core.slices_before(frame.core, w, h, distance)
    with np.errstate(invalid="ignore"):
        expected = (along < distance[:, None]).sum(axis=1)
    expected[0] = frame.samples  # inf: no geometry
    np.testing.assert_array_equal(got, expected)
    assert exact.sum() > 100 and np.all(got[exact] == ties[exact])


def test_pixel_arrays_of_different_lengths_are_an_error():
    frame = _frame(False).core
    with pytest.raises(ValueError, match="pixel_rays: w has 3 entries and h 2"):
        _core.pixel_rays(frame, np.zeros(3), np.zeros(2))
    with pytest.raises(ValueError, match="slices_before: 1 distances for 2 pixels"):
        _core.slices_before(frame, np.zeros(2), np.zeros(2), np.zeros(1))


def test_optical_depth_table_is_minus_log_of_the_transparency():
    opacity = np.array([0.0, 0.25, 0.5, 0.999, 1.0], dtype=np.float32)
    got = _core.optical_depth_table(opacity, (2.0, 3.0))
    expected = -np.log1p(-opacity[:4].astype(np.float64))
    np.testing.assert_allclose(got[:4], expected, rtol=1e-6)
    assert got[0] == 0 and got[4] == np.inf
    with pytest.raises(ValueError, match="optical_depth_table: the opacity table is empty"):
        _core.optical_depth_table(np.zeros(0, dtype=np.float32), (0.0, 1.0))
