"""Stage 3 fused with compositing (_core.stage3_composite) against sampling first and
compositing after: the same pixels for every sampler, fewer samples made."""
import numpy as np
import pytest

import hybridvr
from hybridvr import _core
from hybridvr.demo import demo_points, demo_tets
from hybridvr.transfer import TransferFunction

W, H, S = 40, 32, 150


def composite(store, frame, tables, works=None, tiles=None, **kernel):
    options = _core.CompositeOptions(tables.core(), unit_distance=0.05, early_termination=0.995, **kernel)
    if works is None:
        return _core.composite(store, frame.core, options, tiles)
    return _core.stage3_composite(works, store, frame.core, options, tiles)


def frame_and_tables(bounds, values):
    camera = hybridvr.Camera.fit(bounds).azimuth(25).elevation(15)
    tables = TransferFunction(opacity=[(float(values.min()), 0.1), (float(values.max()), 0.9)]).tables(
        (float(values.min()), float(values.max())), (float(values.min()), float(values.max())))
    return camera.frame(bounds, W, H, S), tables


def mesh_case():
    d = demo_tets(target_tets=4000, seed=2)
    mesh = hybridvr.UnstructuredMesh(d["points"], {"tetra": d["tetra"]}, point_data=d["point_data"])
    frame, tables = frame_and_tables(mesh.bounds, d["point_data"]["density"])
    arrays = _core.MeshArrays(frame.world_to_camera(mesh.points), mesh.points, mesh.connectivity, mesh.offsets,
                              mesh.cell_types, [np.ascontiguousarray(d["point_data"]["density"], dtype=float)], [True])
    everything = np.arange(mesh.num_cells, dtype=np.int64)
    tiles = lambda store: np.arange(store.num_tiles, dtype=np.int32)  # noqa: E731

    def unfused(store):
        _core.rasterize_stage3(store, arrays, frame.core, everything, tiles(store))

    return frame, tables, 1, {}, unfused, lambda: [_core.raster_work(arrays, frame.core, everything)]


def grid_case():
    axes = [np.linspace(-1, 1, 23), np.linspace(-1, 1, 19) ** 3, np.linspace(0, 2, 21)]
    X, Y, Z = np.meshgrid(*axes, indexing="ij")
    f = np.exp(-(X ** 2 + Y ** 2 + (Z - 1) ** 2) * 2)
    bounds = (-1, 1, -1, 1, 0, 2)
    frame, tables = frame_and_tables(bounds, f)
    reference = np.array(bounds[0::2], dtype=float)
    basis = np.ascontiguousarray(np.stack([frame.position - reference, frame.right, frame.up, frame.forward]))
    grid = _core.GridArrays(*(a - r for a, r in zip(axes, reference)), [f], [True], [True] * 3)

    def unfused(store):
        _core.direct_stage3(store, [grid], [None], frame.core, basis, np.arange(store.num_tiles, dtype=np.int32))

    return frame, tables, 1, {}, unfused, lambda: [_core.direct_work([grid], [None], frame.core, basis)]


def kernel_case():
    cloud = demo_points(3000, seed=4)
    values = cloud.field("density").values
    frame, tables = frame_and_tables(cloud.bounds, values)
    offset = float(0.5 * (values.min() + values.max()))
    points = _core.KernelPoints(frame.world_to_camera(cloud.positions), np.full(cloud.num_points, 0.08), [values],
                                [offset])
    items = np.arange(cloud.num_points, dtype=np.int64)
    kernel = dict(weight_channel=1, fade_weight=0.5 * _core.kernel_weight_at_zero("paper", 0.1), value_offsets=[offset])

    def unfused(store):
        _core.kernel_stage3(store, points, frame.core, items, np.arange(store.num_tiles, dtype=np.int32),
                            "paper", 0.1, -1.0)

    return frame, tables, 2, kernel, unfused, lambda: [_core.kernel_work(points, frame.core, items, "paper",
                                                                         0.1, -1.0)]


@pytest.mark.parametrize("case", [mesh_case, grid_case, kernel_case], ids=["raster", "direct", "kernel"])
@pytest.mark.parametrize("own", ["all", "some"])
def test_fused_stage3_gives_the_pixels_of_sampling_then_compositing(case, own):
    frame, tables, channels, kernel, unfused, works = case()
    additive = channels == 2
    plain_store = _core.SampleStore(W, H, S, channels, additive=additive)
    unfused(plain_store)
    fused_store = _core.SampleStore(W, H, S, channels, additive=additive)
    tiles = None if own == "all" else np.arange(0, plain_store.num_tiles, 2, dtype=np.int32)
    expected, plain_stats = composite(plain_store, frame, tables, tiles=tiles, **kernel)
    got, stats = composite(fused_store, frame, tables, works=works(), tiles=tiles, **kernel)
    assert expected[..., 3].max() > 0.5  # the scene is not empty
    np.testing.assert_array_equal(got, expected)
    assert stats["samples_composited"] == plain_stats["samples_composited"]
    assert 0 < stats["samples_written"] <= plain_store.count_samples()
    assert fused_store.bytes == 0  # every window's bricks were freed once composited


def test_fused_stage3_skips_samples_behind_opaque_rays():
    frame, tables, _, _, unfused, works = grid_case()
    opaque = TransferFunction(opacity=[(0.0, 1.0), (1.0, 1.0)]).tables((0.0, 1.0), (0.0, 1.0))
    store = _core.SampleStore(W, H, S, 1)
    unfused(store)
    _, stats = composite(_core.SampleStore(W, H, S, 1), frame, opaque, works=works())
    assert stats["samples_written"] < 0.5 * store.count_samples()
