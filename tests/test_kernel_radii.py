"""The kernel radius floor (_core.kernel_radii, the core's kernel_radius): DESIGN's
"never below R_min", 1.5 sample spacings at the point's depth, against a numpy
evaluation of that rule, for perspective and parallel cameras."""

import numpy as np
import pytest

import hybridvr
from hybridvr import _core

BOUNDS = (-1.0, 1.0, -1.0, 1.0, -1.0, 1.0)


def _floor(frame, centers):
    """1.5 x max(pixel footprint, slice spacing along the ray) at each centre."""
    if not frame.perspective:
        return np.full(len(centers), 1.5 * max(2.0 * frame.parallel_scale / frame.height, frame.dz))
    z = np.maximum(centers[:, 2], frame.near)
    corner = np.sqrt(1.0 + frame.tan_half**2 * (1.0 + frame.aspect**2))  # the frame's widest ray
    inv_cos = np.minimum(corner, np.linalg.norm(np.column_stack([centers[:, :2], z]), axis=1) / z)
    return 1.5 * np.maximum(2.0 * z * frame.tan_half / frame.height, frame.dz * inv_cos)


@pytest.mark.parametrize("parallel", [False, True])
def test_radii_are_floored_as_the_design_says(parallel):
    camera = hybridvr.Camera.fit(BOUNDS, parallel_projection=parallel)
    frame = camera.frame(BOUNDS, 64, 48, 50)
    rng = np.random.default_rng(11)
    world = rng.uniform(-1, 1, size=(200, 3))
    centers = np.ascontiguousarray(frame.world_to_camera(world))
    radii = np.where(rng.uniform(size=200) < 0.5, 1e-4, rng.uniform(0.01, 0.3, size=200))
    points = _core.KernelPoints(centers, radii, [np.zeros(200)], [0.0])
    items = np.arange(200, dtype=np.int64)
    got = _core.kernel_radii(points, frame.core, items, -1.0)
    np.testing.assert_allclose(got, np.maximum(radii, _floor(frame, centers)), rtol=1e-12)
    assert (got > radii).any() and (got == radii).any()  # both the floor and the radius win somewhere
    fixed = _core.kernel_radii(points, frame.core, items[::7], 0.05)
    np.testing.assert_array_equal(fixed, np.maximum(radii[::7], 0.05))


def test_an_item_off_the_points_is_an_error():
    points = _core.KernelPoints(np.zeros((2, 3)), np.ones(2), [np.zeros(2)], [0.0])
    frame = hybridvr.Camera.fit(BOUNDS).frame(BOUNDS, 8, 8, 8).core
    with pytest.raises(ValueError, match=r"kernel_radii: items\[0\] = 2, expected 0 <= index < 2"):
        _core.kernel_radii(points, frame, np.array([2], dtype=np.int64), -1.0)
