"""Whole renders against closed forms: every pixel of hybridvr.render compared with
DESIGN.md's sample grid, segment opacity, front-to-back compositing and kernel weights,
written out independently in numpy (tests/_design_oracle.py), to a float32 tolerance
(`composite_tolerance`, ~1e-5 here), not a PSNR.

The scenes are small enough to see every number: a slab of constant value seen along
its normal (the direct and the raster sampler), the same slab with NaN cells (an exact
`samples_nan`), and one or two kernel points (each weight, the default boundary fade).
Each catches, far above its tolerance: opacity per unit length off by 30 % (alpha off by
~0.1), a field of view off by 2 % (perspective: every ray's segment length
dz / cos(theta) changes, alpha by ~1e-3), the colour table read one entry off (colour
off by 1/4095 of the ramp, 2.4e-4), the kernel's boundary fade halved (alpha by ~0.05)."""
import numpy as np
import pytest

import hybridvr
from _design_oracle import composite, composite_tolerance, kernel_weight, sample_grid, segment_opacity

WIDTH, HEIGHT, SAMPLES = 37, 23, 40
UNIT = 0.1  # unit_distance
RED = (1.0, 0.5, 0.25)  # colour ramp from black to this over [0, 1]
#: On the 4096-entry tables' lattice over [0, 1]: the opacity table's optical depth is
#: then used at an entry, not between two.
VALUE = 1228 / 4095


def _tf(opacity):
    return hybridvr.TransferFunction(colors=[(0.0, (0.0, 0.0, 0.0)), (1.0, RED)], opacity=opacity,
                                     unit_distance=UNIT)


def _ramp_color(values):
    return np.multiply.outer(values, RED)


def _ramp_opacity(values, lo, hi):
    return lo + (hi - lo) * np.asarray(values)


# --------------------------------------------------------------------------------------
# A slab of constant value
# --------------------------------------------------------------------------------------
# x and y nodes shifted off the rays (no sample on a cell face), z nodes off the slices.
AXIS = np.linspace(-3.0, 3.0, 7) + 0.0137
Z_NODES = np.array([0.0, 0.37, 0.83, 1.3])
NAN_CELL = (2, 3, 0)  # (i, j, k) of the cell that holds NaN in the NaN test (k = 0: the far layer)


def _slab_camera(parallel):
    return hybridvr.Camera((0.0, 0.0, 5.0), (0.0, 0.0, 0.0), view_up=(0.0, 1.0, 0.0), view_angle=30.0,
                           clipping_range=(3.2, 5.6), parallel_projection=parallel, parallel_scale=1.6)


def _slab_oracle(camera, nan_cells=False, opacity=(0.0, 0.2)):
    """Expected rgba (H, W, 4) of the slab of VALUE, and the number of samples in NaN cells."""
    near, far = camera.clipping_range
    points, segment, _ = sample_grid(camera, WIDTH, HEIGHT, SAMPLES, near, far)
    x, y, z = points[..., 0], points[..., 1], points[..., 2]
    for coordinate, nodes in ((x, AXIS), (y, AXIS), (z, Z_NODES)):  # no sample on a cell face: no tie to decide
        assert np.abs(coordinate[..., np.newaxis] - nodes).min() > 1e-9
    inside = (AXIS[0] < x) & (x < AXIS[-1]) & (AXIS[0] < y) & (y < AXIS[-1]) & (0.0 < z) & (z < Z_NODES[-1])
    nan = np.zeros_like(inside)
    if nan_cells:
        i, j, k = NAN_CELL
        nan = inside & (AXIS[i] < x) & (x < AXIS[i + 1]) & (AXIS[j] < y) & (y < AXIS[j + 1]) \
            & (Z_NODES[k] < z) & (z < Z_NODES[k + 1])
    alpha = _ramp_opacity(VALUE, *opacity)
    opacities = np.where(inside & ~nan, segment_opacity(alpha, segment[..., np.newaxis], UNIT), 0.0)
    colors = np.broadcast_to(_ramp_color(VALUE), opacities.shape + (3,))
    return composite(colors, opacities), int(nan.sum()), inside.sum(axis=-1).max()


def _slab(nan_cells=False):
    shape = (len(AXIS) - 1, len(AXIS) - 1, len(Z_NODES) - 1)
    values = np.full(shape, VALUE)
    if nan_cells:
        values[NAN_CELL] = np.nan
        return hybridvr.RectilinearGrid(AXIS, AXIS, Z_NODES, cell_data={"f": values})
    nodes = np.full(tuple(n + 1 for n in shape), VALUE)
    return hybridvr.RectilinearGrid(AXIS, AXIS, Z_NODES, point_data={"f": nodes})


def _render(data, camera, tf, **kw):
    return hybridvr.render(data, "f", camera=camera, transfer_function=tf, width=WIDTH, height=HEIGHT,
                           samples=SAMPLES, **kw)


def _assert_close(got, want, samples_per_ray):
    tolerance = composite_tolerance(samples_per_ray)
    error = np.abs(got.astype(np.float64) - want)
    where = np.unravel_index(np.argmax(error), error.shape)
    assert error.max() <= tolerance, \
        f"rgba{list(where)} = {got[where]:.7f}, the closed form {want[where]:.7f} (tolerance {tolerance:.2g})"


@pytest.mark.parametrize("sampler", ["direct", "raster"])
@pytest.mark.parametrize("parallel", [False, True], ids=["perspective", "parallel"])
def test_slab_composites_to_the_closed_form(sampler, parallel):
    camera = _slab_camera(parallel)
    want, _, per_ray = _slab_oracle(camera)
    result = _render(_slab(), camera, _tf([(0.0, 0.0), (1.0, 0.2)]), sampler=sampler)
    assert 0.3 < want[..., 3].min() and want[..., 3].max() < 0.9  # every ray crosses the slab; none terminates
    _assert_close(result.rgba, want, per_ray)
    assert result.stats["samples_nan"] == 0


@pytest.mark.parametrize("sampler", ["direct", "raster"])
@pytest.mark.parametrize("parallel", [False, True], ids=["perspective", "parallel"])
def test_samples_nan_counts_every_nan_sample_composited(sampler, parallel):
    # No ray terminates early here, so every NaN sample written is reached by
    # compositing and counted (samples behind early termination are not: see
    # docs/architecture.md, "Compositing").
    camera = _slab_camera(parallel)
    want, nan_samples, per_ray = _slab_oracle(camera, nan_cells=True)
    assert nan_samples > 50
    result = _render(_slab(nan_cells=True), camera, _tf([(0.0, 0.0), (1.0, 0.2)]), sampler=sampler)
    assert result.stats["samples_nan"] == nan_samples
    _assert_close(result.rgba, want, per_ray)


def test_samples_nan_stops_at_early_termination():
    # Opaque samples end every ray at its first sample, in front of the NaN cell (the
    # slab's far layer): compositing never reaches the NaN samples, none is counted.
    camera = _slab_camera(True)
    _, nan_samples, _ = _slab_oracle(camera, nan_cells=True)
    assert nan_samples > 50
    result = _render(_slab(nan_cells=True), camera, _tf([(0.0, 1.0), (1.0, 1.0)]))
    assert result.stats["samples_nan"] == 0
    assert (result.rgba[..., 3] == 1.0).all()


# --------------------------------------------------------------------------------------
# Kernel points
# --------------------------------------------------------------------------------------
def _kernel_camera(parallel):
    return hybridvr.Camera((0.3, -0.2, 4.0), (0.0, 0.0, 0.0), view_up=(0.0, 1.0, 0.0), view_angle=30.0,
                           clipping_range=(2.8, 5.2), parallel_projection=parallel, parallel_scale=1.1)


def _kernel_oracle(camera, centers, radii, values, kernel, opacity, boundary_weight=0.5):
    """Expected rgba of kernel points: per sample the weighted value, the fade
    min(1, sum(w) / (boundary_weight w(0))), the segment opacity of the faded opacity."""
    near, far = camera.clipping_range
    points, segment, _ = sample_grid(camera, WIDTH, HEIGHT, SAMPLES, near, far)
    weights = []
    for center, radius in zip(centers, radii):
        d = np.linalg.norm(points - center, axis=-1) / radius
        assert np.abs(d - 1.0).min() > 1e-6  # no sample on a sphere: no tie to decide
        weights.append(kernel_weight(kernel, d))
    weights = np.stack(weights)
    total = weights.sum(axis=0)
    with np.errstate(invalid="ignore"):
        value = np.where(total > 0, np.tensordot(values, weights, axes=1) / total, 0.0)
    fade = np.minimum(1.0, total / (boundary_weight * kernel_weight(kernel, 0.0))) if boundary_weight else 1.0
    faded = _ramp_opacity(value, *opacity) * fade
    opacities = np.where(total > 0, segment_opacity(faded, segment[..., np.newaxis], UNIT), 0.0)
    return composite(_ramp_color(value), opacities), (total > 0).sum(axis=-1).max()


def _cloud(centers, radii, values):
    return hybridvr.PointCloud(np.array(centers), {"f": np.array(values)}, radius=np.array(radii))


ONE = dict(centers=[(0.1, -0.05, 0.2)], radii=[0.9], values=[VALUE])
TWO = dict(centers=[(0.1, -0.05, 0.2), (-0.45, 0.3, -0.1)], radii=[0.9, 0.6], values=[0.2, 0.7])


@pytest.mark.parametrize("kernel", ["paper", "inverse_square", "wendland"])
@pytest.mark.parametrize("parallel", [False, True], ids=["perspective", "parallel"])
def test_one_kernel_point_with_the_default_fade(kernel, parallel):
    camera = _kernel_camera(parallel)
    opacity = (0.1, 0.1)
    want, per_ray = _kernel_oracle(camera, np.array(ONE["centers"]), ONE["radii"], np.array(ONE["values"]), kernel,
                                   opacity)
    result = _render(_cloud(**ONE), camera, _tf([(0.0, opacity[0]), (1.0, opacity[1])]), sampler="kernel",
                     kernel=kernel, kernel_min_radius=0)
    assert 0.1 < want[..., 3].max() < 0.99 and (want[..., 3] == 0).any()  # inside the picture; no early end
    _assert_close(result.rgba, want, per_ray)


@pytest.mark.parametrize("boundary_weight", [0.5, 0.0, 2.0])
@pytest.mark.parametrize("parallel", [False, True], ids=["perspective", "parallel"])
def test_two_overlapping_kernel_points(boundary_weight, parallel):
    camera = _kernel_camera(parallel)
    opacity = (0.05, 0.2)
    want, per_ray = _kernel_oracle(camera, np.array(TWO["centers"]), TWO["radii"], np.array(TWO["values"]), "paper",
                                   opacity, boundary_weight)
    result = _render(_cloud(**TWO), camera, _tf([(0.0, opacity[0]), (1.0, opacity[1])]), sampler="kernel",
                     kernel_min_radius=0, kernel_boundary_weight=boundary_weight)
    assert 0.1 < want[..., 3].max() < 0.99
    _assert_close(result.rgba, want, per_ray)
