"""The direct path for rectilinear grids: sample values against scipy's
RegularGridInterpolator at every sample, the set of samples against the grid's box,
and images against the rasterizer on the same grid as hexahedra."""
import numpy as np
import pytest
from scipy.interpolate import RegularGridInterpolator

import hybridvr
from _design_oracle import composite_tolerance
from hybridvr import _core
from hybridvr.errors import InvalidMeshError, InvalidParameterError
from hybridvr.parallel import SimulatedComm


def smooth(points):
    x, y, z = points[..., 0], points[..., 1], points[..., 2]
    return np.sin(2.1 * x + 0.3) * np.cos(1.7 * y) + 0.5 * z * z + 0.2 * x * y


def make_grid(uniform=True, n=(13, 9, 11), seed=0, cell=False):
    rng = np.random.default_rng(seed)
    if uniform:
        axes = [np.linspace(-1.0, 1.0, k) for k in n]
    else:
        axes = [np.concatenate([[-1.0], np.sort(rng.uniform(-1, 1, k - 2)), [1.0]]) for k in n]
        axes = [np.unique(a) for a in axes]
    if cell:
        centers = [0.5 * (a[1:] + a[:-1]) for a in axes]
        field = smooth(np.stack(np.meshgrid(*centers, indexing="ij"), axis=-1))
        return hybridvr.RectilinearGrid(*axes, cell_data={"f": field})
    field = smooth(np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1))
    return hybridvr.RectilinearGrid(*axes, point_data={"f": field})


def sample_direct(grid, camera, width=24, height=20, samples=40, large=100, field="f"):
    """Runs stage 1 and stage 3 of the direct path; returns (frame, (K, 3) w h s, values)."""
    frame = camera.frame(grid.bounds, width, height, samples)
    reference = np.array(grid.bounds[0::2])
    basis = np.ascontiguousarray(np.stack([frame.position - reference, frame.right, frame.up, frame.forward]))
    selected = grid.field(field)
    arrays = _core.GridArrays(*(a - r for a, r in zip(grid.axes, reference)), [selected.values],
                              [selected.per_node], [True, True, True])
    store = _core.SampleStore(width, height, samples, 1)
    core_frame = frame.core
    visible = np.ones(2, dtype=np.float32)  # skip_transparent is off: the table is not read
    deferred, _ = _core.direct_stage1(store, arrays, core_frame, basis, large, visible, (0.0, 1.0), 0)
    _core.direct_stage3(store, [arrays], [deferred], core_frame, basis, np.arange(store.num_tiles, dtype=np.int32))
    where, values = store.sample_list()
    return frame, where, values[:, 0]


def inside_margin(grid, positions):
    """Signed distance-like margin of positions to the grid's box faces (> 0 inside)."""
    lo, hi = np.array(grid.bounds[0::2]), np.array(grid.bounds[1::2])
    return np.minimum(positions - lo, hi - positions).min(axis=-1)


def all_sample_positions(frame):
    w, h, s = np.meshgrid(np.arange(frame.width), np.arange(frame.height), np.arange(frame.samples), indexing="ij")
    return np.stack([w.ravel(), h.ravel(), s.ravel()], axis=1), frame.sample_points(w.ravel(), h.ravel(), s.ravel())


CAMERAS = {
    "outside": lambda b: hybridvr.Camera.fit(b).azimuth(30).elevation(20),
    "parallel": lambda b: hybridvr.Camera.fit(b, parallel_projection=True).azimuth(-40).elevation(10),
    "inside": lambda b: hybridvr.Camera((0.1, -0.2, 0.3), (1, 0.5, 0.2), view_up=(0, 0, 1), view_angle=70),
}


@pytest.mark.parametrize("uniform", [True, False], ids=["uniform", "rectilinear"])
@pytest.mark.parametrize("view", sorted(CAMERAS))
@pytest.mark.parametrize("large", [0, 100, 10**9])
def test_point_data_matches_regular_grid_interpolator(uniform, view, large):
    grid = make_grid(uniform)
    frame, where, values = sample_direct(grid, CAMERAS[view](grid.bounds), large=large)
    assert len(where) > 100
    index, positions = all_sample_positions(frame)
    margin = inside_margin(grid, positions)
    written = np.zeros((frame.width, frame.height, frame.samples), bool)
    written[where[:, 0], where[:, 1], where[:, 2]] = True
    flat = written[index[:, 0], index[:, 1], index[:, 2]]
    # Every sample inside the box is written, none outside (ties on a face excluded).
    assert flat[margin > 1e-9].all()
    assert not flat[margin < -1e-9].any()
    oracle = RegularGridInterpolator(grid.axes, grid.point_data["f"])(
        np.clip(frame.sample_points(where[:, 0], where[:, 1], where[:, 2]), -1, 1))
    scale = np.abs(grid.point_data["f"]).max()
    np.testing.assert_allclose(values, oracle, rtol=0, atol=1e-5 * scale)


@pytest.mark.parametrize("uniform", [True, False], ids=["uniform", "rectilinear"])
def test_cell_data_is_the_cells_value(uniform):
    grid = make_grid(uniform, cell=True)
    frame, where, values = sample_direct(grid, CAMERAS["outside"](grid.bounds))
    positions = frame.sample_points(where[:, 0], where[:, 1], where[:, 2])
    cells = [np.clip(np.searchsorted(a, positions[:, k], side="right") - 1, 0, len(a) - 2)
             for k, a in enumerate(grid.axes)]
    # Samples within rounding of a cell face may go either way.
    near_face = np.zeros(len(where), bool)
    for k, a in enumerate(grid.axes):
        near_face |= np.abs(positions[:, k][:, None] - a[None, :]).min(axis=1) < 1e-9
    expected = grid.cell_data["f"][cells[0], cells[1], cells[2]]
    np.testing.assert_array_equal(values[~near_face], expected[~near_face].astype(np.float32))


def test_rays_that_miss_the_grid_cost_nothing():
    grid = make_grid()
    # The grid beside a narrow frustum: nothing is sampled and every brick is culled.
    camera = hybridvr.Camera((5, 0, 3), (5, 0, -10), view_up=(0, 1, 0), view_angle=10)
    result = hybridvr.render(grid, "f", camera=camera, width=32, height=32, samples=16)
    assert result.stats["samples_stage1"] + result.stats["samples_stage3"] == 0
    assert result.stats["elements_sampled"] + result.stats["elements_deferred"] == 0
    assert result.rgba[..., 3].max() == 0


@pytest.mark.parametrize("cell", [False, True], ids=["point", "cell"])
def test_direct_image_matches_raster_of_the_same_grid_as_hexahedra(cell):
    grid = make_grid(uniform=False, n=(17, 15, 13), cell=cell)
    camera = CAMERAS["outside"](grid.bounds)
    direct = hybridvr.render(grid, "f", camera=camera, width=96, height=80, samples=120)
    raster = hybridvr.render(grid.to_unstructured(), "f", camera=camera, width=96, height=80, samples=120)
    assert direct.stats["elements_deferred"] + direct.stats["elements_sampled"] > 0
    # The same sample positions and, on axis-aligned hexahedra, the same trilinear values:
    # equal to float32 rounding (measured: identical), not just a similar picture.
    assert np.abs(direct.rgba - raster.rgba).max() <= composite_tolerance(120)


@pytest.mark.parametrize("ranks", [2, 3, 7])
def test_image_does_not_depend_on_the_number_of_ranks(ranks):
    grid = make_grid(uniform=False, n=(21, 17, 19))
    camera = CAMERAS["inside"](grid.bounds)
    one = hybridvr.render(grid, "f", camera=camera, width=64, height=48, samples=64)
    many = hybridvr.render(grid, "f", camera=camera, width=64, height=48, samples=64, comm=SimulatedComm(ranks))
    assert np.array_equal(one.rgba, many.rgba)
    assert many.stats["elements_sent"] > 0  # bricks really crossed ranks


def test_image_does_not_depend_on_threads():
    grid = make_grid(n=(30, 30, 30))
    images = [hybridvr.render(grid, "f", width=80, height=64, samples=90, threads=t).rgba for t in (1, 2)]
    assert np.array_equal(images[0], images[1])


def test_field_layouts_agree():
    grid = make_grid(n=(7, 6, 5))
    f = grid.point_data["f"]
    x, y, z = grid.axes
    as_zyx = hybridvr.RectilinearGrid(x, y, z, point_data={"f": np.ascontiguousarray(f.transpose(2, 1, 0))}, order="zyx")
    as_flat = hybridvr.RectilinearGrid(x, y, z, point_data={"f": f.ravel(order="F")})
    images = [hybridvr.render(g, "f", width=40, height=32, samples=30).rgba for g in (grid, as_zyx, as_flat)]
    assert np.array_equal(images[0], images[1]) and np.array_equal(images[0], images[2])


@pytest.mark.parametrize("cell", [False, True])
def test_float32_and_float16_values_sample_as_their_float64_widening(cell):
    """float32 values are read as they are (no float64 copy), float16 converted: the
    picture is the same bits as from the float64 widening, also across ranks (the
    deferred bricks' packets keep the dtype)."""
    grid = make_grid(uniform=False, n=(21, 17, 19), cell=cell)
    data = grid.cell_data if cell else grid.point_data
    x, y, z = grid.axes
    kw = dict(width=64, height=48, samples=64, sampler="direct")
    for dtype in (np.float32, np.float16):
        narrow = data["f"].astype(dtype)
        grids = [hybridvr.RectilinearGrid(x, y, z, **{"cell_data" if cell else "point_data": {"f": v}})
                 for v in (narrow, narrow.astype(np.float64))]
        narrow_image, wide_image = (hybridvr.render(g, "f", **kw).rgba for g in grids)
        np.testing.assert_array_equal(narrow_image.view(np.uint32), wide_image.view(np.uint32))
        assert wide_image[..., 3].max() > 0.1
        parallel = hybridvr.render(grids[0], "f", comm=SimulatedComm(3), **kw)
        np.testing.assert_array_equal(parallel.rgba.view(np.uint32), wide_image.view(np.uint32))


def test_the_core_takes_only_float64_or_float32_grid_values():
    axis = np.linspace(0.0, 1.0, 3)
    with pytest.raises(ValueError, match="grid: field 0 must be float64 or float32"):
        _core.GridArrays(axis, axis, axis, [np.zeros((3, 3, 3), dtype=np.int32)], [True], [True] * 3).cells


def test_vector_field_magnitude_and_component():
    grid = make_grid(n=(6, 6, 6))
    v = np.stack([grid.point_data["f"], 2 * grid.point_data["f"], np.zeros_like(grid.point_data["f"])], axis=-1)
    g = hybridvr.RectilinearGrid(*grid.axes, point_data={"v": v})
    np.testing.assert_allclose(g.field("v").values, np.sqrt(5) * np.abs(grid.point_data["f"]))
    np.testing.assert_array_equal(g.field("v:y").values, v[..., 1])


def test_split_blocks_tile_the_cells():
    grid = make_grid(n=(11, 7, 5))
    for n in (1, 2, 5, 13, grid.num_cells):
        blocks = grid.split(n)
        assert len(blocks) == n
        assert sum(b.num_cells for b in blocks) == grid.num_cells
        assert all(b.num_cells >= 1 for b in blocks)
    with pytest.raises(InvalidMeshError, match="split: n = 0"):
        grid.split(0)


def test_uniform_constructor_and_bounds():
    g = hybridvr.RectilinearGrid.uniform((4, 3, 2), origin=(1, 2, 3), spacing=(0.5, 1, 2),
                                         point_data={"f": np.arange(24.0)})
    assert g.bounds == (1.0, 2.5, 2.0, 4.0, 3.0, 5.0)
    assert g.field("f").values[1, 0, 0] == 1.0 and g.field("f").values[0, 1, 0] == 4.0  # flat: x fastest


@pytest.mark.parametrize("axes, message", [
    (([0, 1, 1], [0, 1], [0, 1]), r"x\[2\] = 1.0 <= x\[1\] = 1.0"),
    (([0, 1], [0, np.nan], [0, 1]), r"y\[1\] = nan"),
    (([0, 1], [0, 1], [0]), r"z: shape \(1,\)"),
])
def test_bad_axes_name_the_culprit(axes, message):
    with pytest.raises(InvalidMeshError, match=message):
        hybridvr.RectilinearGrid(*axes)


def test_bad_field_shape_names_the_expected_shapes():
    with pytest.raises(InvalidMeshError, match=r"point_data\['f'\]: shape \(2, 2\), expected \(2, 3, 2\)"):
        hybridvr.RectilinearGrid([0, 1], [0, 1, 2], [0, 1], point_data={"f": np.zeros((2, 2))})
    with pytest.raises(InvalidParameterError, match="spacing"):
        hybridvr.RectilinearGrid.uniform((2, 2, 2), spacing=(1, 0, 1))


def test_direct_sampler_rejects_other_kinds():
    from hybridvr.demo import demo_tets

    d = demo_tets(target_tets=500)
    mesh = hybridvr.UnstructuredMesh(d["points"], {"tetra": d["tetra"]}, point_data=d["point_data"])
    with pytest.raises(InvalidParameterError, match="sampler='direct' samples RectilinearGrid data only"):
        hybridvr.render(mesh, width=8, height=8, samples=8, sampler="direct")


def test_nan_values_are_transparent_and_counted():
    grid = make_grid(n=(9, 9, 9))
    f = grid.point_data["f"].copy()
    f[4, 4, 4] = np.nan
    g = hybridvr.RectilinearGrid(*grid.axes, point_data={"f": f})
    faint = hybridvr.TransferFunction(unit_distance=100.0)  # rays reach the centre
    result = hybridvr.render(g, "f", transfer_function=faint, width=48, height=48, samples=60)
    assert result.stats["samples_nan"] > 0
    assert np.isfinite(result.rgba).all()
